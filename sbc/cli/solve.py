"""``sbc solve``: the exact optimum by value iteration."""

from __future__ import annotations

import argparse
import time
from typing import Any

from sbc.cli._common import add_product_args, product_and_tls

HELP = "compute the optimal expected cycles per assembly by value iteration"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_product_args(p)


def execute(args: argparse.Namespace) -> dict[str, Any]:
    from learning.solver import solve

    product, tls = product_and_tls(args)
    t0 = time.perf_counter()
    sol = solve(product, tls)
    return {
        "tls": tls,
        "states": int(sol.values.size),
        "optimal_mean_cycles": sol.optimal_mean_cycles,
        "wall_seconds": time.perf_counter() - t0,
    }
