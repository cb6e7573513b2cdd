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

from typing import Any, NamedTuple, get_type_hints

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_INV53 = 1.0 / 9007199254740992.0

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
    if ep <= 0:
        return eps_start
    e = eps_start - (eps_start - eps_end) * ep / decay_episodes
    return e if e > eps_end else eps_end


class Run(NamedTuple):
    """The constants of one training batch, bundled so that call sites cannot disagree.

    Build it with :func:`make_run` (which fixes every field's type, so numba compiles
    one specialisation). Fields: the problem (``prereq``, ``n``, ``c``, ``bits``), the
    episode range, the schedules of formula (3)'s learning rate and of epsilon-greedy
    exploration, and (multi-agent) the management's None-step reading, whether the
    agents share one Q-matrix and how the management arbitrates (``arbiter``).

    Time (the semi-MDP of :mod:`sbc.kernel.smdp`, ``timed``): ``disc[first, completes, action,
    part]`` is the factor of a step's target, ``gamma`` to the power of its duration in
    belt cycles (for a completing step: the reward 1 so discounted), and ``shifts[...]``
    its belt shifts (``first``: no part mounted yet; ``part``: the part on the chosen
    TL). Untimed runs (the paper's model) never read them: one shift, ``gamma`` and 1.
    """

    prereq: np.ndarray
    n: int
    c: int
    bits: int
    ep_start: int
    ep_end: int
    alpha_start: float
    alpha_end: float
    gamma: float
    eps_start: float
    eps_end: float
    decay_episodes: float
    alpha_decay_start: float
    alpha_decay_episodes: float
    max_cycles: int
    forbidden_reward: float
    none_learns: int
    shared: bool
    timed: bool
    disc: np.ndarray
    shifts: np.ndarray
    arbiter: int


#: Run fields that hold floats (every other array holds int64).
_FLOAT_ARRAYS = ("disc",)


def untimed_tables(n: int, c: int) -> tuple[np.ndarray, np.ndarray]:
    """``disc`` and ``shifts`` of a run on the paper's model (never read there)."""
    shape = (2, 2, c + 1, n + 1)
    return np.ones(shape), np.ones(shape, dtype=np.int64)


def make_run(**fields: Any) -> Run:
    """A :class:`Run` with every field cast to its declared type (one numba signature)."""
    out = {}
    for name, kind in get_type_hints(Run).items():
        v = fields[name]
        if kind is np.ndarray:
            dtype = np.float64 if name in _FLOAT_ARRAYS else np.int64
            out[name] = np.ascontiguousarray(v, dtype=dtype)
        else:
            out[name] = kind(v)
    return Run(**out)


@njit(cache=True, inline="always")
def _more_parts(belt, extra, rng, n, bits, belt_mask):  # noqa: ANN001
    """Shift a packed belt ``extra`` more times, a new random part each time."""
    for _ in range(extra):
        belt = ((belt << bits) & belt_mask) | rand_int(rng, n + 1)
    return belt


@njit(cache=True, inline="always")
def _learn(q, visits, t, row, a, target, alpha):  # noqa: ANN001
    """Formula (3) for one (state, action): ``Q += alpha (target - Q)``; counts it."""
    visits[t, row, a] += 1
    q[t, row, a] += alpha * (target - q[t, row, a])


