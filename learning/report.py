"""A strategy's exact evaluation, and what every command prints and records for it.

One class for both objectives (the time-aware one adds seconds), one place for the
figures, so that the same strategy shows the same numbers wherever it is evaluated:
``sbc learn``, ``sbc evaluate``, :func:`sbc.api.evaluate` and a control model's
``metadata.evaluation``. The evaluators are :mod:`learning.exact` (cycles) and
:mod:`learning.time_exact` (seconds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

#: A strategy whose success probability is below 1 by more than this has no gap.
SUCCESS_TOLERANCE = 1e-9


def gap_percent(gap: float | None) -> float | str:
    """A gap as every command prints it: in percent of the optimum (the key says so,
    ``gap_percent``); "n/a" for no gap (a strategy that can fail, or no optimum).

    Args:
        gap: ``mean / optimum - 1`` (a fraction), or None.
    """
    return "n/a" if gap is None else 100.0 * gap


@dataclass(frozen=True)
class StrategyEvaluation:
    """A strategy's exact figures of merit from the episode-start distribution.

    Attributes:
        success_probability: P(the assembly completes within ``max_cycles`` cycles).
        mean_cycles: Expected cycles (decisions) of the episodes that complete (nan if
            none can).
        forbidden_probability: P(an episode is aborted by a forbidden action).
        missing_probability: P(an episode meets a state the strategy table lacks).
        truncated_probability: P(an episode is still running at the cycle cap).
        max_cycles: The cycle cap.
        reachable_states: Non-target states the strategy can meet from a start state.
    """

    #: ``"cycles"`` or ``"time"``: what :attr:`mean` and :meth:`gap` measure.
    objective: ClassVar[str] = "cycles"

    success_probability: float
    mean_cycles: float
    forbidden_probability: float
    missing_probability: float
    truncated_probability: float
    max_cycles: int
    reachable_states: int

    @property
    def always_succeeds(self) -> bool:
        """Success probability 1 up to :data:`SUCCESS_TOLERANCE`."""
        return self.success_probability >= 1.0 - SUCCESS_TOLERANCE

    @property
    def mean(self) -> float:
        """The objective's expected value per module (cycles here)."""
        return self.mean_cycles

    def gap(self, optimum: float | None) -> float | None:
        """``mean / optimum - 1``; None without an optimum or when the strategy can fail
        (a conditional mean of a failing strategy is no measure of quality)."""
        if optimum is None or not self.always_succeeds or not optimum > 0:
            return None
        return self.mean / optimum - 1.0

    def figures(self, optimum: float | None) -> dict[str, Any]:
        """The figures of merit every command prints for the strategy."""
        g = self.gap(optimum)
        return {
            "success_probability": self.success_probability,
            "mean_cycles": self.mean_cycles if math.isfinite(self.mean_cycles) else "n/a",
            "optimal_mean_cycles": "n/a" if optimum is None else optimum,
            # No gap for a strategy that can fail: its conditional mean says nothing.
            "gap_percent": gap_percent(g),
        }

    def record(self) -> dict[str, Any]:
        """The evaluation as a control model's metadata records it."""
        return {
            "method": "exact",
            "max_cycles": self.max_cycles,
            "success_probability": self.success_probability,
            "mean_cycles": self.mean_cycles,
            **self._rates(),
        }

    def _rates(self) -> dict[str, Any]:
        return {
            "forbidden_probability": self.forbidden_probability,
            "missing_probability": self.missing_probability,
            "truncated_probability": self.truncated_probability,
            "reachable_states": self.reachable_states,
        }


#: The evaluation of the paper's objective (cycles per module).
ExactEvaluation = StrategyEvaluation


@dataclass(frozen=True)
class TimedEvaluation(StrategyEvaluation):
    """:class:`StrategyEvaluation` on the time-aware model (``mean_cycles`` counts
    decisions).

    Attributes:
        mean_seconds: Expected seconds of the episodes that complete (nan if none can).
        mean_robot_seconds: Expected robot seconds of those episodes.
    """

    objective: ClassVar[str] = "time"

    mean_seconds: float = math.nan
    mean_robot_seconds: float = math.nan

    @property
    def mean(self) -> float:
        """Expected seconds per module."""
        return self.mean_seconds

    @property
    def robot_utilisation(self) -> float:
        """Expected robot seconds over expected seconds per module."""
        return self.mean_robot_seconds / self.mean_seconds if self.mean_seconds > 0 else math.nan

    def figures(self, optimum: float | None) -> dict[str, Any]:
        g = self.gap(optimum)
        finite = math.isfinite(self.mean_seconds)
        return {
            "success_probability": self.success_probability,
            "mean_seconds": self.mean_seconds if finite else "n/a",
            "mean_cycles": self.mean_cycles if finite else "n/a",
            "robot_utilisation": self.robot_utilisation if finite else "n/a",
            "optimal_mean_seconds": "n/a" if optimum is None else optimum,
            "gap_percent": gap_percent(g),
        }

    def record(self) -> dict[str, Any]:
        return {
            "method": "exact",
            "objective": "time",
            "max_cycles": self.max_cycles,
            "success_probability": self.success_probability,
            "mean_seconds": self.mean_seconds,
            "mean_cycles": self.mean_cycles,
            "robot_utilisation": self.robot_utilisation,
            **self._rates(),
        }
