"""The compiled kernel's building blocks: the random number generator, the state keys,
the data structure DS (one open-addressing hash table ``keys -> row`` per Q-matrix), the
environment step and the greedy choices. Every function is numba
``njit(cache=True, inline="always")``; the training loops are in
:mod:`learning.kernel_train`, the evaluation in :mod:`learning.kernel_eval`, and
:mod:`learning.kernel` (the module the rest of SBC imports) re-exports all of them.

Random numbers come from a SplitMix64 generator whose whole state is one ``uint64`` in
an array, so a run is reproducible from its seed and can be checkpointed exactly.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_INV53 = 1.0 / 9007199254740992.0

#: dtype of DS's ``rows`` (the row of the key in each hash slot; 2^31 rows is far more
#: than memory holds Q-values for).
ROW_DTYPE = np.int32

# indices into the stats array
ST_EPISODES, ST_STEPS, ST_SUCCESS, ST_FORBIDDEN, ST_TRUNCATED, ST_CYCLES, ST_MISSING = range(7)
ST_CYCLES_SQ = 7
N_STATS = 8

# who learns from a step where no agent proposed Pick&Place (train_multi)
NONE_ALL, NONE_NOBODY, NONE_LAST, NONE_RANDOM = 0, 1, 2, 3

# policy modes of evaluate()
MODE_SINGLE, MODE_MULTI, MODE_TABLE = 0, 1, 2

# how the management chooses among several Pick&Place proposals (train_multi, Policy)
ARB_INDEX, ARB_VALUE = 0, 1


@njit(cache=True, inline="always")
def rand_u64(rng: np.ndarray) -> np.uint64:
    """SplitMix64: advance ``rng[0]`` and return 64 random bits."""
    rng[0] += _GOLDEN
    z = rng[0]
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True, inline="always")
def rand_int(rng: np.ndarray, m: int) -> int:
    """Uniform integer in 0..m-1 (Lemire's multiply-shift on 32 bits)."""
    return np.int64(((rand_u64(rng) >> np.uint64(32)) * np.uint64(m)) >> np.uint64(32))


@njit(cache=True, inline="always")
def rand_float(rng: np.ndarray) -> float:
    """Uniform float in [0, 1)."""
    return np.float64(rand_u64(rng) >> np.uint64(11)) * _INV53


@njit(cache=True, inline="always")
def encode(mask: int, tls: np.ndarray, n: int, bits: int) -> np.int64:
    """Integer key of a full state."""
    key = np.int64(mask)
    shift = n
    for k in range(tls.shape[0]):
        key |= np.int64(tls[k]) << np.int64(shift)
        shift += bits
    return key


@njit(cache=True, inline="always")
def encode_agent(mask: int, part: int, n: int) -> np.int64:
    """Integer key of one agent's reduced state ``[a_1 .. a_n, tl_i]``."""
    return np.int64(mask) | (np.int64(part) << np.int64(n))


@njit(cache=True, inline="always")
def _slot(keys: np.ndarray, t: int, key: np.int64, shift: int) -> int:
    cap = keys.shape[1]
    i = np.int64((np.uint64(key) * _GOLDEN) >> np.uint64(shift))
    while True:
        k = keys[t, i]
        if k == key or k == -1:
            return i
        i = (i + 1) & (cap - 1)


@njit(cache=True, inline="always")
def find_row(keys: np.ndarray, rows: np.ndarray, t: int, key: np.int64, shift: int) -> int:
    """Row of ``key`` in table ``t``, or -1 if the state is unexplored."""
    i = _slot(keys, t, key, shift)
    row = np.int64(rows[t, i])  # on every path (see permitted); a free slot holds 0
    return row if keys[t, i] != -1 else -1


@njit(cache=True, inline="always")
def get_row(
    keys: np.ndarray, rows: np.ndarray, n_rows: np.ndarray, t: int, key: np.int64, shift: int
) -> int:
    """Row of ``key`` in table ``t``; a new state gets the next (zeroed) row.

    ``rows`` holds int32 row numbers (:data:`ROW_DTYPE`)."""
    i = _slot(keys, t, key, shift)
    if keys[t, i] != -1:
        return np.int64(rows[t, i])
    # The new row's number comes from the counter, not read back from ``rows``: read
    # back from int64 rows, numba kept its reference counting of the tables in every
    # step of the loops that inline this (tests/learning/test_kernel_codegen.py).
    new = n_rows[t]
    keys[t, i] = key
    rows[t, i] = new
    n_rows[t] = new + 1
    return new


def belt_digits(n: int, c: int) -> np.ndarray:
    """``(belts, c)``: the TL contents of every belt index of the dense state order
    (:func:`sbc.kernel.mdp.state_space`; TL 1 the lowest digit in base ``n + 1``).

    Plain numpy, passed into the kernels that walk every state: one compiled entry point
    fewer on a first run."""
    m = n + 1
    b = np.arange(m**c, dtype=np.int64)
    return np.ascontiguousarray(np.stack([(b // m**k) % m for k in range(c)], axis=1))


@njit(cache=True, inline="always")
def permitted(part: int, mask: int, prereq: np.ndarray) -> bool:
    """Rules 1-6 for a Pick&Place of ``part`` (0 = empty TL) onto ``mask``."""
    # ``prereq`` is read before any branch. An array that a helper inlined into a loop
    # reads on some paths only keeps numba's reference counting (two atomic calls) in
    # every step: the training loops ran at ~60 % of their speed.
    need = prereq[part - 1 if part > 0 else 0]
    if part == 0:
        return False
    if mask & (np.int64(1) << np.int64(part - 1)):
        return False
    return (mask & need) == need


@njit(cache=True, inline="always")
def shift_belt(tls: np.ndarray, new_part: int) -> None:
    """``tl_c <- tl_{c-1} .. tl_2 <- tl_1``; ``tl_1 <- new_part`` (in place)."""
    for k in range(tls.shape[0] - 1, 0, -1):
        tls[k] = tls[k - 1]
    tls[0] = new_part


@njit(cache=True, inline="always")
def env_step(mask: int, tls: np.ndarray, action: int, new_part: int, prereq: np.ndarray, full: int):
    """One transition of T and R (Listing 2). Mutates ``tls``.

    Returns:
        ``(mask', reward, status)`` with status 0 = running, 1 = complete, 2 = forbidden.
    """
    part = tls[action - 1] if action > 0 else 0
    ok = permitted(part, mask, prereq)  # on every path: see permitted
    if action > 0:
        if not ok:
            return mask, 0.0, 2
        mask |= np.int64(1) << np.int64(part - 1)
        tls[action - 1] = 0
    shift_belt(tls, new_part)
    if mask == full:
        return mask, 1.0, 1
    return mask, 0.0, 0


@njit(cache=True, inline="always")
def packed_step(mask, belt, action, new_part, prereq, full, bits, belt_mask):  # noqa: ANN001
    """:func:`env_step` on a packed belt (``tl_k`` in bits ``(k-1)*b .. k*b-1``).

    Returns:
        ``(mask', belt', status)`` with status 0 = running, 1 = complete, 2 = forbidden.
    """
    tl_mask = (np.int64(1) << bits) - 1
    sh = (action - 1) * bits if action > 0 else 0
    part = (belt >> sh) & tl_mask if action > 0 else np.int64(0)
    ok = permitted(part, mask, prereq)  # on every path: see permitted
    if action > 0:
        if not ok:
            return mask, belt, 2
        mask |= np.int64(1) << (part - 1)
        belt &= ~(tl_mask << sh)
    belt = ((belt << bits) & belt_mask) | new_part
    return mask, belt, 1 if mask == full else 0


@njit(cache=True, inline="always")
def _greedy(q: np.ndarray, t: int, row: int, n_actions: int, rng: np.ndarray) -> int:
    """Greedy action of row ``row`` of Q-matrix ``t``, ties broken uniformly at random."""
    best = q[t, row, 0]
    choice = 0
    ties = 1
    for a in range(1, n_actions):
        v = q[t, row, a]
        if v > best:
            best = v
            choice = a
            ties = 1
        elif v == best:
            ties += 1
            if rand_int(rng, ties) == 0:
                choice = a
    return choice


@njit(cache=True, inline="always")
def _max_q(q: np.ndarray, t: int, row: int, n_actions: int) -> float:
    best = q[t, row, 0]
    for a in range(1, n_actions):
        if q[t, row, a] > best:
            best = q[t, row, a]
    return best


@njit(cache=True, inline="always")
def _epsilon(ep: int, eps_start: float, eps_end: float, decay_episodes: float) -> float:
    """Linear schedule from ``eps_start`` to ``eps_end`` over ``decay_episodes`` episodes."""
    if decay_episodes <= 0.0:
        return eps_end
    if ep <= 0:
        return eps_start
    e = eps_start - (eps_start - eps_end) * ep / decay_episodes
    return e if e > eps_end else eps_end