@njit(cache=True)
def train_single(run, rng, keys, rows, n_rows, q, visits, shift, stats):  # noqa: ANN001
    """Q-learning with one agent over the full state (formula (3)).

    Runs episodes ``run.ep_start .. run.ep_end - 1``; returns the next episode index,
    which is smaller than ``ep_end`` when a table needs to grow first. The belt is kept
    packed in one integer, so a state's key is ``mask | belt << n`` with no per-step
    encoding.
    """
    n, c, bits, prereq = run.n, run.c, run.bits, run.prereq
    gamma, max_cycles = run.gamma, run.max_cycles
    full = (np.int64(1) << np.int64(n)) - 1
    n_actions = c + 1
    belt_mask = (np.int64(1) << np.int64(c * bits)) - 1
    cap = q.shape[1]
    steps = 0
    for ep in range(run.ep_start, run.ep_end):
        if n_rows[0] + max_cycles + 2 > cap:
            stats[ST_STEPS] += steps
            return ep
        eps = _epsilon(ep, run.eps_start, run.eps_end, run.decay_episodes)
        alpha = _epsilon(
            ep - run.alpha_decay_start, run.alpha_start, run.alpha_end, run.alpha_decay_episodes
        )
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
            first = 1 if mask == 0 else 0
            part = (belt >> ((a - 1) * bits)) & ((np.int64(1) << bits) - 1) if a > 0 else 0
            mask, belt, status = packed_step(
                mask, belt, a, rand_int(rng, n + 1), prereq, full, bits, belt_mask
            )
            cycles += 1
            if status == 2:
                _learn(q, visits, 0, row, a, run.forbidden_reward, alpha)
                stats[ST_FORBIDDEN] += 1
                break
            if status == 1:
                done = run.disc[first, 1, a, part] if run.timed else 1.0
                _learn(q, visits, 0, row, a, done, alpha)
                stats[ST_SUCCESS] += 1
                stats[ST_CYCLES] += cycles
                break
            g = gamma
            if run.timed:
                g = run.disc[first, 0, a, part]
                extra = run.shifts[first, 0, a, part] - 1
                if extra > 0:
                    belt = _more_parts(belt, extra, rng, n, bits, belt_mask)
            nrow = get_row(keys, rows, n_rows, 0, mask | (belt << n), shift)
            _learn(q, visits, 0, row, a, g * _max_q(q, 0, nrow, n_actions), alpha)
            row = nrow
            if cycles >= max_cycles:
                stats[ST_TRUNCATED] += 1
                break
        steps += cycles
        stats[ST_EPISODES] += 1
    stats[ST_STEPS] += steps
    return run.ep_end


