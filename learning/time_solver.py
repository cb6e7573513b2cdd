"""The exact solver of the time-aware model: minimal expected seconds per module.

Value iteration on the semi-MDP of :mod:`sbc.kernel.smdp`: ``V(s) = min_a [tau(s, a) + E V(s')]``
with ``tau`` the step's duration (:class:`sbc.kernel.timing.CellTiming`) and the expectation
over the ``(n+1)^L`` equally likely successors of a step of ``L`` belt shifts. As in the
cycle solver (:mod:`learning.solver`) the assembly mask only grows, so masks are solved
from the complete assembly down; a Pick&Place's value is one block sum of an already
solved mask at the step's level, a None's value one level-1 block sum of the mask being
solved, iterated to a fixed point. Ties go to the lowest action (None first) within a
relative 1e-12.

With a timing of one second per step and one shift (``uniform_timing(n, c, 0, 1)``)
this is exactly the cycle solver's problem (a test checks the two agree).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sbc.kernel.errors import ConfigError
from sbc.kernel.mdp import StateSpace, count_feasible, state_space
from sbc.kernel.product import Product, validate_tls
from sbc.kernel.timing import CellTiming

#: Largest state space the (vectorised) time solver takes on.
MAX_TIME_SOLVER_STATES = 20_000_000


@dataclass(frozen=True, eq=False)
class TimedSolution:
    """The time optimum of one product, belt and timing.

    Attributes:
        values: ``(masks, (n+1)^c)`` minimal expected seconds to complete the module.
        policy: Optimal action per state (same shape).
        optimal_mean_seconds: Expected seconds per module from the episode start
            (empty assembly, every TL uniform in 0..n).
    """

    product: Product
    tls: int
    timing: CellTiming
    masks: np.ndarray
    values: np.ndarray
    policy: np.ndarray
    optimal_mean_seconds: float

    @property
    def actions(self) -> np.ndarray:
        """The optimal action in every dense state (the target's entries unused)."""
        return self.policy.ravel().astype(np.int64)

    def action(self, mask: int, tl_parts: tuple[int, ...] | list[int]) -> int:
        """Optimal action in a state."""
        m = self.product.n_parts + 1
        i = int(np.searchsorted(self.masks, mask))
        return int(self.policy[i, sum(int(p) * m**k for k, p in enumerate(tl_parts))])


def _kept(digits: np.ndarray, c: int, m: int, level: np.ndarray) -> np.ndarray:
    """Belt digits that stay after ``level`` shifts, as the high part of a block index."""
    kept = np.zeros(digits.shape[0], dtype=np.int64)
    for k in range(c - 1, -1, -1):
        kept = np.where(k < c - level, kept * m + digits[:, k], kept)
    return kept


def _solve(space: StateSpace, timing: CellTiming, tol: float, max_iter: int):  # noqa: ANN202
    c, n, belts = space.tls, space.n_parts, space.belts
    m = n + 1
    n_masks = len(space.masks)
    full = n_masks - 1
    seconds_t, shifts_t = timing.tables()
    reach = timing.reachable_table()
    b = np.arange(belts, dtype=np.int64)
    digits = space.digits(b)
    none_block = b % (belts // m)
    v = np.zeros((n_masks, belts))
    pol = np.zeros((n_masks, belts), dtype=np.int8)
    # sums[L][j]: block sums of mask j's values over blocks of (n+1)^L states
    sums = {L: np.zeros((n_masks, belts // m**L)) for L in range(1, c + 1)}
    for mi in range(n_masks - 2, -1, -1):
        first = int(space.masks[mi] == 0)
        candidates = np.full((c + 1, belts), np.inf)
        for k in range(c):
            part = digits[:, k]
            j = np.where(part > 0, space.up[mi, np.maximum(part - 1, 0)], -1)
            ok = (j >= 0) & reach[first, k + 1, part]  # the rules and the belt's reach
            done = (j == full).astype(np.int64)
            sec = seconds_t[first, done, k + 1, part]
            level = np.minimum(shifts_t[first, done, k + 1, part], c)
            kept_digits = digits.copy()
            kept_digits[:, k] = 0
            kept = _kept(kept_digits, c, m, level)
            later = np.zeros(belts)
            for L in np.unique(level[ok & (done == 0)]):
                sel = ok & (done == 0) & (level == L)
                later[sel] = sums[L][j[sel], kept[sel]] / m**L
            val = np.where(done == 1, sec, sec + later)
            candidates[k + 1] = np.where(ok, val, np.inf)
        wait_s = seconds_t[first, 0, 0, 0]
        best_pick = candidates[1:].min(axis=0)
        vm = np.zeros(belts)  # from below: the iteration rises monotonically
        for _ in range(max_iter):
            wait = wait_s + vm.reshape(-1, m).sum(axis=1)[none_block] / m
            new = np.minimum(wait, best_pick)
            delta = float(np.max(np.abs(new - vm)))
            vm = new
            if delta <= tol * max(1.0, float(vm.max())):
                break
        else:
            raise ConfigError("the time solver did not converge; is a task time infinite?")
        candidates[0] = wait_s + vm.reshape(-1, m).sum(axis=1)[none_block] / m
        v[mi] = vm
        pol[mi] = np.argmax(candidates <= vm * (1 + 1e-12) + 1e-12, axis=0)
        for L in range(1, c + 1):
            sums[L][mi] = vm.reshape(-1, m**L).sum(axis=1)
    return v, pol


def solve_time(
    product: Product, tls: int, timing: CellTiming, tol: float = 1e-13, max_iter: int = 1_000_000
) -> TimedSolution:
    """The strategy of minimal expected seconds per module (see the module doc).

    Raises:
        ConfigError: beyond :data:`MAX_TIME_SOLVER_STATES` states, or if the timing is
            made for another cell.
    """
    validate_tls(tls)
    if timing.tls != tls or timing.n_parts != product.n_parts:
        raise ConfigError(
            f"timing {timing.source!r} is for c = {timing.tls} and {timing.n_parts} parts, "
            f"not c = {tls} and {product.n_parts}"
        )
    states = count_feasible(product) * (product.n_parts + 1) ** tls
    if states > MAX_TIME_SOLVER_STATES:
        raise ConfigError(
            f"the time solver would need {states:,} states for c = {tls} "
            f"(limit {MAX_TIME_SOLVER_STATES:,}); use fewer TLs or parts"
        )
    space = state_space(product, tls)
    v, pol = _solve(space, timing, tol, max_iter)
    return TimedSolution(product, tls, timing, space.masks, v, pol, float(v[0].mean()))


def time_optimum_if_feasible(product: Product, tls: int, timing: CellTiming) -> float | None:
    """The optimal expected seconds per module, or None when too large to solve."""
    try:
        return solve_time(product, tls, timing).optimal_mean_seconds
    except ConfigError:
        return None
