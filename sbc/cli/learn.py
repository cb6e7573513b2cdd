"""``sbc learn``: Q-learning with one agent or c agents, written as a control model."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sbc.cli._common import (
    Stages,
    add_product_args,
    add_time_args,
    announce_compilation,
    in_range,
    non_negative,
    product_and_tls,
    progress_bar,
    timing_from_args,
    with_references,
)
from sbc.kernel.atomic import Outputs, check_writable, same_file
from sbc.kernel.errors import CheckpointError, ConfigError, OutputError

if TYPE_CHECKING:  # the learning layer is imported when a run starts, not for --help
    from learning.config import LearnerConfig
    from learning.trainer import Learner
    from sbc.kernel.product import Product

HELP = "learn an assembly strategy by Q-learning and write it as a control model"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_product_args(p)
    add_time_args(p)
    p.add_argument("--agents", choices=["single", "multi"], help="learner (default single)")
    p.add_argument(
        "--preset",
        choices=["sbc", "paper"],
        help="sbc (default): the learners that reach the optimum (one agent planning on "
        "its learned model; c agents that learn when to let a part pass); paper: the "
        "paper's Q-learning, management and hyper-parameters",
    )
    p.add_argument(
        "--shared-q", action="store_true", help="paper, multi: agents share one Q-matrix"
    )
    p.add_argument(
        "--episodes", type=int, help="training budget in episodes (default: the preset's)"
    )
    p.add_argument(
        "--steps", type=int, help="sbc: training budget in environment steps (default depends on c)"
    )
    p.add_argument("--seed", type=int, help="the one seed of the run (default 1)")
    p.add_argument("--out", default="cm.json", help="control-model file to write (default cm.json)")
    p.add_argument("--curve", help="learning-curve PNG (default: next to --out, .png)")
    p.add_argument("--alpha", type=float, help="paper: learning rate")
    p.add_argument("--gamma", type=float, help="paper: discount factor")
    p.add_argument("--epsilon-end", type=float, help="final exploration rate")
    p.add_argument(
        "--exploration-fraction", type=float, help="fraction of episodes of epsilon decay"
    )
    p.add_argument("--max-cycles", type=int, help="cycle cap per episode")
    p.add_argument(
        "--none-step",
        choices=["nobody", "all", "last", "random"],
        help="paper, multi: who learns when no agent proposed Pick&Place (default nobody)",
    )
    p.add_argument(
        "--tie-break",
        choices=["pick", "none"],
        help="paper, multi: an agent's proposal when its Q-values tie (default pick)",
    )
    p.add_argument(
        "--management",
        choices=["defer", "paper", "index", "value"],
        help="multi: defer (default): agents may let a part pass to the lower TLs; paper "
        "(or index): the paper's scheme, the highest proposing TL wins (implies --preset "
        "paper); value: the highest Q-value wins (the paper's learner)",
    )
    p.add_argument(
        "--checkpoint",
        help="checkpoint file (.npz; default: next to --out, removed after a finished run)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=int,
        help="episodes between checkpoints (default 1/10 of the run)",
    )
    p.add_argument("--resume", metavar="CHECKPOINT", help="continue an interrupted run")
    p.add_argument(
        "--on",
        choices=["model", "line"],
        default="model",
        help="learn on the cell model (default) or by running the discrete-event line "
        "(seconds per module; see --line)",
    )
    p.add_argument(
        "--line", metavar="FILE", help="--on line: line file (default: the paper's feed)"
    )


def config_from_args(args: argparse.Namespace, default_preset: str = "sbc") -> LearnerConfig:
    """The learner config the arguments describe.

    The paper's scheme (``--management paper`` or ``value``) and the paper's own
    hyper-parameters (``--shared-q``, ``--alpha``, ...) select the paper's learner
    unless ``--preset`` says otherwise (then they are refused).
    """

    for flag in ("episodes", "steps", "max_cycles"):
        if getattr(args, flag, None) is not None:
            in_range("--" + flag.replace("_", "-"), getattr(args, flag))
    seed = 1 if args.seed is None else non_negative("--seed", args.seed)
    management = {"paper": "index"}.get(args.management, args.management)
    paper_flags = [
        n for n in ("alpha", "gamma", "none_step", "tie_break", "shared_q")
        if getattr(args, n) not in (None, False)
    ]  # fmt: skip
    implied = "paper" if management in ("index", "value") or paper_flags else default_preset
    preset = getattr(args, "preset", None) or implied
    if preset == "sbc" and management in ("index", "value"):
        raise ConfigError(
            f"--management {args.management}: the paper's scheme; not with --preset sbc"
        )
    if args.shared_q and args.agents != "multi":
        raise ConfigError("--shared-q: only valid with --agents multi")
    for opt in ("none_step", "tie_break", "management"):
        if getattr(args, opt) is not None and args.agents != "multi":
            raise ConfigError(f"--{opt.replace('_', '-')}: only valid with --agents multi")
    for name in paper_flags:
        if preset != "paper":
            flag = "--" + name.replace("_", "-")
            raise ConfigError(f"{flag}: a hyper-parameter of the paper's learner (--preset paper)")
    if getattr(args, "steps", None) is not None and preset == "paper":
        raise ConfigError("--steps: the paper's learners count episodes (--episodes)")
    from sbc.api import learner_config

    fields = {name: getattr(args, name, None) for name in ("episodes", "steps", "alpha", "gamma",
              "epsilon_end", "exploration_fraction", "max_cycles", "none_step", "tie_break",
              "objective")}  # fmt: skip
    return learner_config(
        args.agents or "single", preset, management, seed, shared_q=args.shared_q or None, **fields
    )


#: Flags that define a run; a resumed run takes them from its checkpoint.
_RUN_FLAGS = ("product", "episodes", "steps", "seed", "alpha", "gamma", "epsilon_end",
              "exploration_fraction", "max_cycles", "none_step", "tie_break", "objective",
              "management", "layout", "robot", "preset")  # fmt: skip


def _resume(args: argparse.Namespace) -> Learner:
    given = [f for f in _RUN_FLAGS if getattr(args, f) is not None] + (
        ["shared_q"] if args.shared_q else []
    )
    if given:
        flags = ", ".join("--" + f.replace("_", "-") for f in given)
        raise CheckpointError(f"{flags}: a resumed run takes its settings from the checkpoint")
    from learning.checkpoint import load_checkpoint

    learner = load_checkpoint(args.resume)
    if args.tls is not None and args.tls != learner.tls:
        raise CheckpointError(f"--tls {args.tls}: the checkpoint was made with --tls {learner.tls}")
    if args.agents is not None and args.agents != learner.config.agents:
        raise CheckpointError(
            f"--agents {args.agents}: the checkpoint was made with --agents {learner.config.agents}"
        )
    return learner


def execute(args: argparse.Namespace) -> dict[str, Any]:
    if args.on == "line":
        from sbc.cli.learn_line import learn_on_line

        return learn_on_line(args, config_from_args)
    if args.line is not None:
        raise ConfigError("--line: only with --on line")
    robot_file = args.robot if args.robot and args.robot.endswith(".toml") else None
    outs = Outputs(with_references([("--product", args.product), ("--resume", args.resume),
                                    ("--layout", args.layout), ("--robot", robot_file)]))  # fmt: skip
    out = outs.add("--out", args.out)
    curve_path = outs.add("--curve", args.curve or out.with_suffix(".png"))
    default_ckpt = out.with_suffix(".ckpt.npz")
    ckpt = Path(args.checkpoint or args.resume or default_ckpt)
    for label, other in (("--out", out), ("--curve", curve_path), ("--product", args.product)):
        if other is not None and same_file(ckpt, other):
            raise OutputError(f"--checkpoint {ckpt}: is also {label}; give it another name")
    check_writable(ckpt)
    from learning.trainer import Learner

    stages = Stages("learn", 4)
    if args.resume:
        stages(f"loading the checkpoint {args.resume}")
        learner = _resume(args)
        product, tls, config = learner.product, learner.tls, learner.config
    else:
        product, tls = product_and_tls(args, layout=getattr(args, "layout", None))
        config = config_from_args(args)
        stages(
            "setting up the learner"
            + (" and planning the robot's task times" if args.objective == "time" else "")
        )
        learner = Learner.create(product, tls, config, timing_from_args(args, product, tls))
    every = args.checkpoint_every
    if every is not None:
        in_range("--checkpoint-every", every)
    else:
        every = max(1, learner.budget // 10)
    made_default = not ckpt.exists() and ckpt == default_ckpt and not args.checkpoint
    from learning.engines import compiled_kernels
    from learning.first_compile import compile_if_cold

    announce_compilation(kernels=compiled_kernels(learner))  # the options are checked
    compile_if_cold(learner)
    try:
        return _learn(
            args, learner, product, tls, config, outs, out, curve_path, ckpt, every, stages
        )
    except KeyboardInterrupt:
        raise  # the checkpoint is how an interrupted run goes on
    except BaseException:
        if made_default:
            ckpt.unlink(missing_ok=True)  # a failed run leaves nothing behind
        raise


def _learn(
    args: argparse.Namespace,
    learner: Learner,
    product: Product,
    tls: int,
    config: LearnerConfig,
    outs: Outputs,
    out: Path,
    curve_path: Path,
    ckpt: Path,
    every: int,
    stages: Stages,
) -> dict[str, Any]:
    from control_models import control_model_text
    from learning.checkpoint import save_checkpoint
    from learning.counting import count_agent_states, count_states, deferral_agent_states
    from learning.engines import DeferralEngine
    from learning.kernel import ST_STEPS
    from learning.pipeline import cell_optimum, curve_png, finish

    timing = learner.timing
    stages("the exact optimum to compare with (value iteration)")
    optimum = cell_optimum(learner)
    stages(f"learning: {learner.budget:,} {learner.unit}, {config.agents} agent(s), c = {tls}")
    t0 = time.perf_counter()
    with (
        _sigint_flag() as interrupted,
        progress_bar(
            learner.budget,
            f"learn {config.agents} c={tls}",
            "ep" if learner.unit == "episodes" else "step",
        ) as bar,
    ):
        bar.update(learner.done)
        learner.train(
            progress=bar.update,
            stop=lambda _: interrupted[0],
            checkpoint_every=every,
            on_checkpoint=lambda lr: save_checkpoint(lr, ckpt),
        )
    if interrupted[0]:
        save_checkpoint(learner, ckpt)
        sys.stderr.write(
            f"sbc learn: interrupted at {learner.unit[:-1]} {learner.done}; checkpoint {ckpt}; "
            f"continue with: sbc learn --resume {ckpt} --out {out}\n"
        )
        raise KeyboardInterrupt
    stages(f"exact evaluation of the learned strategy; writing {out} and {curve_path}")
    learned = finish(learner, optimum)
    cm, figures = learned.control_model, learned.figures
    png = curve_png(learner, optimum)
    with outs.commit() as stage:  # the control model and its curve, or neither
        stage.text(out, control_model_text(cm))
        stage.write(curve_path, lambda fh: fh.write(png))
    if ckpt == out.with_suffix(".ckpt.npz") and not args.checkpoint and ckpt.exists():
        ckpt.unlink()  # the run finished: its default checkpoint has served its purpose
    wall = time.perf_counter() - t0
    steps = int(learner.stats[ST_STEPS])
    result: dict[str, Any] = {
        "agents": config.agents,
        "preset": config.preset,
        "tls": tls,
        "episodes": learner.episode,
        "steps": steps,
        "states": count_states(product, tls),
        "explored_states": sum(learner.explored_states),
        "wall_seconds": wall,
        "train_seconds": learner.train_seconds,
        "steps_per_second": steps / learner.train_seconds if learner.train_seconds else 0.0,
        **figures,
        "strategy_states": len(cm.strategy),
    }
    if timing is not None:
        result["objective"] = "time"
        result["belt"] = f"{timing.belt.mode}, {timing.belt.cycle_s:g} s per cycle"
    if config.agents == "multi":
        if config.preset == "paper":
            result["shared_q"] = config.shared_q
        if config.objective == "time" or config.management is not None or config.preset == "sbc":
            result["management"] = config.arbiter
        result["agent_states"] = (
            count_agent_states(product)
            if config.arbiter != "defer"
            else ",".join(
                str(x)
                for x in deferral_agent_states(
                    product, tls, near=bool(DeferralEngine.near(learner))
                )
            )
        )
        result["agent_explored_states"] = ",".join(str(x) for x in learner.explored_states)
    result["out"] = str(out)
    result["curve"] = str(curve_path)
    return result


@contextlib.contextmanager
def _sigint_flag() -> Iterator[list[bool]]:
    """Turn Ctrl-C into a flag checked between batches, so the learner state is whole
    when the checkpoint is written (a second Ctrl-C interrupts at once)."""
    flag = [False]
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum: int, frame: Any) -> None:
        if flag[0]:
            raise KeyboardInterrupt
        flag[0] = True

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)
