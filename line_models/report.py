"""What a line run reports: throughput with its confidence interval, the robot, the
parts, the buffer. Every figure is simulated time; nothing here reads a wall clock."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from line_models.sim import Line

#: Two-sided 95 % Student-t quantiles by degrees of freedom (batch means).
_T95 = {4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228, 11: 2.201,
        12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120, 17: 2.110, 18: 2.101,
        19: 2.093}  # fmt: skip
#: Batches of consecutive modules for the confidence interval (module times are
#: slightly correlated through the belt a module leaves to the next).
BATCHES = 20
#: Fewest modules per batch.
MIN_BATCH = 5


def batch_means_ci(durations: np.ndarray) -> float:
    """Half-width of the 95 % confidence interval of the mean of ``durations`` by batch
    means (up to :data:`BATCHES` batches of at least :data:`MIN_BATCH`; nan if fewer
    than five batches can be formed)."""
    k = min(BATCHES, len(durations) // MIN_BATCH)
    if k < 5:
        return math.nan
    size = len(durations) // k
    means = durations[: k * size].reshape(k, size).mean(axis=1)
    return _T95[k - 1] * float(means.std(ddof=1)) / math.sqrt(k)


@dataclass(frozen=True)
class LineReport:
    """The figures of one run (see :meth:`as_dict` for what is printed)."""

    name: str
    hours: float
    seed: int
    belt: str
    durations: str
    modules: int
    seconds_per_module: float
    seconds_per_module_ci95: float
    robot_utilisation: float
    decisions: int
    waits: int
    parts_arrived: int
    arrivals_by_part: tuple[int, ...]
    parts_mounted: int
    parts_passed_by: int
    passed_by_part: tuple[int, ...]
    tl1_empty_fraction: float
    buffer_capacity: int
    buffer_mean_level: float
    buffer_max_level: int
    upstream_blocked_fraction: float
    buffer_on_full: str = "block"
    parts_lost: int = 0

    @property
    def modules_per_hour(self) -> float:
        """``3600 / seconds_per_module``: the estimator its interval is built around (a
        count over the hours would also count the start-up and the unfinished module)."""
        s = self.seconds_per_module
        return 3600.0 / s if self.modules and s > 0 else 0.0

    @property
    def modules_per_hour_ci95(self) -> float:
        """The interval of ``3600 / seconds_per_module`` (delta method)."""
        s, h = self.seconds_per_module, self.seconds_per_module_ci95
        return 3600.0 * h / (s * s) if s > 0 and math.isfinite(h) else math.nan

    def as_dict(self) -> dict[str, Any]:
        """``key: value`` figures, as ``sbc simulate`` prints them."""
        note = ""
        if self.modules == 0:
            note = "no module completed (arrivals too slow for the horizon?)"
        elif self.upstream_blocked_fraction > 0.5:
            note = "blocked: the upstream section delivers more than the cell takes"
        elif self.parts_lost > self.parts_arrived:
            note = "lost: more parts find the buffer full than enter it"
        elif self.tl1_empty_fraction > 0.5:
            note = "starved: the upstream section delivers less than the robot could mount"
        out: dict[str, Any] = {
            "line": self.name,
            "hours": self.hours,
            "seed": self.seed,
            "belt": self.belt,
            "durations": self.durations,
            "modules": self.modules,
            "modules_per_hour": self.modules_per_hour,
            "modules_per_hour_ci95": self.modules_per_hour_ci95,
            "seconds_per_module": self.seconds_per_module if self.modules else "n/a",
            "seconds_per_module_ci95": self.seconds_per_module_ci95,
            "robot_utilisation": self.robot_utilisation,
            "decisions": self.decisions,
            "waits": self.waits,
            "parts_arrived": self.parts_arrived,
            "arrivals_by_part": ",".join(map(str, self.arrivals_by_part)),
            "parts_mounted": self.parts_mounted,
            "parts_passed_by": self.parts_passed_by,
            "passed_by_part": ",".join(map(str, self.passed_by_part)),
            "tl1_empty_fraction": self.tl1_empty_fraction,
            "buffer_capacity": self.buffer_capacity,
            "buffer_mean_level": self.buffer_mean_level,
            "buffer_max_level": self.buffer_max_level,
            "buffer_on_full": self.buffer_on_full,
            "upstream_blocked_fraction": self.upstream_blocked_fraction,
            "parts_lost": self.parts_lost,
        }
        if note:
            out["note"] = note
        return out


def report(line: Line, hours: float) -> LineReport:
    """The figures of a line that has run for ``hours`` hours."""
    cnt = line.count
    done = np.array(cnt.completions_s)
    durations = np.diff(np.concatenate([[0.0], done])) if done.size else np.zeros(0)
    total_s = float(hours) * 3600.0
    belt = line.timing.belt
    return LineReport(
        name=line.config.name,
        hours=float(hours),
        seed=line.seed,
        belt=f"{belt.mode}, {belt.cycle_s:g} s per cycle",
        durations=line.config.durations,
        modules=int(done.size),
        seconds_per_module=float(durations.mean()) if done.size else math.nan,
        seconds_per_module_ci95=batch_means_ci(durations),
        robot_utilisation=min(1.0, cnt.robot_busy_s / total_s),
        decisions=cnt.decisions,
        waits=cnt.waits,
        parts_arrived=int(sum(cnt.arrivals_by_part)),
        arrivals_by_part=tuple(cnt.arrivals_by_part[1:]),
        parts_mounted=cnt.mounted,
        parts_passed_by=cnt.passed_by,
        passed_by_part=tuple(cnt.passed_by_part[1:]),
        tl1_empty_fraction=cnt.tl1_empty / cnt.advances if cnt.advances else math.nan,
        buffer_capacity=line.buffer.capacity,
        buffer_mean_level=line.buffer.mean_level(),
        buffer_max_level=line.buffer.max_level,
        upstream_blocked_fraction=line.buffer.blocked_seconds() / total_s,
        buffer_on_full=line.config.on_full,
        parts_lost=cnt.lost,
    )
