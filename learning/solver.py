"""The exact solver: value iteration on the known model T, R.

It computes the minimal expected number of cycles to complete the assembly from every
state, and a strategy that attains it. This is the ground truth for tests and reports.

The assembly mask only grows, so masks are solved from the complete assembly down; within
one mask only None keeps the mask, and the belt values are iterated to a fixed point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from learning.counting import feasible_masks
from sbc.errors import ConfigError
from sbc.product import Product, validate_tls


@njit(cache=True)
def _solve(masks, mask_index_keys, prereq, n, c, tol, max_iter):  # noqa: ANN001
    m = n + 1
    belt = m**c
    n_masks = masks.shape[0]
    v = np.zeros((n_masks, belt))
    pol = np.zeros((n_masks, belt), dtype=np.int8)
    full = (np.int64(1) << np.int64(n)) - 1
    digits = np.zeros(c, dtype=np.int64)
    # powers[k]: weight of tl_{k+1} in the belt index (tl_1 least significant)
    powers = np.ones(c, dtype=np.int64)
    for k in range(1, c):
        powers[k] = powers[k - 1] * m
    pick_val = np.zeros((belt, c + 1))
    for mi in range(n_masks - 1, -1, -1):
        mask = masks[mi]
        if mask == full:
            continue
        # Pick&Place values depend only on larger masks (already solved).
        for b in range(belt):
            rem = b
            for k in range(c):
                digits[k] = rem % m
                rem //= m
            for k in range(c):
                part = digits[k]
                pick_val[b, k + 1] = np.inf
                if part == 0:
                    continue
                bit = np.int64(1) << np.int64(part - 1)
                if mask & bit or (mask & prereq[part - 1]) != prereq[part - 1]:
                    continue
                m2 = mask | bit
                if m2 == full:
                    pick_val[b, k + 1] = 1.0
                    continue
                j = np.searchsorted(mask_index_keys, m2)
                # after the pick TL k is empty, then the belt shifts
                base = 0
                for kk in range(c - 1):
                    d = 0 if kk == k else digits[kk]
                    base += d * powers[kk + 1]
                acc = 0.0
                for new in range(m):
                    acc += v[j, base + new]
                pick_val[b, k + 1] = 1.0 + acc / m
        it = 0
        while True:
            delta = 0.0
            for b in range(belt):
                base = (b % powers[c - 1] if c > 1 else 0) * m if c > 1 else 0
                acc = 0.0
                for new in range(m):
                    acc += v[mi, base + new]
                best = 1.0 + acc / m
                act = 0
                for a in range(1, c + 1):
                    if pick_val[b, a] < best - 1e-12:
                        best = pick_val[b, a]
                        act = a
                d = abs(best - v[mi, b])
                if d > delta:
                    delta = d
                v[mi, b] = best
                pol[mi, b] = act
            it += 1
            if delta < tol or it >= max_iter:
                break
    return v, pol


@dataclass(frozen=True)
class Solution:
    """The optimum of one product and belt.

    Attributes:
        masks: Feasible assembly masks (sorted).
        values: ``(masks, (n+1)^c)`` minimal expected cycles to completion.
        policy: Optimal action per state (same shape).
        optimal_mean_cycles: Expected cycles from the episode start (empty assembly,
            uniform belt).
    """

    product: Product
    tls: int
    masks: np.ndarray
    values: np.ndarray
    policy: np.ndarray
    optimal_mean_cycles: float

    def belt_index(self, tl_parts: tuple[int, ...] | list[int]) -> int:
        """Column of a belt allocation (tl_1 least significant, base n+1)."""
        m = self.product.n_parts + 1
        return int(sum(int(p) * m**k for k, p in enumerate(tl_parts)))

    def action(self, mask: int, tl_parts: tuple[int, ...] | list[int]) -> int:
        """Optimal action in a state."""
        i = int(np.searchsorted(self.masks, mask))
        return int(self.policy[i, self.belt_index(tl_parts)])

    def value(self, mask: int, tl_parts: tuple[int, ...] | list[int]) -> float:
        """Minimal expected cycles to completion from a state."""
        i = int(np.searchsorted(self.masks, mask))
        return float(self.values[i, self.belt_index(tl_parts)])


#: Largest state space the solver takes on (about 10 bytes of memory a state).
MAX_SOLVER_STATES = 50_000_000


def solve(product: Product, tls: int, tol: float = 1e-10, max_iter: int = 100_000) -> Solution:
    """Value iteration for the minimal expected number of cycles (see module doc).

    Raises:
        ConfigError: if the state space exceeds ``MAX_SOLVER_STATES``.
    """
    validate_tls(tls)
    masks = np.array(feasible_masks(product), dtype=np.int64)
    states = len(masks) * (product.n_parts + 1) ** tls
    if states > MAX_SOLVER_STATES:
        raise ConfigError(
            f"the exact solver would need {states:,} states for c = {tls} "
            f"(limit {MAX_SOLVER_STATES:,}); use fewer TLs or parts"
        )
    prereq = np.array(product.prerequisite_masks, dtype=np.int64)
    v, pol = _solve(masks, masks, prereq, product.n_parts, tls, tol, max_iter)
    start = float(v[0].mean())
    return Solution(product, tls, masks, v, pol, start)


def optimum_if_feasible(product: Product, tls: int) -> float | None:
    """The optimal expected cycles, or None when the state space is too large to solve."""
    try:
        return solve(product, tls).optimal_mean_cycles
    except ConfigError:
        return None
