"""The compiled hot loops: environment step, Q-learning (one agent and c agents with the
management component), greedy evaluation. Everything here is numba ``njit(cache=True)``.

States are integer keys: ``mask | tl_1 << n | tl_2 << (n + b) | ...`` with ``mask`` the
bit mask of mounted parts and ``b`` bits per transfer location. The data structure DS of
the paper is an open-addressing hash table ``keys -> row`` per Q-matrix; Q-matrices get a
new row for every newly explored state, so memory grows with what is explored. Tables
are preallocated by the caller and grown between episode batches (see
:mod:`learning.qtable`); a kernel returns early when a table might overflow.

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

# indices into the stats array
ST_EPISODES, ST_STEPS, ST_SUCCESS, ST_FORBIDDEN, ST_TRUNCATED, ST_CYCLES, ST_MISSING = range(7)
N_STATS = 7

# policy modes of evaluate()
MODE_SINGLE, MODE_MULTI, MODE_TABLE = 0, 1, 2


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
    if keys[t, i] == -1:
        return -1
    return rows[t, i]


@njit(cache=True, inline="always")
def get_row(
    keys: np.ndarray, rows: np.ndarray, n_rows: np.ndarray, t: int, key: np.int64, shift: int
) -> int:
    """Row of ``key`` in table ``t``; a new state gets the next (zeroed) row."""
    i = _slot(keys, t, key, shift)
    if keys[t, i] == -1:
        keys[t, i] = key
        rows[t, i] = n_rows[t]
        n_rows[t] += 1
    return rows[t, i]


@njit(cache=True, inline="always")
def permitted(part: int, mask: int, prereq: np.ndarray) -> bool:
    """Rules 1-6 for a Pick&Place of ``part`` (0 = empty TL) onto ``mask``."""
    if part == 0:
        return False
    bit = np.int64(1) << np.int64(part - 1)
    if mask & bit:
        return False
    need = prereq[part - 1]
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
    if action > 0:
        part = tls[action - 1]
        if not permitted(part, mask, prereq):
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
    if action > 0:
        sh = (action - 1) * bits
        part = (belt >> sh) & tl_mask
        if not permitted(part, mask, prereq):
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
    e = eps_start - (eps_start - eps_end) * ep / decay_episodes
    return e if e > eps_end else eps_end


@njit(cache=True)
def train_single(
    rng, prereq, n, c, bits, shift, keys, rows, n_rows, q,
    ep_start, ep_end, alpha_start, alpha_end, gamma, eps_start, eps_end, decay_episodes,
    max_cycles, forbidden_reward, stats,
):  # fmt: skip
    """Q-learning with one agent over the full state (formula (3)).

    Runs episodes ``ep_start .. ep_end - 1``; returns the next episode index, which is
    smaller than ``ep_end`` when a table needs to grow first. The belt is kept packed in
    one integer, so a state's key is ``mask | belt << n`` with no per-step encoding.
    """
    full = (np.int64(1) << np.int64(n)) - 1
    n_actions = c + 1
    belt_mask = (np.int64(1) << np.int64(c * bits)) - 1
    cap = q.shape[1]
    steps = 0
    for ep in range(ep_start, ep_end):
        if n_rows[0] + max_cycles + 2 > cap:
            stats[ST_STEPS] += steps
            return ep
        eps = _epsilon(ep, eps_start, eps_end, decay_episodes)
        alpha = _epsilon(ep, alpha_start, alpha_end, decay_episodes)
        mask = np.int64(0)
        belt = np.int64(0)
        for k in range(c):
            belt |= np.int64(rand_int(rng, n + 1)) << np.int64(k * bits)
        row = get_row(keys, rows, n_rows, 0, mask | (belt << n), shift)
        cycles = 0
        while True:
            if rand_float(rng) < eps:
                a = rand_int(rng, n_actions)
            else:
                a = _greedy(q, 0, row, n_actions, rng)
            mask, belt, status = packed_step(
                mask, belt, a, rand_int(rng, n + 1), prereq, full, bits, belt_mask
            )
            cycles += 1
            if status == 2:
                q[0, row, a] += alpha * (forbidden_reward - q[0, row, a])
                stats[ST_FORBIDDEN] += 1
                break
            if status == 1:
                q[0, row, a] += alpha * (1.0 - q[0, row, a])
                stats[ST_SUCCESS] += 1
                stats[ST_CYCLES] += cycles
                break
            nrow = get_row(keys, rows, n_rows, 0, mask | (belt << n), shift)
            q[0, row, a] += alpha * (gamma * _max_q(q, 0, nrow, n_actions) - q[0, row, a])
            row = nrow
            if cycles >= max_cycles:
                stats[ST_TRUNCATED] += 1
                break
        steps += cycles
        stats[ST_EPISODES] += 1
    stats[ST_STEPS] += steps
    return ep_end


@njit(cache=True)
def train_multi(
    rng, prereq, n, c, shift, shared, keys, rows, n_rows, q,
    ep_start, ep_end, alpha_start, alpha_end, gamma, eps_start, eps_end, decay_episodes,
    max_cycles, forbidden_reward, stats,
):  # fmt: skip
    """Q-learning with c agents coordinated by the management component (Section 4).

    Agent i sees ``[a_1 .. a_n, tl_i]`` and acts in {0, 1}. Management: Pick&Place wins
    over None, the highest proposing agent wins, its Pick&Place becomes environment
    action i, and only that agent receives the reward and learns. When no agent proposes
    Pick&Place, None is forwarded and *every* agent learns from the step (each proposed
    None and receives r = 0 with its own reduced next state): their None was carried out.
    With ``shared`` all agents read and update table 0.
    """
    full = (np.int64(1) << np.int64(n)) - 1
    tls = np.zeros(c, dtype=np.int64)
    arow = np.zeros(c, dtype=np.int64)
    act = np.zeros(c, dtype=np.int64)
    cap = q.shape[1]
    for ep in range(ep_start, ep_end):
        for t in range(n_rows.shape[0]):
            if n_rows[t] + c * (max_cycles + 2) > cap:
                return ep
        eps = _epsilon(ep, eps_start, eps_end, decay_episodes)
        alpha = _epsilon(ep, alpha_start, alpha_end, decay_episodes)
        mask = np.int64(0)
        for k in range(c):
            tls[k] = rand_int(rng, n + 1)
        for i in range(c):
            t = 0 if shared else i
            arow[i] = get_row(keys, rows, n_rows, t, encode_agent(mask, tls[i], n), shift)
        cycles = 0
        while True:
            sel = -1
            for i in range(c):
                t = 0 if shared else i
                if rand_float(rng) < eps:
                    act[i] = rand_int(rng, 2)
                else:
                    act[i] = _greedy(q, t, arow[i], 2, rng)
                if act[i] == 1:
                    sel = i  # highest index wins: TL c leaves the cell first
            a = sel + 1 if sel >= 0 else 0
            mask, r, status = env_step(mask, tls, a, rand_int(rng, n + 1), prereq, full)
            cycles += 1
            stats[ST_STEPS] += 1
            if status == 2:
                t = 0 if shared else sel
                q[t, arow[sel], 1] += alpha * (forbidden_reward - q[t, arow[sel], 1])
                stats[ST_FORBIDDEN] += 1
                break
            if status == 1:
                t = 0 if shared else sel
                q[t, arow[sel], 1] += alpha * (r - q[t, arow[sel], 1])
                stats[ST_SUCCESS] += 1
                stats[ST_CYCLES] += cycles
                break
            for i in range(c):
                t = 0 if shared else i
                nrow = get_row(keys, rows, n_rows, t, encode_agent(mask, tls[i], n), shift)
                if sel < 0 or i == sel:
                    ai = act[i]
                    q[t, arow[i], ai] += alpha * (gamma * _max_q(q, t, nrow, 2) - q[t, arow[i], ai])
                arow[i] = nrow
            if cycles >= max_cycles:
                stats[ST_TRUNCATED] += 1
                break
        stats[ST_EPISODES] += 1
    return ep_end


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


@njit(cache=True, inline="always")
def policy_action(mode, mask, tls, n, bits, shift, keys, rows, q, shared):
    """The action of a derived strategy in a full state; -1 if a table lacks the state.

    Modes: ``MODE_SINGLE`` greedy on one full-state Q-matrix; ``MODE_MULTI`` each agent
    greedy on its reduced state, then the management rule; ``MODE_TABLE`` lookup in a
    strategy table whose "Q" array holds the action in column 0.
    """
    c = tls.shape[0]
    if mode == MODE_SINGLE:
        return det_greedy(q, 0, find_row(keys, rows, 0, encode(mask, tls, n, bits), shift), c + 1)
    if mode == MODE_MULTI:
        for i in range(c - 1, -1, -1):
            t = 0 if shared else i
            row = find_row(keys, rows, t, encode_agent(mask, tls[i], n), shift)
            if det_greedy(q, t, row, 2) == 1:
                return i + 1
        return 0
    row = find_row(keys, rows, 0, encode(mask, tls, n, bits), shift)
    if row < 0:
        return -1
    return np.int64(q[0, row, 0])


@njit(cache=True)
def evaluate(mode, rng, prereq, n, c, bits, shift, keys, rows, q, shared, episodes, max_cycles):
    """Run a deterministic strategy for ``episodes`` seeded episodes.

    Returns:
        The stats array (episodes, steps, successes, forbidden, truncated, cycles summed
        over successful episodes, episodes stopped at a state missing from a table).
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
            a = policy_action(mode, mask, tls, n, bits, shift, keys, rows, q, shared)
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
                break
            if cycles >= max_cycles:
                stats[ST_TRUNCATED] += 1
                break
        stats[ST_EPISODES] += 1
    return stats


