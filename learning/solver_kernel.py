"""The compiled exact solver, for state spaces too large for the vectorised one.

Same algorithm as :func:`learning.solver._solve_numpy` (masks from the complete assembly
down, belt values iterated to a fixed point within a mask, ties to the lowest action);
tests check the two agree.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def solve_compiled(masks, mask_index_keys, prereq, n, c, tol, max_iter):  # noqa: ANN001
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
