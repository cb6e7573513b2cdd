"""The compiled training loops: Q-learning with one agent over the full state
(:func:`train_single`) and with c agents coordinated by the management component
(:func:`train_multi`), and :class:`Run`, the constants of one training batch. Numba
``njit(cache=True)``; re-exported by :mod:`learning.kernel`.

Tables are preallocated by the caller and grown between episode batches (see
:mod:`learning.qtable`); a kernel returns early when a table might overflow.
"""

from __future__ import annotations

from typing import Any, NamedTuple, get_type_hints

import numpy as np
from numba import njit

from learning.kernel_core import (
    ARB_INDEX,
    ARB_VALUE,
    NONE_ALL,
    NONE_LAST,
    NONE_RANDOM,
    ST_CYCLES,
    ST_EPISODES,
    ST_FORBIDDEN,
    ST_STEPS,
    ST_SUCCESS,
    ST_TRUNCATED,
    _epsilon,
    _greedy,
    _max_q,
    encode_agent,
    env_step,
    get_row,
    packed_step,
    rand_float,
    rand_int,
    shift_belt,
)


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
    out: dict[str, Any] = {}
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
