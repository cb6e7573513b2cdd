"""``sbc evaluate``: a control model's figures of merit, exactly or on sampled episodes."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from sbc.api import evaluate_on, evaluation_timing
from sbc.cli._common import Stages, add_time_args, announce_compilation, in_range, non_negative
from sbc.kernel.errors import ConfigError

if TYPE_CHECKING:
    from control_models import ControlModel

HELP = "evaluate a control model: success probability, mean cycles (or seconds) and gap (exact)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="control-model JSON file")
    p.add_argument(
        "--sampled",
        action="store_true",
        help="estimate from seeded episodes (with 95 %% confidence intervals) instead",
    )
    p.add_argument("--episodes", type=int, help="--sampled: episodes (default 10000)")
    p.add_argument("--seed", type=int, help="--sampled: seed of the episodes (default 2024)")
    p.add_argument("--max-cycles", type=int, help="cycle cap of an episode (default 1000)")
    add_time_args(p)  # default: the objective the control model was learned with


def execute(args: argparse.Namespace) -> dict[str, Any]:
    if not args.sampled and (args.episodes is not None or args.seed is not None):
        raise ConfigError("--episodes, --seed: only with --sampled (exact evaluation needs none)")
    max_cycles = in_range(
        "--max-cycles",
        1000 if args.max_cycles is None else args.max_cycles,
        "evaluate --max-cycles",
    )
    from control_models import load_control_model

    cm = load_control_model(args.file)
    planned = args.layout is not None or args.robot is not None
    stages = Stages("evaluate", 2 if planned else 1)
    if planned:
        stages("planning the robot's task times (robot, layout, every Pick&Place)")
    timing = evaluation_timing(cm, args.objective, args.layout, args.robot, args.file)
    if args.sampled:
        if timing is not None:
            raise ConfigError(
                "--sampled: only for the cycles objective; sbc simulate samples seconds per module"
            )
        stages("sampling episodes")
        return _sampled(args, cm, max_cycles)
    stages(f"exact evaluation of {len(cm.strategy):,} states of the strategy")
    announce_compilation("exact")
    return evaluate_on(cm, timing, max_cycles).as_dict()


def _sampled(args: argparse.Namespace, cm: ControlModel, max_cycles: int) -> dict[str, Any]:
    from learning.evaluation import evaluate_strategy
    from learning.solver import optimum_if_feasible

    announce_compilation("sampled")
    optimum = optimum_if_feasible(cm.product, cm.tls)
    episodes = in_range(
        "--episodes", 10_000 if args.episodes is None else args.episodes, "evaluate --episodes"
    )
    seed = non_negative("--seed", 2024 if args.seed is None else args.seed)
    ev = evaluate_strategy(cm.product, cm.tls, cm.strategy, episodes, seed, max_cycles)
    low, high = ev.success_ci95
    return {
        "method": "sampled",
        "tls": cm.tls,
        "episodes": ev.episodes,
        "seed": seed,
        "forbidden": ev.forbidden,
        "truncated": ev.truncated,
        "missing_states": ev.missing,
        "success": ev.success,
        "success_ci95": f"{low:.6g}..{high:.6g}",
        "mean_cycles": ev.mean_cycles,
        "mean_cycles_ci95": ev.mean_cycles_ci95,
        "optimal_mean_cycles": "n/a" if optimum is None else optimum,
    }
