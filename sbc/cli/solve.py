"""``sbc solve``: the exact optimum by value iteration."""

from __future__ import annotations

import argparse
import time
from typing import Any

from sbc.cli._common import (
    Stages,
    add_product_args,
    add_time_args,
    product_and_tls,
    timing_from_args,
)

HELP = "compute the optimal expected cycles (or seconds) per assembly by value iteration"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_product_args(p)
    add_time_args(p)


def execute(args: argparse.Namespace) -> dict[str, Any]:
    product, tls = product_and_tls(args, layout=getattr(args, "layout", None))
    from learning.counting import count_states

    stages = Stages("solve", 2 if args.objective == "time" else 1)
    if args.objective == "time":
        stages("planning the robot's task times (robot, layout, every Pick&Place)")
    timing = timing_from_args(args, product, tls)
    stages(f"value iteration over {count_states(product, tls):,} states")
    t0 = time.perf_counter()
    if timing is not None:
        from learning.time_solver import solve_time

        tsol = solve_time(product, tls, timing)
        return {
            "tls": tls,
            "states": int(tsol.values.size),
            "belt": f"{timing.belt.mode}, {timing.belt.cycle_s:g} s per cycle",
            "optimal_mean_seconds": tsol.optimal_mean_seconds,
            "wall_seconds": time.perf_counter() - t0,
        }
    from learning.solver import solve

    sol = solve(product, tls)
    return {
        "tls": tls,
        "states": int(sol.values.size),
        "optimal_mean_cycles": sol.optimal_mean_cycles,
        "wall_seconds": time.perf_counter() - t0,
    }
