"""The line against queueing theory: configurations of it that are M/M/1/K and M/D/1/K.

A one-part product on one TL of an indexed belt, fed by Poisson arrivals, is a single
server queue: at every belt advance TL 1 takes the buffer's first part and the robot,
which mounts every part it is given (each completes a module), serves it for its task
time plus the belt's advance. With a 10 ms advance the service is the robot's task
time (deterministic with ``durations = "table"``, exponential with ``"exponential"``)
plus 10 ms, which :func:`line_models.queueing.mg1k` takes exactly; the one thing the
queue does not have is that an idle robot looks at TL 1 only every 10 ms (a part that
finds the line empty waits up to 10 ms, under 0.7 % of a service here, before its
service starts). Every figure is judged against the closed form with a 95 %
confidence interval over independent replications.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from line_models.config import Arrivals, LineConfig
from line_models.queueing import QueueFigures, line_places, mg1k
from line_models.sim import Line
from sbc.kernel.product import Product, parse_product
from sbc.kernel.timing import uniform_timing

#: Two-sided 95 % Student-t quantiles by degrees of freedom (replications - 1).
_T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262, 10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131,
        16: 2.120, 17: 2.110, 18: 2.101, 19: 2.093}  # fmt: skip
#: The belt's advance in the queue configurations (seconds).
ADVANCE_S = 0.01


@dataclass(frozen=True)
class QueueCase:
    """One queue configuration of the line.

    Attributes:
        name: Shown in tables.
        rate_per_s: Poisson arrival rate.
        capacity: Buffer places B.
        on_full: ``"block"`` or ``"lose"``.
        service: ``"deterministic"`` or ``"exponential"``.
        service_s: The robot's (mean) task time.
    """

    name: str
    rate_per_s: float
    capacity: int
    on_full: str
    service: str
    service_s: float

    def theory(self) -> QueueFigures:
        """The M/G/1/K closed form of this configuration."""
        k = line_places(self.capacity, self.on_full)
        return mg1k(self.rate_per_s, k, self.service, self.service_s, ADVANCE_S)


@dataclass(frozen=True)
class Measured:
    """A figure over replications: mean and 95 % half-width."""

    mean: float
    ci95: float

    def covers(self, value: float) -> bool:
        return abs(self.mean - value) <= self.ci95


def one_part_product() -> Product:
    """A product of one part (every mount completes a module)."""
    data = {"product": {"name": "one part", "rules": []}, "parts": [{"number": 1, "name": "p"}]}
    return parse_product(data, "<queue validation>")[0]


def queue_line(case: QueueCase, seed: int) -> Line:
    """The line of ``case`` with one seed."""
    config = LineConfig(
        name=case.name,
        arrivals=Arrivals(process="poisson", rate_per_s=case.rate_per_s, weights=(1.0,)),
        buffer_capacity=case.capacity,
        durations="table" if case.service == "deterministic" else "exponential",
        on_full=case.on_full,
        source="<queue validation>",
    )
    timing = uniform_timing(1, 1, case.service_s, cycle_s=ADVANCE_S)
    return Line(one_part_product(), 1, timing, config, seed)


def _take_any(state: tuple[int, ...]) -> int:
    return 1 if state[1] else 0


def simulate(case: QueueCase, hours: float, seeds: range) -> dict[str, Measured]:
    """Throughput, full probability and mean buffer level of ``case`` over replications.

    The full probability is the blocked fraction of time (block) or the fraction of
    arrivals lost (lose).
    """
    out: dict[str, list[float]] = {"throughput_per_s": [], "full": [], "buffer": []}
    total = hours * 3600.0
    for seed in seeds:
        line = queue_line(case, seed)
        line.run(_take_any, hours)
        cnt = line.count
        out["throughput_per_s"].append(cnt.mounted / total)
        if case.on_full == "block":
            out["full"].append(line.buffer.blocked_seconds() / total)
        else:
            offered = cnt.lost + sum(cnt.arrivals_by_part)
            out["full"].append(cnt.lost / offered if offered else math.nan)
        out["buffer"].append(line.buffer.mean_level())
    return {k: _mean_ci(v) for k, v in out.items()}


def _mean_ci(values: list[float]) -> Measured:
    x = np.asarray(values, dtype=float)
    if x.size < 2:
        return Measured(float(x.mean()), math.nan)
    return Measured(float(x.mean()), _T95[x.size - 1] * float(x.std(ddof=1)) / math.sqrt(x.size))


#: The configurations the test and the benchmark check (one with no buffer at all).
CASES = (
    QueueCase("M/M/1, B = 0, block", 0.4, 0, "block", "exponential", 2.0),
    QueueCase("M/M/1, B = 3, block", 0.6, 3, "block", "exponential", 1.5),
    QueueCase("M/M/1, B = 3, lose", 0.6, 3, "lose", "exponential", 1.5),
    QueueCase("M/D/1, B = 0, block", 0.4, 0, "block", "deterministic", 2.0),
    QueueCase("M/D/1, B = 6, block", 0.6, 6, "block", "deterministic", 1.6),
    QueueCase("M/D/1, B = 2, lose", 0.5, 2, "lose", "deterministic", 1.8),
)