@njit(cache=True)
def closure(mode, prereq, n, c, bits, shift, keys, rows, q, shared, capacity):  # noqa: ANN001
    """Every non-target state reachable from any start state under a strategy (BFS).

    Args:
        mode: ``MODE_SINGLE``, ``MODE_MULTI`` or ``MODE_TABLE`` (see :func:`policy_action`).
        capacity: Upper bound on the number of reachable states (sizes the arrays).

    Returns:
        ``(state_keys, actions, count, status, bad_key, bad_action)``: the first ``count``
        entries are the table; status 0 = complete, 1 = the strategy picks a forbidden
        action in ``bad_key``, 2 = a table misses ``bad_key``, 3 = more than ``capacity``.
    """
    full = (np.int64(1) << np.int64(n)) - 1
    m = n + 1
    slots = 1
    while slots < 2 * capacity:
        slots *= 2
    sshift = 64 - int(np.log2(slots))
    seen = np.full((1, slots), -1, dtype=np.int64)
    seen_rows = np.zeros((1, slots), dtype=np.int64)
    n_seen = np.zeros(1, dtype=np.int64)
    queue = np.empty(capacity, dtype=np.int64)
    out_keys = np.empty(capacity, dtype=np.int64)
    out_actions = np.empty(capacity, dtype=np.int64)
    tls = np.zeros(c, dtype=np.int64)
    nxt = np.zeros(c, dtype=np.int64)
    head = 0
    tail = 0
    count = 0
    starts = m**c
    for b in range(starts):
        rem = b
        for k in range(c):
            tls[k] = rem % m
            rem //= m
        key = encode(0, tls, n, bits)
        if find_row(seen, seen_rows, 0, key, sshift) < 0:
            if tail >= capacity:
                return out_keys, out_actions, count, 3, key, 0
            get_row(seen, seen_rows, n_seen, 0, key, sshift)
            queue[tail] = key
            tail += 1
    tl_mask = (np.int64(1) << bits) - 1
    while head < tail:
        key = queue[head]
        head += 1
        mask = key & full
        for k in range(c):
            tls[k] = (key >> (n + k * bits)) & tl_mask
        if mask == full:
            continue
        a = policy_action(mode, mask, tls, n, bits, shift, keys, rows, q, shared)
        if a < 0:
            return out_keys, out_actions, count, 2, key, 0
        if a > 0 and not permitted(tls[a - 1], mask, prereq):
            return out_keys, out_actions, count, 1, key, a
        out_keys[count] = key
        out_actions[count] = a
        count += 1
        for new in range(m):
            for k in range(c):
                nxt[k] = tls[k]
            mask2, _, _ = env_step(mask, nxt, a, new, prereq, full)
            key2 = encode(mask2, nxt, n, bits)
            if find_row(seen, seen_rows, 0, key2, sshift) < 0:
                if tail >= capacity:
                    return out_keys, out_actions, count, 3, key2, 0
                get_row(seen, seen_rows, n_seen, 0, key2, sshift)
                queue[tail] = key2
                tail += 1
    return out_keys, out_actions, count, 0, 0, 0
