"""``sbc simulate``: run strategies in the discrete-event model of the line."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sbc.cli._common import (
    Stages,
    add_product_args,
    in_range,
    non_negative,
    product_and_tls,
    with_references,
)
from sbc.kernel.atomic import Outputs
from sbc.kernel.errors import ConfigError

if TYPE_CHECKING:
    import numpy as np

    from control_models import ControlModel
    from line_models.config import LineConfig
    from sbc.kernel.mdp import StateSpace
    from sbc.kernel.product import Product
    from sbc.kernel.timing import CellTiming

    #: A strategy as the line asks it: a state vector -> the action.
    _Policy = Callable[[tuple[int, ...]], int]

HELP = "run control models (or built-in strategies) in a discrete-event model of the line"

#: Strategies that need no file.
BUILTIN = ("greedy", "cycle-optimal", "time-optimal")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="*", metavar="CM.json", help="control-model files")
    p.add_argument(
        "--strategy",
        action="append",
        choices=BUILTIN,
        help="a built-in strategy too (repeatable): the greedy rule, the cycle- or the "
        "time-optimal strategy of the exact solvers",
    )
    p.add_argument("--hours", type=float, default=8.0, help="simulated hours (default 8)")
    p.add_argument("--line", metavar="FILE", help="line file (default: the paper's feed)")
    p.add_argument("--layout", metavar="FILE", help="cell layout TOML (default: built-in)")
    p.add_argument("--robot", help="panda (default), ur5 or a robot TOML file")
    p.add_argument("--seed", type=int, help="the one seed of the runs (default 1)")
    p.add_argument("--plot", help="PNG of the runs (default line.png; 'none': no plot)")
    add_product_args(p)


def _labels(args: argparse.Namespace) -> list[str]:
    labels: list[str] = []
    for f in args.files:
        stem = Path(f).stem
        label, k = stem, 2
        while label in labels:
            label, k = f"{stem}-{k}", k + 1
        labels.append(label)
    for name in args.strategy or []:
        if name in labels:
            raise ConfigError(f"--strategy {name}: given twice")
        labels.append(name)
    return labels


def execute(args: argparse.Namespace) -> dict[str, Any]:
    if not args.files and not args.strategy:
        raise ConfigError("nothing to simulate: give control-model files or --strategy NAME")
    hours = float(in_range("--hours", args.hours, "simulate --hours"))
    seed = 1 if args.seed is None else non_negative("--seed", args.seed)
    robot_file = args.robot if args.robot and args.robot.endswith(".toml") else None
    outs = Outputs(
        with_references(
            [
                *((f"CM {f}", f) for f in args.files),
                ("--line", args.line),
                ("--layout", args.layout),
                ("--robot", robot_file),
                ("--product", args.product),
            ]
        )
    )
    plot = None if args.plot == "none" else outs.add("--plot", args.plot or "line.png")
    labels = _labels(args)
    from control_models import load_control_model

    cms = [load_control_model(f) for f in args.files]
    if cms:
        if args.product is not None or args.tls is not None:
            raise ConfigError("--product, --tls: the control models say which product and cell")
        product, tls = cms[0].product, cms[0].tls
        for f, cm in zip(args.files[1:], cms[1:], strict=True):
            if cm.product != product or cm.tls != tls:
                raise ConfigError(f"{f}: made for another product or cell than {args.files[0]}")
    else:
        product, tls = product_and_tls(args, layout=getattr(args, "layout", None))
    from line_models import load_line

    config = load_line(args.line, product.n_parts)
    return _simulate(args, product, tls, config, cms, labels, hours, seed, outs, plot)


def _policies(
    product: Product,
    tls: int,
    timing: CellTiming,
    cms: list[ControlModel],
    names: list[str],
) -> list[tuple[_Policy, np.ndarray]]:
    """``(policy, dense actions)`` per strategy: files first, then built-ins."""
    import numpy as np

    from sbc.kernel.mdp import dense_actions, state_space

    space = state_space(product, tls)
    out: list[tuple[_Policy, np.ndarray]] = []
    for cm in cms:
        out.append((cm.action_for, dense_actions(space, cm.strategy)))
    states = None
    for name in names:
        if name == "greedy":
            from control_models.baseline import GreedyStrategy
            from control_models.strategy import table_from_policy

            g = GreedyStrategy(product, tls)
            actions = dense_actions(space, table_from_policy(product, tls, g.action_for))
            out.append((g.action_for, actions))
            continue
        if name == "cycle-optimal":
            from learning.solver import solve

            actions = solve(product, tls).policy.ravel().astype(np.int64)
        else:
            from learning.time_solver import solve_time

            actions = solve_time(product, tls, timing).actions
        if states is None:
            states = space.states(np.arange(space.size))
        table = dict(zip(states, actions.tolist(), strict=True))
        out.append((table.__getitem__, actions))
    return out


def _simulate(
    args: argparse.Namespace,
    product: Product,
    tls: int,
    config: LineConfig,
    cms: list[ControlModel],
    labels: list[str],
    hours: float,
    seed: int,
    outs: Outputs,
    plot: Path | None,
) -> dict[str, Any]:
    from line_models import Line, report
    from process_models import ProcessModel
    from process_models.timing import PlannedClock, cell_timing
    from sbc.kernel.mdp import state_space

    stages = Stages("simulate", 2 + len(labels) + (plot is not None))
    stages("planning the robot's task times (robot, layout, every Pick&Place)")
    pm = ProcessModel.create(product, tls, robot=args.robot or "panda", layout_path=args.layout)
    timing = cell_timing(pm)
    stages("preparing the strategies" + (" (exact solvers)" if args.strategy else ""))
    policies = _policies(product, tls, timing, cms, list(args.strategy or []))
    space = state_space(product, tls)
    result: dict[str, Any] = {
        "line": config.name,
        "tls": tls,
        "belt": f"{timing.belt.mode}, {timing.belt.cycle_s:g} s per cycle",
        "hours": hours,
        "seed": seed,
        "arrivals": config.arrivals.process,
        "buffer_capacity": config.buffer_capacity,
        "durations": config.durations,
    }
    runs = []
    prefix = len(labels) > 1
    for label, (policy, actions) in zip(labels, policies, strict=True):
        stages(f"simulating {hours:g} h of the line with {label}")
        clock = PlannedClock(pm) if config.durations == "planned" else None
        line = Line(product, tls, timing, config, seed, clock, record=plot is not None)
        line.run(policy, hours)
        rep = report(line, hours).as_dict()
        for key in ("line", "hours", "seed", "belt", "durations", "buffer_capacity"):
            rep.pop(key)
        rep.update(_model_figures(space, actions, timing, config))
        result.update({(f"{label}.{k}" if prefix else k): v for k, v in rep.items()})
        runs.append((label, line))
    result["summary"] = summary_line(
        [(label, report(line, hours).as_dict()) for label, line in runs]
    )
    if plot is not None:
        from line_models.plots import line_png

        stages(f"drawing {plot}")
        title = f"{config.name}: {product.name}, c = {tls}, {result['belt']}, seed {seed}"
        png = line_png(runs, hours, title)
        with outs.commit() as stage:
            stage.write(plot, lambda fh: fh.write(png))
        result["plot"] = str(plot)
    return result


def summary_line(reports: list[tuple[str, dict[str, Any]]]) -> str:
    """The runs in one line, best first: modules per hour, seconds per module and the
    robot's busy share of each, and whether the upstream buffer was ever used.

    Args:
        reports: ``(label, line report)`` per run (:func:`line_models.report`).
    """
    ranked = sorted(reports, key=lambda lr: -float(lr[1]["modules_per_hour"]))
    parts = [
        f"{label} {float(r['modules_per_hour']):.2f} modules/h "
        f"({float(r['seconds_per_module']):.1f} s per module, robot "
        f"{100 * float(r['robot_utilisation']):.0f} % busy)"
        for label, r in ranked
    ]
    text = ("best: " if len(parts) > 1 else "") + "; ".join(parts)
    if all(int(r["buffer_max_level"]) == 0 for _, r in reports):
        text += "; the upstream buffer was never used"
    return text


def _model_figures(
    space: StateSpace, actions: np.ndarray, timing: CellTiming, config: LineConfig
) -> dict[str, Any]:
    """The time-aware model's exact long run of the strategy, where it describes the line
    (the paper's feed, table durations); else n/a."""
    if not config.exact_model_applies:
        return {"model_seconds_per_module": "n/a", "model_modules_per_hour": "n/a"}
    from learning.time_exact import long_run

    try:
        lr = long_run(space, actions, timing)
    except ValueError:  # the strategy can fail or lacks states: no long run
        return {"model_seconds_per_module": "n/a", "model_modules_per_hour": "n/a"}
    return {
        "model_seconds_per_module": lr.mean_seconds,
        "model_modules_per_hour": lr.modules_per_hour,
    }
