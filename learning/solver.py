"""The exact solver: value iteration on the known model T, R.

It computes the minimal expected number of cycles to complete the assembly from every
state, and a strategy that attains it. This is the ground truth for tests and reports.

The assembly mask only grows, so masks are solved from the complete assembly down; within
one mask only None keeps the mask, and the belt values are iterated to a fixed point.
Small spaces use the vectorised :func:`_solve_numpy` (no compiled code to load); larger
ones :func:`learning.solver_kernel.solve_compiled`, which iterates the ``(n+1)^(c-1)``
wait values of a mask in place and adds the geometric tail of the iteration once its
rate has settled (the module at n = 16, c = 4, 2.7 M states, in about half a second).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sbc.kernel.errors import ConfigError
from sbc.kernel.mdp import StateSpace, state_count, state_space
from sbc.kernel.product import Product

#: Up to this many states the vectorised solver is used (no compiled code to load:
#: `sbc solve` on the 3-TL module starts and finishes in a fraction of a second).
NUMPY_SOLVER_STATES = 200_000


def _solve_numpy(space: StateSpace, tol: float, max_iter: int) -> tuple[np.ndarray, np.ndarray]:
    """The same value iteration as the compiled solver, vectorised over the belt.

    Masks are solved from the complete assembly down; the ``n + 1`` successors of a state
    are one block of the next mask's values, so a Pick&Place's value is one block sum of
    an already solved mask, and a None's value one block sum of the mask being solved.
    Ties go to the lowest action (None first) within 1e-12, as in the compiled solver.
    """
    c, m, belts = space.tls, space.n_parts + 1, space.belts
    n_masks = len(space.masks)
    full = n_masks - 1
    b = np.arange(belts, dtype=np.int64)
    digits = space.digits(b)  # (belts, c): tl_1 .. tl_c
    weights = m ** np.arange(c, dtype=np.int64)
    none_block = b % (belts // m)  # after None: (tl_1 .. tl_{c-1}) moves up one place
    pick_block = []
    for k in range(c):
        kept = digits[:, : c - 1].copy()
        if k < c - 1:
            kept[:, k] = 0  # the picked TL is empty before the shift
        pick_block.append((kept * weights[: c - 1]).sum(axis=1))
    v = np.zeros((n_masks, belts))
    pol = np.zeros((n_masks, belts), dtype=np.int8)
    sums = np.zeros((n_masks, belts // m))
    for mi in range(n_masks - 2, -1, -1):
        candidates = np.full((c + 1, belts), np.inf)
        for k in range(c):
            part = digits[:, k]
            j = np.where(part > 0, space.up[mi, np.maximum(part - 1, 0)], -1)
            ok = j >= 0
            val = np.where(j == full, 1.0, 1.0 + sums[np.maximum(j, 0), pick_block[k]] / m)
            candidates[k + 1] = np.where(ok, val, np.inf)
        best_pick = candidates[1:].min(axis=0)
        vm = np.zeros(belts)
        for _ in range(max_iter):
            wait = 1.0 + vm.reshape(-1, m).sum(axis=1)[none_block] / m
            new = np.minimum(wait, best_pick)
            delta = float(np.max(np.abs(new - vm)))
            vm = new
            if delta < tol:
                break
        candidates[0] = 1.0 + vm.reshape(-1, m).sum(axis=1)[none_block] / m
        v[mi] = vm
        pol[mi] = np.argmax(candidates <= vm + 1e-12, axis=0)  # the lowest near-best action
        sums[mi] = vm.reshape(-1, m).sum(axis=1)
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


def solve(product: Product, tls: int, tol: float = 1e-13, max_iter: int = 100_000) -> Solution:
    """Value iteration for the minimal expected number of cycles (see module doc).

    Raises:
        ConfigError: if the state space exceeds ``MAX_SOLVER_STATES``.
    """
    states = state_count(product, tls)
    if states > MAX_SOLVER_STATES:
        raise ConfigError(
            f"the exact solver would need {states:,} states for c = {tls} "
            f"(limit {MAX_SOLVER_STATES:,}); use fewer TLs or parts"
        )
    if states <= NUMPY_SOLVER_STATES:
        space = state_space(product, tls)
        masks = space.masks
        v, pol = _solve_numpy(space, tol, max_iter)
    else:
        from learning.solver_kernel import solve_compiled
        from sbc.kernel.mdp import feasible_masks

        masks = np.array(feasible_masks(product), dtype=np.int64)
        prereq = np.array(product.prerequisite_masks, dtype=np.int64)
        v, pol = solve_compiled(masks, masks, prereq, product.n_parts, tls, tol, max_iter)
    start = float(v[0].mean())
    return Solution(product, tls, masks, v, pol, start)


def optimum_if_feasible(product: Product, tls: int) -> float | None:
    """The optimal expected cycles, or None when the state space is too large to solve."""
    try:
        return solve(product, tls).optimal_mean_cycles
    except ConfigError:
        return None
