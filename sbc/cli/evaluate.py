"""``sbc evaluate``: a control model's figures of merit, exactly or on sampled episodes."""

from __future__ import annotations

import argparse
from typing import Any

from sbc.cli._common import (
    add_time_args,
    announce_compilation,
    exact_figures,
    non_negative,
    positive,
    timed_figures,
    timing_from_args,
)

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


def _timing(args: argparse.Namespace, cm: Any) -> Any:
    """The time-aware model to evaluate on: the one the control model was learned on
    (recorded in its file), another (--objective time with --layout/--robot), or none."""
    from sbc.errors import CellError, ControlModelError
    from sbc.timing import CellTiming

    if args.layout or args.robot or (args.objective == "time" and "timing" not in cm.metadata):
        return timing_from_args(args, cm.product, cm.tls)  # refuses them without "time"
    recorded = cm.metadata.get("timing")
    if args.objective == "cycles" or (recorded is None and args.objective is None):
        return None
    try:
        timing = CellTiming.from_dict(recorded, f"{args.file}: field 'metadata.timing'")
    except CellError as exc:
        raise ControlModelError(str(exc)) from None
    if timing.tls != cm.tls or timing.n_parts != cm.product.n_parts:
        raise ControlModelError(f"{args.file}: field 'metadata.timing' is for another cell")
    return timing


def execute(args: argparse.Namespace) -> dict[str, Any]:
    if not args.sampled and (args.episodes is not None or args.seed is not None):
        from sbc.errors import ConfigError

        raise ConfigError("--episodes, --seed: only with --sampled (exact evaluation needs none)")
    max_cycles = positive("--max-cycles", 1000 if args.max_cycles is None else args.max_cycles)
    from control_models import load_control_model
    from learning.evaluation import evaluate_strategy, evaluate_strategy_exact
    from learning.solver import optimum_if_feasible

    cm = load_control_model(args.file)
    timing = _timing(args, cm)
    if timing is not None:
        return _evaluate_timed(args, cm, timing, max_cycles)
    announce_compilation("sampled" if args.sampled else "exact")
    optimum = optimum_if_feasible(cm.product, cm.tls)
    if args.sampled:
        episodes = positive("--episodes", 10_000 if args.episodes is None else args.episodes)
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
    exact = evaluate_strategy_exact(cm.product, cm.tls, cm.strategy, max_cycles)
    return {
        "method": "exact",
        "tls": cm.tls,
        "max_cycles": max_cycles,
        "reachable_states": exact.reachable_states,
        "forbidden_probability": exact.forbidden_probability,
        "missing_probability": exact.missing_probability,
        "truncated_probability": exact.truncated_probability,
        **exact_figures(exact, optimum),
    }


def _evaluate_timed(args: argparse.Namespace, cm: Any, timing: Any, max_cycles: int) -> dict:
    from sbc.errors import ConfigError

    if args.sampled:
        raise ConfigError(
            "--sampled: only for the cycles objective; sbc simulate samples seconds per module"
        )
    from learning.evaluation import evaluate_strategy_timed
    from learning.time_solver import time_optimum_if_feasible

    announce_compilation("exact")
    exact = evaluate_strategy_timed(cm.product, cm.tls, cm.strategy, timing, max_cycles)
    optimum = time_optimum_if_feasible(cm.product, cm.tls, timing)
    return {
        "method": "exact",
        "objective": "time",
        "tls": cm.tls,
        "belt": f"{timing.belt.mode}, {timing.belt.cycle_s:g} s per cycle",
        "max_cycles": max_cycles,
        "reachable_states": exact.reachable_states,
        "forbidden_probability": exact.forbidden_probability,
        "missing_probability": exact.missing_probability,
        "truncated_probability": exact.truncated_probability,
        **timed_figures(exact, optimum),
    }
