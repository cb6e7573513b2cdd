"""``sbc learn --on line``: learn seconds per module by running the line itself."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from sbc.cli._common import (
    product_and_tls,
    progress_bar,
    with_references,
)
from sbc.kernel.atomic import Outputs
from sbc.kernel.errors import ConfigError

if TYPE_CHECKING:
    from learning.config import LearnerConfig

#: Modules (episodes) of a run on the line unless --episodes says otherwise: each step
#: is a run of the discrete-event model in Python (about 40 us), far slower than the
#: compiled kernel (README, "Production-aware control").
DEFAULT_LINE_EPISODES = 20_000


def check_line_args(args: argparse.Namespace) -> None:
    """Refuse what learning on the line does not take.

    Raises:
        ConfigError: naming the flag.
    """
    if args.objective == "cycles":
        raise ConfigError("--on line: the line is judged in seconds (--objective time)")
    for flag in ("resume", "checkpoint", "checkpoint_every"):
        if getattr(args, flag) is not None:
            raise ConfigError(f"--{flag.replace('_', '-')}: not with --on line (no checkpoints)")
    if args.curve is not None:
        raise ConfigError("--curve: not with --on line (a run on the line draws no learning curve)")


def learn_on_line(
    args: argparse.Namespace, config_from_args: Callable[..., LearnerConfig]
) -> dict[str, Any]:
    """Train on the line of ``--line`` (with ``--layout``/``--robot``) and write the
    control model; its recorded figures are the time-aware model's (exact)."""
    check_line_args(args)
    robot_file = args.robot if args.robot and args.robot.endswith(".toml") else None
    outs = Outputs(with_references([("--product", args.product), ("--layout", args.layout),
                                    ("--robot", robot_file), ("--line", args.line)]))  # fmt: skip
    out = outs.add("--out", args.out)
    product, tls = product_and_tls(args, layout=getattr(args, "layout", None))
    args.objective = "time"
    if args.episodes is None:
        args.episodes = DEFAULT_LINE_EPISODES
    # The line is learned by the paper's Q-learning through the Gymnasium environment.
    config = config_from_args(args, default_preset="paper")
    from control_models import build_control_model, control_model_text
    from control_models.strategy import table_from_actions
    from learning.line_env import AssemblyLineEnv, default_timing
    from learning.line_learning import train_on_line
    from learning.time_exact import evaluate_timed
    from learning.time_solver import time_optimum_if_feasible
    from line_models import load_line
    from sbc.kernel.mdp import state_space

    line = load_line(args.line, product.n_parts)
    timing = default_timing(product, tls, args.layout, args.robot or "panda")
    clock = None
    if line.durations == "planned":
        from process_models import ProcessModel
        from process_models.timing import PlannedClock

        pm = ProcessModel.create(product, tls, args.robot or "panda", args.layout)
        clock = PlannedClock(pm)
    env = AssemblyLineEnv(tls, product, timing, line, clock)
    with progress_bar(config.episodes, f"learn on line {config.agents} c={tls}") as bar:
        learned = train_on_line(env, config, progress=bar.update)
    space = state_space(product, tls)
    table = table_from_actions(space, learned.actions, "the strategy learned on the line", timing)
    final = evaluate_timed(space, learned.actions, timing, config.max_cycles)
    optimum = time_optimum_if_feasible(product, tls, timing)
    record = {**config.to_dict(), "trained_on": "line", "line": line.source,
              "steps": learned.steps, "simulated_hours": learned.simulated_hours}  # fmt: skip
    cm = build_control_model(
        product, tls, table.__getitem__, seed=config.seed, learner=record, table=table,
        metadata={"evaluation": final.record(), "optimal_mean_seconds": optimum,
                  "timing": timing.to_dict()},
    )  # fmt: skip
    with outs.commit() as stage:
        stage.text(out, control_model_text(cm))
    return {
        "agents": config.agents,
        "tls": tls,
        "trained_on": "line",
        "line": line.name,
        "episodes": learned.episodes,
        "steps": learned.steps,
        "simulated_hours": learned.simulated_hours,
        **final.figures(optimum),
        "strategy_states": len(cm.strategy),
        "out": str(out),
    }
