"""Closed forms the line is validated against: the M/G/1/K queue.

A line whose upstream section delivers Poisson arrivals (rate ``lambda``) into a buffer
of ``B`` places, in front of a robot that takes one part at a time (service time ``T``),
is an M/G/1/K queue with ``K`` places in the system:

- ``on_full = "lose"``: a part that finds the buffer full is lost: ``K = B + 1`` (the
  buffer and the part in service).
- ``on_full = "block"`` (blocking after service): the upstream section holds its
  finished part and produces nothing until it can deliver. The held part is one more
  place, and because Poisson production is memoryless, "production stops while
  blocked and restarts afterwards" has the same law as "arrivals continue and are
  lost while full": ``K = B + 2``, and the blocked fraction of time is ``p_K``.

The solution is the classical one (Gross and Harris, *Fundamentals of Queueing Theory*,
section 5.1.2): the number left behind by departures is a Markov chain on ``0..K-1``
whose steps are the arrivals during one service, ``a_k = P(k arrivals in T)``; its
stationary law ``pi`` gives the time-average law ``p_j = pi_j / (pi_0 + rho)`` for
``j < K`` and ``p_K = 1 - 1 / (pi_0 + rho)``, with ``rho = lambda E[T]``. For
exponential service this is the M/M/1/K formula (a test checks both agree).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sbc.kernel.errors import LineError


@dataclass(frozen=True)
class QueueFigures:
    """Long-run figures of an M/G/1/K queue.

    Attributes:
        places: K, the most parts in the system.
        probabilities: ``p_0..p_K``, the time-average law of the number in the system.
        throughput_per_s: Parts served per second, ``lambda (1 - p_K)``.
        full_probability: ``p_K``: the blocked fraction of time (block) or the loss
            probability of an arrival (lose; arrivals see time averages, PASTA).
        mean_in_system: Expected number in the system.
    """

    places: int
    probabilities: np.ndarray
    throughput_per_s: float
    full_probability: float
    mean_in_system: float

    def mean_buffer_level(self, capacity: int) -> float:
        """Expected parts in a buffer of ``capacity`` places (the part in service and a
        part held by a blocked upstream section not counted)."""
        n = np.arange(self.places + 1)
        return float(np.sum(self.probabilities * np.clip(n - 1, 0, capacity)))


def arrivals_during_service(rate_per_s: float, service: str, mean_s: float,
                            fixed_s: float, count: int) -> np.ndarray:  # fmt: skip
    """``a_0..a_{count-1}``: probabilities of k Poisson arrivals during one service.

    Args:
        rate_per_s: Arrival rate lambda.
        service: ``"deterministic"`` (T = ``fixed_s + mean_s``) or ``"exponential"``
            (T = ``fixed_s`` + an exponential of mean ``mean_s``).
        mean_s: The deterministic duration, or the exponential part's mean.
        fixed_s: A constant added to every service (the belt's advance).
        count: How many probabilities.
    """
    k = np.arange(count)
    if service == "deterministic":
        x = rate_per_s * (fixed_s + mean_s)
        return np.exp(k * math.log(x) - x - _log_factorials(count)) if x > 0 else (k == 0) * 1.0
    if service != "exponential":
        raise LineError(f"service: expected 'deterministic' or 'exponential', got {service!r}")
    # arrivals during an exponential: geometric; during the constant: Poisson; T is the
    # sum, so the counts add and their laws convolve
    q = rate_per_s * mean_s / (1.0 + rate_per_s * mean_s)
    geometric = (1.0 - q) * q**k
    x = rate_per_s * fixed_s
    poisson = np.exp(k * math.log(x) - x - _log_factorials(count)) if x > 0 else (k == 0) * 1.0
    return np.convolve(poisson, geometric)[:count]


def _log_factorials(count: int) -> np.ndarray:
    return np.array([math.lgamma(i + 1.0) for i in range(count)])


def mg1k(rate_per_s: float, places: int, service: str, mean_s: float,
         fixed_s: float = 0.0) -> QueueFigures:  # fmt: skip
    """The long-run figures of an M/G/1/K queue (see the module doc).

    Raises:
        LineError: for a rate or time that is not positive, or fewer than one place.
    """
    if not (rate_per_s > 0 and math.isfinite(rate_per_s)):
        raise LineError(f"rate_per_s: expected a positive rate, got {rate_per_s!r}")
    if not (mean_s + fixed_s > 0 and math.isfinite(mean_s + fixed_s)):
        raise LineError(f"service time: expected positive seconds, got {mean_s + fixed_s!r}")
    if places < 1:
        raise LineError(f"places: expected at least 1, got {places}")
    big_k = int(places)
    a = arrivals_during_service(rate_per_s, service, mean_s, fixed_s, big_k)
    tail = np.maximum(0.0, 1.0 - np.cumsum(a))  # P(A > k)
    # Embedded chain on 0..K-1: from i (i >= 1) to min(i - 1 + A, K - 1); from 0 as from 1.
    p = np.zeros((big_k, big_k))
    for i in range(big_k):
        start = max(i - 1, 0)
        for j in range(start, big_k - 1):
            p[i, j] = a[j - start]
        p[i, big_k - 1] = tail[big_k - 2 - start] if big_k - 2 - start >= 0 else 1.0
    # stationary law: pi (P - I) = 0, sum pi = 1
    m = np.vstack([(p - np.eye(big_k)).T, np.ones(big_k)])
    rhs = np.zeros(big_k + 1)
    rhs[-1] = 1.0
    pi = np.linalg.lstsq(m, rhs, rcond=None)[0]
    rho = rate_per_s * (mean_s + fixed_s)
    probs = np.empty(big_k + 1)
    probs[:big_k] = pi / (pi[0] + rho)
    probs[big_k] = 1.0 - 1.0 / (pi[0] + rho)
    return QueueFigures(
        places=big_k,
        probabilities=probs,
        throughput_per_s=rate_per_s * (1.0 - probs[big_k]),
        full_probability=float(probs[big_k]),
        mean_in_system=float(np.sum(np.arange(big_k + 1) * probs)),
    )


def mm1k(rate_per_s: float, places: int, mean_s: float) -> QueueFigures:
    """The M/M/1/K closed form ``p_j = rho^j (1 - rho) / (1 - rho^(K+1))``."""
    rho = rate_per_s * mean_s
    j = np.arange(places + 1)
    probs = np.full(places + 1, 1.0 / (places + 1)) if abs(rho - 1) < 1e-12 else (
        rho**j * (1 - rho) / (1 - rho ** (places + 1))
    )  # fmt: skip
    return QueueFigures(places, probs, rate_per_s * (1 - probs[-1]), float(probs[-1]),
                        float(np.sum(j * probs)))  # fmt: skip


def line_places(capacity: int, on_full: str) -> int:
    """K of the M/G/1/K queue a line with a buffer of ``capacity`` places is."""
    return capacity + (2 if on_full == "block" else 1)
