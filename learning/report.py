"""What every command and the Python API print and record for an exact evaluation.

One place, so that the same strategy shows the same figures wherever it is evaluated:
``sbc learn``, ``sbc evaluate``, :func:`sbc.api.evaluate` and a control model's
``metadata.evaluation``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from learning.exact import ExactEvaluation
    from learning.time_exact import TimedEvaluation


def gap_percent(gap: float | None) -> float | str:
    """A gap as every command prints it: in percent of the optimum (the key says so,
    ``gap_percent``); "n/a" for no gap (a strategy that can fail, or no optimum).

    Args:
        gap: ``mean / optimum - 1`` (a fraction), or None.
    """
    return "n/a" if gap is None else 100.0 * gap


def timed_figures(ev: TimedEvaluation, optimum: float | None) -> dict[str, Any]:
    """The figures of merit of a strategy on the time-aware model (one exact evaluation)."""
    g = ev.gap(optimum)
    finite = math.isfinite(ev.mean_seconds)
    return {
        "success_probability": ev.success_probability,
        "mean_seconds": ev.mean_seconds if finite else "n/a",
        "mean_cycles": ev.mean_cycles if finite else "n/a",
        "robot_utilisation": ev.robot_utilisation if finite else "n/a",
        "optimal_mean_seconds": "n/a" if optimum is None else optimum,
        "gap_percent": gap_percent(g),
    }


def timed_record(ev: TimedEvaluation) -> dict[str, Any]:
    """A time-aware exact evaluation as a control model's metadata records it."""
    return {
        "method": "exact",
        "objective": "time",
        "max_cycles": ev.max_cycles,
        "success_probability": ev.success_probability,
        "mean_seconds": ev.mean_seconds,
        "mean_cycles": ev.mean_cycles,
        "robot_utilisation": ev.robot_utilisation,
        "forbidden_probability": ev.forbidden_probability,
        "missing_probability": ev.missing_probability,
        "truncated_probability": ev.truncated_probability,
        "reachable_states": ev.reachable_states,
    }


def exact_figures(ev: ExactEvaluation, optimum: float | None) -> dict[str, Any]:
    """The figures of merit every command prints for a strategy, from one exact
    evaluation, so that the same strategy shows the same numbers everywhere."""
    g = ev.gap(optimum)
    return {
        "success_probability": ev.success_probability,
        "mean_cycles": ev.mean_cycles if math.isfinite(ev.mean_cycles) else "n/a",
        "optimal_mean_cycles": "n/a" if optimum is None else optimum,
        # No gap for a strategy that can fail: its conditional mean says nothing.
        "gap_percent": gap_percent(g),
    }


def exact_record(ev: ExactEvaluation) -> dict[str, Any]:
    """An exact evaluation as a control model's metadata records it."""
    return {
        "method": "exact",
        "max_cycles": ev.max_cycles,
        "success_probability": ev.success_probability,
        "mean_cycles": ev.mean_cycles,
        "forbidden_probability": ev.forbidden_probability,
        "missing_probability": ev.missing_probability,
        "truncated_probability": ev.truncated_probability,
        "reachable_states": ev.reachable_states,
    }
