"""``sbc simulate``: run strategies in the discrete-event model of the line."""

from __future__ import annotations

import argparse
from typing import Any

from sbc.api.cell import DEFAULT_ROBOT
from sbc.api.line import BUILTIN_STRATEGIES as BUILTIN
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

HELP = "run control models (or built-in strategies) in a discrete-event model of the line"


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


def execute(args: argparse.Namespace) -> dict[str, Any]:
    from sbc.api.line import simulate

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
    product, tls = (
        (args.product, args.tls) if args.files else product_and_tls(args, layout=args.layout)
    )
    runs = len(args.files) + len(args.strategy or [])
    stages = Stages("simulate", 2 + runs + (plot is not None))
    sim = simulate(
        args.files,
        strategies=args.strategy or [],
        hours=hours,
        line=args.line,
        layout=args.layout,
        robot=args.robot or DEFAULT_ROBOT,
        seed=seed,
        product=product,
        tls=tls,
        record=plot is not None,
        on_stage=stages,
    )
    result = dict(sim.figures)
    if plot is not None:
        stages(f"drawing {plot}")
        png = sim.png()
        with outs.commit() as stage:
            stage.write(plot, lambda fh: fh.write(png))
        result["plot"] = str(plot)
    return result
