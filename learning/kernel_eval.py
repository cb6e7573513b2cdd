"""The compiled evaluation of a derived strategy: :class:`Policy` (where its action comes
from), :func:`policy_action` and :func:`evaluate` (seeded episodes). Numba
``njit(cache=True)``; re-exported by :mod:`learning.kernel`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from learning.kernel_core import (
    ARB_INDEX,
    MODE_MULTI,
    MODE_SINGLE,
    N_STATS,
    ST_CYCLES,
    ST_CYCLES_SQ,
    ST_EPISODES,
    ST_FORBIDDEN,
    ST_MISSING,
    ST_STEPS,
    ST_SUCCESS,
    ST_TRUNCATED,
    encode,
    encode_agent,
    env_step,
    find_row,
    rand_int,
)


@njit(cache=True, inline="always")
def det_greedy(q: np.ndarray, t: int, row: int, n_actions: int) -> int:
    """Deterministic greedy action of row ``row`` of Q-matrix ``t``: ties go to the
    lowest action (None first: it is always permitted); unexplored (row -1) gets None."""
    if row < 0:
        return 0
    best = q[t, row, 0]
    choice = 0
    for a in range(1, n_actions):
        if q[t, row, a] > best:
            best = q[t, row, a]
            choice = a
    return choice


class Policy(NamedTuple):
    """Where a derived strategy's action comes from (see :func:`policy_action`).

    Fields: ``mode`` (``MODE_SINGLE``, ``MODE_MULTI`` or ``MODE_TABLE``), the tables
    (``keys``, ``rows``, ``q``, ``visits``, ``shift``), ``shared`` (c agents share table
    0), ``tie_pick`` (multi: an agent whose Q-values tie proposes Pick&Place, the
    management's preference, if it has ever tried Pick&Place there) and ``arbiter``
    (multi: :data:`ARB_INDEX` the highest proposing TL wins, :data:`ARB_VALUE` the
    proposal with the highest Q(Pick&Place) wins, ties to the higher TL).
    """

    mode: int
    keys: np.ndarray
    rows: np.ndarray
    q: np.ndarray
    visits: np.ndarray
    shift: int
    shared: bool
    tie_pick: bool
    arbiter: int


@njit(cache=True, inline="always")
def agent_proposal(pol, t, mask, part, n):  # noqa: ANN001
    """Agent action (0 None, 1 Pick&Place) of Q-matrix ``t`` on ``[a_1..a_n, part]``:
    greedy, an unexplored state gets None; on a tie, Pick&Place if ``pol.tie_pick`` and
    it was ever tried there (the management prefers Pick&Place), else None."""
    row = find_row(pol.keys, pol.rows, t, encode_agent(mask, part, n), pol.shift)
    # Every array is read on every path (see kernel_core.permitted); row 0 stands in
    # for an unexplored state, whose proposal is None.
    r = row if row >= 0 else 0
    q0 = pol.q[t, r, 0]
    q1 = pol.q[t, r, 1]
    tried = pol.visits[t, r, 1] > 0
    return 1 if row >= 0 and (q1 > q0 or (pol.tie_pick and q1 == q0 and tried)) else 0


@njit(cache=True, inline="always")
def policy_action(pol, mask, tls, n, bits):  # noqa: ANN001
    """The action of a derived strategy in a full state; -1 if a table lacks the state.

    Modes: ``MODE_SINGLE`` greedy on one full-state Q-matrix (ties to the lowest action,
    None first; an unexplored state gets None); ``MODE_MULTI`` each agent greedy on its
    reduced state, then the management rule (``pol.arbiter``: the highest proposing
    agent wins, or the proposal with the highest Q(Pick&Place));
    ``MODE_TABLE`` lookup in a strategy table whose "Q" array holds the action in
    column 0.
    """
    c = tls.shape[0]
    if pol.mode == MODE_SINGLE:
        row = find_row(pol.keys, pol.rows, 0, encode(mask, tls, n, bits), pol.shift)
        return det_greedy(pol.q, 0, row, c + 1)
    if pol.mode == MODE_MULTI:
        choice = 0
        best = 0.0
        for i in range(c - 1, -1, -1):
            t = 0 if pol.shared else i
            if agent_proposal(pol, t, mask, tls[i], n) == 1:
                if pol.arbiter == ARB_INDEX:
                    return i + 1
                row = find_row(pol.keys, pol.rows, t, encode_agent(mask, tls[i], n), pol.shift)
                if choice == 0 or pol.q[t, row, 1] > best:  # from TL c down: ties stay higher
                    choice = i + 1
                    best = pol.q[t, row, 1]
        return choice
    row = find_row(pol.keys, pol.rows, 0, encode(mask, tls, n, bits), pol.shift)
    if row < 0:
        return -1
    return np.int64(pol.q[0, row, 0])


@njit(cache=True)
def evaluate(pol, rng, prereq, n, c, bits, episodes, max_cycles):  # noqa: ANN001
    """Run a deterministic strategy for ``episodes`` seeded episodes.

    Returns:
        The stats array (episodes, steps, successes, forbidden, truncated, cycles and
        squared cycles summed over successful episodes, episodes stopped at a state
        missing from a table).
    """
    stats = np.zeros(N_STATS, dtype=np.int64)
    full = (np.int64(1) << np.int64(n)) - 1
    tls = np.zeros(c, dtype=np.int64)
    for _ in range(episodes):
        mask = np.int64(0)
        for k in range(c):
            tls[k] = rand_int(rng, n + 1)
        cycles = 0
        while True:
            a = policy_action(pol, mask, tls, n, bits)
            if a < 0:
                stats[ST_MISSING] += 1
                break
            mask, r, status = env_step(mask, tls, a, rand_int(rng, n + 1), prereq, full)
            cycles += 1
            stats[ST_STEPS] += 1
            if status == 2:
                stats[ST_FORBIDDEN] += 1
                break
            if status == 1:
                stats[ST_SUCCESS] += 1
                stats[ST_CYCLES] += cycles
                stats[ST_CYCLES_SQ] += cycles * cycles
                break
            if cycles >= max_cycles:
                stats[ST_TRUNCATED] += 1
                break
        stats[ST_EPISODES] += 1
    return stats
