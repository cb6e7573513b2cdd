"""Exact evaluation of a strategy: policy evaluation on the known MDP.

A strategy is a deterministic policy on a finite MDP whose transition probabilities are
known exactly (a new part, uniform in 0..n, arrives on TL 1 after every permitted
action). Its figures of merit therefore need no sampling: this module computes, from
the episode-start distribution (empty assembly, every TL uniform in 0..n),

- the probability that an episode completes the assembly within the cycle cap,
- the expected cycles of the episodes that complete (conditional mean),
- the probabilities that an episode is aborted by a forbidden action, meets a state a
  strategy table does not hold, or is cut at the cycle cap (truncated),

exactly as the sampled evaluator (:func:`learning.kernel.evaluate`) defines them, so
that its estimates converge to these numbers.

Method: finite-horizon policy evaluation. With ``t`` cycles left, the success
probability ``P_t(s)`` and ``G_t(s) = E[cycles * 1{success within t}]`` of a state follow
from those of its successors with ``t - 1`` cycles left. The ``n + 1`` successors of a
state differ only in the new part on TL 1, so they are one contiguous block of the
state array (belt index ``tl_1 + (n+1) tl_2 + ...``), and one block sum per iteration
serves every state that leads into it. The iteration starts from zero and runs for
``max_cycles`` cycles, or until an iteration changes no value by more than
``1e-15`` (relative): from then on the values are fixed to floating-point precision.

Why a gap can never be negative: if the success probability is at least ``1 - d``, the
conditional mean is at least ``E* - d (cap + V_max)`` (follow the strategy, and if it has
not finished by the cap, switch to the optimal one), so for ``d <= 1e-9`` the relative gap
is above ``-1e-7``. :meth:`ExactEvaluation.gap` reports a gap only for such strategies.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from learning import kernel as K
from learning.model import DEFAULT_MAX_CYCLES
from learning.report import ExactEvaluation
from sbc.kernel.mdp import (
    COMPLETES,
    FORBIDDEN,
    MISSING,
    NORMAL,
    TARGET,
    StateSpace,
    reachable,
    transitions,
)


@njit(cache=True)
def dense_policy(pol, masks, digits, n, bits):  # noqa: ANN001
    """A derived strategy's action in every dense state (-1 where a table lacks it;
    ``digits``: :func:`learning.kernel_core.belt_digits`)."""
    belts = digits.shape[0]
    act = np.empty(masks.shape[0] * belts, dtype=np.int64)
    for i in range(masks.shape[0]):
        for b in range(belts):
            tls = digits[b]
            act[i * belts + b] = K.policy_action(pol, masks[i], tls, n, bits)
    return act


@njit(cache=True)
def _iterate(kind, normal, target, absorbing, n, c, max_cycles):  # noqa: ANN001
    """Finite-horizon evaluation of P(reach a state of kind ``absorbing``) and of
    ``E[cycles * 1{reached}]``, from the start distribution (module doc); ``normal``:
    the states of kind NORMAL, ``target``: the block each of them moves to. Plain loops
    only (no array expressions): each numpy feature used here costs compile time on a
    first run.

    Returns:
        ``(probability, expected cycles * indicator, iterations)``.
    """
    m = n + 1
    size = kind.shape[0]
    nb = size // m
    p = np.zeros(size)
    g = np.zeros(size)
    sp = np.zeros(nb)
    sg = np.zeros(nb)
    for s in range(size):
        if kind[s] == absorbing:
            p[s] = 1.0
            g[s] = 1.0
    inv = 1.0 / m
    t = 1  # the values now hold for one cycle left
    while t < max_cycles:
        for blk in range(nb):
            a = 0.0
            b = 0.0
            base = blk * m
            for k in range(m):
                a += p[base + k]
                b += g[base + k]
            sp[blk] = a
            sg[blk] = a + b  # one more cycle for every episode that gets there
        check = (t & 7) == 0 or t + 1 == max_cycles
        change = 0.0
        for i in range(normal.shape[0]):
            s = normal[i]
            blk = target[i]
            ps = sp[blk] * inv
            gs = sg[blk] * inv
            if check:
                d = max(abs(ps - p[s]), abs(gs - g[s]) / (1.0 + gs))
                if d > change:
                    change = d
            p[s] = ps
            g[s] = gs
        t += 1
        if check and change <= 1e-15:
            break
    belts = 1
    for _ in range(c):
        belts *= m
    total_p = 0.0
    total_g = 0.0
    for s in range(belts):
        total_p += p[s]
        total_g += g[s]
    return total_p / belts, total_g / belts, t


def evaluate_actions(
    space: StateSpace,
    actions: np.ndarray,
    max_cycles: int = DEFAULT_MAX_CYCLES,
    detail: bool = True,
) -> ExactEvaluation:
    """Exact figures of a strategy given by its action in every dense state.

    Args:
        space: The state space (:func:`sbc.kernel.mdp.state_space`).
        actions: Action per dense state; -1 marks a state the strategy does not define.
        max_cycles: The cycle cap (an episode still running then is truncated).
        detail: Also compute the forbidden, missing and truncated probabilities and
            the reachable states (about twice the work); without it these are nan
            (and -1 states), while success and mean cycles are the same.
    """
    n, c = space.n_parts, space.tls
    kind, block = transitions(space, actions)
    normal = np.flatnonzero(kind == NORMAL)
    target = np.ascontiguousarray(block[normal])
    ps, gs, _ = _iterate(kind, normal, target, COMPLETES, n, c, max_cycles)
    mean = gs / ps if ps > 0 else math.nan
    if not detail:
        return ExactEvaluation(ps, mean, math.nan, math.nan, math.nan, max_cycles, -1)
    fs = (
        _iterate(kind, normal, target, FORBIDDEN, n, c, max_cycles)[0]
        if (kind == FORBIDDEN).any()
        else 0.0
    )
    xs = (
        _iterate(kind, normal, target, MISSING, n, c, max_cycles)[0]
        if (kind == MISSING).any()
        else 0.0
    )
    seen = reachable(space, kind, block)
    reach = int((seen & (kind != TARGET)).sum())
    trunc = max(0.0, 1.0 - ps - fs - xs)
    return ExactEvaluation(ps, mean, fs, xs, trunc, max_cycles, reach)


def policy_actions(space: StateSpace, pol: K.Policy) -> np.ndarray:
    """A kernel policy's action in every dense state."""
    n = space.n_parts
    digits = K.belt_digits(n, space.tls)
    return dense_policy(pol, space.masks, digits, n, int(n).bit_length())
