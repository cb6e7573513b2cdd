"""The compiled exact solver, for state spaces too large for the vectorised one.

Same Bellman equations and tie rule as :func:`learning.solver._solve_numpy` (masks from
the complete assembly down; ties to the lowest action, None first, within 1e-12); tests
check that the two agree. What makes it fast on millions of states:

- The assembly mask only grows, so a Pick&Place's value depends on masks already solved
  (computed once per state, :func:`_pick_values`). Only None keeps the mask: within a mask
  the unknowns are the *wait values* ``W(x) = 1 + mean_r v(r, x)`` of the ``(n+1)^(c-1)``
  belt blocks ``x = (tl_1 .. tl_{c-1})``, with ``v(b) = min(best pick(b), W(block(b)))``
  — a fixed point iterated in place (Gauss-Seidel) on ``(n+1)^(c-1)`` values instead of
  ``(n+1)^c``.
- The iteration converges geometrically at the rate of waiting without a pick (close to 1
  for masks where one part in n + 1 is mountable: hundreds of sweeps). Once the sweep-to-
  sweep ratio ``rho`` of the largest change settles, the remaining geometric tail is added
  in one go (``W += dW * rho / (1 - rho)``, a vector Aitken step). This only changes where
  the iteration goes next, never when it stops: every mask still ends on a sweep whose
  largest change is below ``tol``, so the result is a fixed point to the same tolerance.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _pick_values(mi, masks, mask_index_keys, prereq, n, c, sums, pick_val):  # noqa: ANN001
    """``pick_val[b, k]``: value of Pick&Place from TL k + 1 in belt b of mask ``mi``
    (inf where forbidden); ``sums[j, x]`` holds ``sum_r v(j, r + (n+1) x)`` of solved masks."""
    m = n + 1
    belt = pick_val.shape[0]
    full = (np.int64(1) << np.int64(n)) - 1
    mask = masks[mi]
    digits = np.zeros(c, dtype=np.int64)
    powers = np.ones(c, dtype=np.int64)
    for k in range(1, c):
        powers[k] = powers[k - 1] * m
    for b in range(belt):
        rem = b
        block = 0  # block of (tl_1 .. tl_{c-1}) after the shift
        for k in range(c):
            digits[k] = rem % m
            rem //= m
            if k < c - 1:
                block += digits[k] * powers[k]
        for k in range(c):
            pick_val[b, k] = np.inf
            part = digits[k]
            if part == 0:
                continue
            bit = np.int64(1) << np.int64(part - 1)
            if mask & bit or (mask & prereq[part - 1]) != prereq[part - 1]:
                continue
            m2 = mask | bit
            if m2 == full:
                pick_val[b, k] = 1.0
                continue
            j = np.searchsorted(mask_index_keys, m2)
            x = block - digits[k] * powers[k] if k < c - 1 else block  # TL k emptied
            pick_val[b, k] = 1.0 + sums[j, x] / m


@njit(cache=True)
def _wait_values(best, m, tol, max_iter, w, dw):  # noqa: ANN001
    """Solve ``W(x) = 1 + mean_r min(best[r + m x], W((r + m x) mod B))`` in place in ``w``."""
    blocks = w.shape[0]
    prev_delta = 0.0
    prev_rho = 2.0
    since_jump = 0
    for _ in range(max_iter):
        delta = 0.0
        for x in range(blocks):
            acc = 0.0
            base = x * m
            for r in range(m):
                b = base + r
                wb = w[b % blocks]
                pb = best[b]
                acc += pb if pb < wb else wb
            new = 1.0 + acc / m
            d = new - w[x]
            dw[x] = d
            w[x] = new
            if abs(d) > delta:
                delta = abs(d)
        if delta < tol:
            return
        since_jump += 1
        rho = delta / prev_delta if prev_delta > 0.0 else 2.0
        prev_delta = delta
        if since_jump >= 3 and 0.0 < rho < 0.9999 and abs(rho - prev_rho) < 1e-3 * (1.0 - rho):
            jump = rho / (1.0 - rho)
            for x in range(blocks):
                w[x] += dw[x] * jump
            since_jump = 0
            prev_delta = 0.0
            rho = 2.0
        prev_rho = rho


@njit(cache=True)
def solve_compiled(masks, mask_index_keys, prereq, n, c, tol, max_iter):  # noqa: ANN001, ANN201
    """Optimal values and actions of every state: ``(masks, (n+1)^c)`` arrays."""
    m = n + 1
    belt = m**c
    blocks = belt // m
    n_masks = masks.shape[0]
    v = np.zeros((n_masks, belt))
    pol = np.zeros((n_masks, belt), dtype=np.int8)
    sums = np.zeros((n_masks, blocks))
    full = (np.int64(1) << np.int64(n)) - 1
    pick_val = np.zeros((belt, c))
    best = np.zeros(belt)
    w = np.zeros(blocks)
    dw = np.zeros(blocks)
    for mi in range(n_masks - 1, -1, -1):
        if masks[mi] == full:
            continue  # the target: value 0, sums 0
        _pick_values(mi, masks, mask_index_keys, prereq, n, c, sums, pick_val)
        for b in range(belt):
            lo = np.inf
            for k in range(c):
                if pick_val[b, k] < lo:
                    lo = pick_val[b, k]
            best[b] = lo
        w[:] = 0.0
        _wait_values(best, m, tol, max_iter, w, dw)
        for b in range(belt):
            x = b % blocks
            wait = w[x]
            val = best[b] if best[b] < wait else wait
            v[mi, b] = val
            sums[mi, b // m] += val
        for b in range(belt):  # ties to the lowest action, None first, within 1e-12
            wait = 1.0 + sums[mi, b % blocks] / m
            top = wait
            act = 0
            for k in range(c):
                if pick_val[b, k] < top - 1e-12:
                    top = pick_val[b, k]
                    act = k + 1
            pol[mi, b] = act
    return v, pol