@njit(cache=True)
def train_multi(run, rng, keys, rows, n_rows, q, visits, shift, stats):  # noqa: ANN001
    """Q-learning with c agents coordinated by the management component (Section 4).

    Agent i sees ``[a_1 .. a_n, tl_i]`` and acts in {0, 1}. Management: Pick&Place wins
    over None, the highest proposing agent wins (``run.arbiter`` :data:`ARB_VALUE`: the
    proposal with the highest Q(Pick&Place), and the learning agent's target is the
    best Q-value of any agent in the next state), its Pick&Place becomes environment
    action i, and only that agent receives the reward and learns. When no agent
    proposes Pick&Place, None is forwarded and ``run.none_learns`` says who learns
    from the step (:data:`NONE_NOBODY`: nobody, the paper's "only one agent is active
    in each iteration step"; :data:`NONE_ALL`: every agent, each from its own reduced
    next state; :data:`NONE_LAST`: agent c; :data:`NONE_RANDOM`: one agent drawn at
    random). With ``run.shared`` all agents read and update table 0.
    """
    n, c, prereq, shared = run.n, run.c, run.prereq, run.shared
    gamma, max_cycles = run.gamma, run.max_cycles
    full = (np.int64(1) << np.int64(n)) - 1
    tls = np.zeros(c, dtype=np.int64)
    arow = np.zeros(c, dtype=np.int64)
    act = np.zeros(c, dtype=np.int64)
    cap = q.shape[1]
    # New rows one episode can add to a table: one per step and agent that uses it.
    margin = (c if shared else 1) * (max_cycles + 2)
    for ep in range(run.ep_start, run.ep_end):
        for t in range(n_rows.shape[0]):
            if n_rows[t] + margin > cap:
                return ep
        eps = _epsilon(ep, run.eps_start, run.eps_end, run.decay_episodes)
        alpha = _epsilon(
            ep - run.alpha_decay_start, run.alpha_start, run.alpha_end, run.alpha_decay_episodes
        )
        mask = np.int64(0)
        for k in range(c):
            tls[k] = rand_int(rng, n + 1)
        for i in range(c):
            t = 0 if shared else i
            arow[i] = get_row(keys, rows, n_rows, t, encode_agent(mask, tls[i], n), shift)
        cycles = 0
        while True:
            sel = -1
            best = 0.0
            for i in range(c):
                t = 0 if shared else i
                if rand_float(rng) < eps:
                    act[i] = rand_int(rng, 2)
                else:
                    act[i] = _greedy(q, t, arow[i], 2, rng)
                if act[i] == 1:
                    if run.arbiter == ARB_INDEX:
                        sel = i  # highest index wins: TL c leaves the cell first
                    elif sel < 0 or q[t, arow[i], 1] >= best:
                        sel = i  # the highest Q(Pick&Place) wins, ties to the higher TL
                        best = q[t, arow[i], 1]
            a = sel + 1 if sel >= 0 else 0
            first = 1 if mask == 0 else 0
            part = tls[a - 1] if a > 0 else 0
            mask, r, status = env_step(mask, tls, a, rand_int(rng, n + 1), prereq, full)
            cycles += 1
            stats[ST_STEPS] += 1
            if status == 2:
                t = 0 if shared else sel
                _learn(q, visits, t, arow[sel], 1, run.forbidden_reward, alpha)
                stats[ST_FORBIDDEN] += 1
                break
            if status == 1:
                t = 0 if shared else sel
                done = run.disc[first, 1, a, part] if run.timed else r
                _learn(q, visits, t, arow[sel], 1, done, alpha)
                stats[ST_SUCCESS] += 1
                stats[ST_CYCLES] += cycles
                break
            g = gamma
            if run.timed:
                g = run.disc[first, 0, a, part]
                for _ in range(run.shifts[first, 0, a, part] - 1):
                    shift_belt(tls, rand_int(rng, n + 1))
            who = sel
            if sel < 0:
                if run.none_learns == NONE_ALL:
                    who = -2
                elif run.none_learns == NONE_LAST:
                    who = c - 1
                elif run.none_learns == NONE_RANDOM:
                    who = rand_int(rng, c)
            if run.arbiter == ARB_VALUE:
                # The management's value of the next state: the best Q of any agent
                # there (what it would select), so that the agents' Q-values estimate
                # one quantity and the arbitration compares like with like.
                best = 0.0
                for i in range(c):
                    t = 0 if shared else i
                    nrow = get_row(keys, rows, n_rows, t, encode_agent(mask, tls[i], n), shift)
                    v = _max_q(q, t, nrow, 2)
                    if i == 0 or v > best:
                        best = v
                for i in range(c):
                    t = 0 if shared else i
                    nrow = get_row(keys, rows, n_rows, t, encode_agent(mask, tls[i], n), shift)
                    if who == -2 or i == who:
                        _learn(q, visits, t, arow[i], act[i], g * best, alpha)
                    arow[i] = nrow
            else:
                for i in range(c):
                    t = 0 if shared else i
                    nrow = get_row(keys, rows, n_rows, t, encode_agent(mask, tls[i], n), shift)
                    if who == -2 or i == who:
                        target = g * _max_q(q, t, nrow, 2)
                        _learn(q, visits, t, arow[i], act[i], target, alpha)
                    arow[i] = nrow
            if cycles >= max_cycles:
                stats[ST_TRUNCATED] += 1
                break
        stats[ST_EPISODES] += 1
    return run.ep_end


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
    if row < 0:
        return 0
    q0 = pol.q[t, row, 0]
    q1 = pol.q[t, row, 1]
    if q1 > q0 or (pol.tie_pick and q1 == q0 and pol.visits[t, row, 1] > 0):
        return 1
    return 0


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


def cache_is_cold(*kernels: Any) -> bool:
    """Whether any of ``kernels`` (default: the training kernels) is not in numba's
    on-disk cache yet (the first run after installing compiles it, which takes seconds)."""
    import os

    for fn in kernels or (train_single, train_multi):
        try:
            if not os.path.exists(fn._cache._cache_file._index_path):
                return True
        except AttributeError:  # another numba layout: assume compiled, say nothing
            return False
    return False
