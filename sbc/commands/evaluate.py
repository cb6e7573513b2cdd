"""``sbc evaluate``: run a control model's strategy on seeded episodes."""

from __future__ import annotations

import argparse
from typing import Any

from control_models import load_control_model
from learning.evaluation import evaluate_strategy
from learning.solver import optimum_if_feasible
from sbc.commands._common import gap, non_negative, positive

HELP = "evaluate a control model: success rate and mean cycles over seeded episodes"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="control-model JSON file")
    p.add_argument("--episodes", type=int, default=10_000, help="episodes (default 10000)")
    p.add_argument("--seed", type=int, default=2024, help="seed of the episodes (default 2024)")


def execute(args: argparse.Namespace) -> dict[str, Any]:
    episodes = positive("--episodes", args.episodes)
    seed = non_negative("--seed", args.seed)
    cm = load_control_model(args.file)
    ev = evaluate_strategy(cm.product, cm.tls, cm.strategy, episodes, seed)
    optimum = optimum_if_feasible(cm.product, cm.tls)
    return {
        "tls": cm.tls,
        "episodes": ev.episodes,
        "forbidden": ev.forbidden,
        "truncated": ev.truncated,
        "missing_states": ev.missing,
        "optimal_mean_cycles": "n/a" if optimum is None else optimum,
        "gap": gap(ev.mean_cycles, optimum),
        "success": ev.success,
        "mean_cycles": ev.mean_cycles,
    }
