"""One agent that plans on the model it learns: Dyna-Q with expected backups.

The paper's single agent learns by formula (3), one sampled target per step. On this
cell that is slow and biased: a Pick&Place and a None often differ by a tenth of a
cycle, while one sampled target varies by cycles with the part that happens to arrive,
and every target is bootstrapped from estimates that are themselves still rising (with
gamma = 0.95 the discounted objective is not even the expected cycles). This learner
keeps what it has seen instead:

- **A learned model** (Dyna, Sutton 1990): for every explored (state, action) the
  successor states it has led to, with their counts, and the summed step costs; a
  forbidden action is remembered as such after its one try (the paper's -inf). Nothing
  about T is given to it: the model is its own tally of simulated episodes.
- **Expected backups** on that model: ``Q(s,a) = cost(s,a) + sum_s' n(s,a,s')/n(s,a) *
  V(s')`` with ``V(s') = min_a Q(s', a)``, the objective itself (expected cycles or
  seconds to the finished module, undiscounted: every episode ends). A backup uses the
  successors' current values, so no stale target lingers in an average. Each real step
  is backed up when it happens; before the strategy is read, value-ordered sweeps over
  the whole learned model (:func:`sweep`) carry every completion back to the first
  decision.
- **Directed exploration** (MBIE-EB, Strehl and Littman 2008): the agent acts greedily
  on a second, optimistic table whose backups subtract ``bonus / sqrt(n(s,a))`` and
  whose untried actions cost 0, so it goes where its model is least certain rather
  than where a coin sends it.

Forbidden Pick&Place end the episode, as in the paper. States are the paper's integer
keys in its data structure DS (:mod:`learning.kernel`); the model's successor slots are
allocated per explored (state, action) in chained blocks of :data:`SLOTS`, so memory
grows with what was explored (a continuous belt that lets several parts arrive during
one Pick&Place gives a (state, action) hundreds of successors; they get more blocks).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from learning.costs import (
    FORBIDDEN_COST,
    RULE_FORBIDDEN,
    RULE_PERMITTED,
    TERMINAL,
    preferred_choice,
    rule_key,
)
from learning.kernel import (
    ST_CYCLES,
    ST_EPISODES,
    ST_FORBIDDEN,
    ST_STEPS,
    ST_SUCCESS,
    ST_TRUNCATED,
    _more_parts,
    find_row,
    get_row,
    packed_step,
    rand_int,
)

#: Successor slots per block of the learned model (a belt's n + 1 arrivals fit in one).
SLOTS = 16
#: A (state, action) whose successors fill more than one block is backed up in full
#: every this many tries, and by a running mean in between (a full backup costs one
#: operation per distinct successor: hundreds on a continuous belt).
REFRESH = 32


@njit(cache=True, inline="always")
def _refresh(q, qp, n, v, vp, row, n_actions):  # noqa: ANN001
    """Cached ``V`` (best tried, permitted action; the optimistic value while there is
    none) and ``VP``."""
    best = FORBIDDEN_COST
    bestp = qp[row, 0]
    tried = False
    for a in range(n_actions):
        if n[row, a] > 0 and q[row, a] < FORBIDDEN_COST:
            tried = True
            if q[row, a] < best:
                best = q[row, a]
        if qp[row, a] < bestp:
            bestp = qp[row, a]
    vp[row] = bestp
    v[row] = best if tried else bestp


@njit(cache=True, inline="always")
def _count(succ, cnt, nxt, n_blocks, b, nrow):  # noqa: ANN001
    """One more observation of successor ``nrow`` in the chain of blocks from ``b``."""
    # One exit, every array used the same way on every path: inlined into the training
    # loop, a helper that returns early keeps numba's reference counting in every step
    # (see kernel_core.permitted).
    last = n_blocks[0]
    slot = -1
    while slot < 0:
        for k in range(succ.shape[1]):
            s = succ[b, k]
            if s == nrow or s == -1:
                slot = k
                break
        if slot < 0:
            if nxt[b] < 0:
                nxt[b] = last
                last += 1
            b = nxt[b]
    n_blocks[0] = last
    fresh = succ[b, slot] == -1
    succ[b, slot] = nrow
    cnt[b, slot] = 1 if fresh else cnt[b, slot] + 1


@njit(cache=True, inline="always")
def _known_rules(q, qp, n, v, vp, rkeys, rrows, rule, rshift, row, mask, belt, nn, c, bits):  # noqa: ANN001
    """Mark the Pick&Place of a newly met state that the agent already knows to be
    forbidden (it tried that part on that assembly before): no second try needed."""
    tl_mask = (np.int64(1) << bits) - 1
    for a in range(1, c + 1):
        part = (belt >> ((a - 1) * bits)) & tl_mask
        rr = find_row(rkeys, rrows, 0, rule_key(mask, part, nn), rshift)
        if rr >= 0 and rule[rr] == RULE_FORBIDDEN:
            q[row, a] = FORBIDDEN_COST
            qp[row, a] = FORBIDDEN_COST
            n[row, a] = 1
    _refresh(q, qp, n, v, vp, row, c + 1)


@njit(cache=True, inline="always")
def _backup(q, qp, qm, n, cost, blk, succ, cnt, nxt, v, vp, row, a, bonus):  # noqa: ANN001
    """Expected backup of ``(row, a)`` on the learned model: plain (``q``), optimistic
    mean (``qm``) and with the exploration bonus (``qp``).

    """
    tot = n[row, a]
    b = blk[row, a]
    acc = 0.0
    accp = 0.0
    while b >= 0:
        for k in range(succ.shape[1]):
            s = succ[b, k]
            if s == -1:
                break
            if s >= 0:
                acc += cnt[b, k] * v[s]
                accp += cnt[b, k] * vp[s]
        b = nxt[b]
    mean_cost = cost[row, a] / tot
    q[row, a] = mean_cost + acc / tot
    qm[row, a] = mean_cost + accp / tot
    opt = qm[row, a] - bonus / np.sqrt(tot)
    qp[row, a] = opt if opt > 0.0 else 0.0


# error_model="numpy": no division here can be by zero (every divisor is a count of
# tries >= 1, or 1 + |x|), and the raise paths of Python's model kept numba's reference
# counting of the tables in every step (tests/learning/test_kernel_codegen.py).
@njit(cache=True, error_model="numpy")
def train_dyna(
    run,
    rng,
    keys,
    rows,
    n_rows,
    q,
    qp,
    qm,
    n,
    cost,
    v,
    vp,
    blk,
    succ,
    cnt,
    nxt,
    n_blocks,
    rkeys,
    rrows,
    rn_rows,
    rule,
    shift,
    rshift,
    stats,
    step_limit,
    episode_limit,
    bonus,
):  # noqa: ANN001
    """Episodes until ``stats[ST_STEPS]`` reaches ``step_limit``, ``stats[ST_EPISODES]``
    reaches ``episode_limit``, or a table is full.

    ``run`` is the kernel's :class:`learning.kernel.Run` (problem, belt clock, cycle
    cap). Returns 0 when a limit was reached, 1 when the caller must grow the
    tables and call again (the draws do not depend on where a batch ends).
    """
    nn, c, bits, prereq = run.n, run.c, run.bits, run.prereq
    full = (np.int64(1) << np.int64(nn)) - 1
    n_actions = c + 1
    belt_mask = (np.int64(1) << np.int64(c * bits)) - 1
    tl_mask = (np.int64(1) << bits) - 1
    cap_rows = q.shape[0]
    cap_blocks = succ.shape[0]
    max_cycles = run.max_cycles
    while stats[ST_STEPS] < step_limit and stats[ST_EPISODES] < episode_limit:
        # room for one more episode: a row and a block per step
        if (
            n_rows[0] + max_cycles + 2 > cap_rows
            or n_blocks[0] + max_cycles + 2 > cap_blocks
            or rn_rows[0] + (max_cycles + 2) * n_actions > rule.shape[0]
        ):
            return 1
        mask = np.int64(0)
        belt = np.int64(0)
        for k in range(c):
            belt |= np.int64(rand_int(rng, nn + 1)) << np.int64(k * bits)
        before = n_rows[0]
        row = get_row(keys, rows, n_rows, 0, mask | (belt << nn), shift)
        if n_rows[0] > before:
            _known_rules(q, qp, n, v, vp, rkeys, rrows, rule, rshift, row, mask, belt, nn, c,
                         bits)  # fmt: skip
        length = 0
        while True:
            # greedy on the optimistic table, ties at random
            a = 0
            best = qp[row, 0]
            ties = 1
            for aa in range(1, n_actions):
                x = qp[row, aa]
                if x < best:
                    best = x
                    a = aa
                    ties = 1
                elif x == best:
                    ties += 1
                    if rand_int(rng, ties) == 0:
                        a = aa
            first = 1 if mask == 0 else 0
            part = (belt >> ((a - 1) * bits)) & tl_mask if a > 0 else 0
            mask2, belt2, status = packed_step(
                mask, belt, a, rand_int(rng, nn + 1), prereq, full, bits, belt_mask
            )
            stats[ST_STEPS] += 1
            length += 1
            if a > 0:
                rr = get_row(rkeys, rrows, rn_rows, 0, rule_key(mask, part, nn), rshift)
                rule[rr] = RULE_FORBIDDEN if status == 2 else RULE_PERMITTED
            if status == 2:
                q[row, a] = FORBIDDEN_COST
                qp[row, a] = FORBIDDEN_COST
                n[row, a] = 1
                _refresh(q, qp, n, v, vp, row, n_actions)
                stats[ST_FORBIDDEN] += 1
                break
            done = 1 if status == 1 else 0
            step_cost = 1.0
            if run.timed:
                step_cost = run.seconds[first, done, a, part]
                extra = run.shifts[first, done, a, part] - 1
                if extra > 0 and done == 0:
                    belt2 = _more_parts(belt2, extra, rng, nn, bits, belt_mask)
            if blk[row, a] < 0:
                blk[row, a] = n_blocks[0]
                n_blocks[0] += 1
            b = blk[row, a]
            n[row, a] += 1
            cost[row, a] += step_cost
            nrow = TERMINAL
            if done == 0:
                before = n_rows[0]
                nrow = get_row(keys, rows, n_rows, 0, mask2 | (belt2 << nn), shift)
                if n_rows[0] > before:
                    _known_rules(q, qp, n, v, vp, rkeys, rrows, rule, rshift, nrow, mask2,
                                 belt2, nn, c, bits)  # fmt: skip
            _count(succ, cnt, nxt, n_blocks, b, nrow)
            if nxt[b] < 0 or n[row, a] % REFRESH == 0:
                _backup(q, qp, qm, n, cost, blk, succ, cnt, nxt, v, vp, row, a, bonus)
            else:  # many successors: a running mean, recomputed every REFRESH tries
                tot = n[row, a]
                q[row, a] += (step_cost + (v[nrow] if nrow >= 0 else 0.0) - q[row, a]) / tot
                qm[row, a] += (step_cost + (vp[nrow] if nrow >= 0 else 0.0) - qm[row, a]) / tot
                opt = qm[row, a] - bonus / np.sqrt(tot)
                qp[row, a] = opt if opt > 0.0 else 0.0
            _refresh(q, qp, n, v, vp, row, n_actions)
            if done:
                stats[ST_SUCCESS] += 1
                stats[ST_CYCLES] += length
                break
            row = nrow
            mask = mask2
            belt = belt2
            if length >= max_cycles:
                stats[ST_TRUNCATED] += 1
                break
        stats[ST_EPISODES] += 1
    return 0


@njit(cache=True, error_model="numpy")  # as train_dyna
def sweep(q, qp, qm, n, cost, blk, succ, cnt, nxt, v, vp, n_rows, n_actions, sweeps, tol):  # noqa: ANN001
    """Plain expected backups over every explored (state, action) until no value moves
    by more than ``tol`` (relative); returns the sweeps made. The states are taken in
    the order of their current values, nearest the finished module first, so one sweep
    carries a value from the goal outwards along the whole assembly. The strategy is
    read from these values."""
    done = 0
    order = np.argsort(v[:n_rows])
    for _ in range(sweeps):
        change = 0.0
        for j in range(n_rows):
            r = order[j]
            for a in range(n_actions):
                if n[r, a] > 0 and q[r, a] < FORBIDDEN_COST:
                    old = q[r, a]
                    _backup(q, qp, qm, n, cost, blk, succ, cnt, nxt, v, vp, r, a, 0.0)
                    d = abs(q[r, a] - old) / (1.0 + abs(old))
                    if d > change:
                        change = d
            _refresh(q, qp, n, v, vp, r, n_actions)
        done += 1
        if change <= tol:
            break
        order = np.argsort(v[:n_rows])
    return done


@njit(cache=True)
def standard_errors(q, n, cost, blk, succ, cnt, nxt, v, n_rows, n_actions, min_tries, passes):  # noqa: ANN001
    """Standard error of every tried, permitted ``Q(s, a)``.

    Two sources: the spread of ``cost + V(s')`` over the learned successors (over the
    square root of the tries), and the errors of the successors' own values, weighted by
    their squared frequencies (a few well-known successors pass theirs on, hundreds of
    equally likely ones average them out). The second is propagated from the finished
    module outwards in ``passes`` sweeps. An estimate from fewer than ``min_tries`` tries
    gets an infinite error: it is no evidence. What a successor passes on is capped at
    the size of the estimate itself (``|Q(s, a)|``): a rarely met successor once made
    every state upstream of it look infinitely uncertain, and a fitting part that clearly
    paid off (4.0 against 6.5 cycles after 300 tries) was still left to the default.
    """
    se = np.zeros((n_rows, n_actions))
    local = np.zeros((n_rows, n_actions))
    ev = np.zeros(n_rows)  # error of V(s): of the best tried action's estimate
    order = np.argsort(v[:n_rows])
    for p in range(passes + 1):
        for j in range(n_rows):
            r = order[j]
            best = -1
            for a in range(n_actions):
                tot = n[r, a]
                if tot == 0 or q[r, a] >= FORBIDDEN_COST:
                    continue
                if best < 0 or q[r, a] < q[r, best]:
                    best = a
                if tot < min_tries:
                    se[r, a] = np.inf
                    continue
                mean_cost = cost[r, a] / tot
                scale = abs(q[r, a])  # see the docstring: the cap of inherited errors
                m1 = 0.0
                m2 = 0.0
                inherited = 0.0
                b = blk[r, a]
                while b >= 0:
                    for k in range(succ.shape[1]):
                        s = succ[b, k]
                        if s == -1:
                            break
                        x = mean_cost + (v[s] if s >= 0 else 0.0)
                        m1 += cnt[b, k] * x
                        m2 += cnt[b, k] * x * x
                        if p > 0 and s >= 0:
                            w = cnt[b, k] / tot
                            inherited += w * w * min(ev[s], scale) ** 2
                    b = nxt[b]
                if p == 0:
                    m1 /= tot
                    var = m2 / tot - m1 * m1
                    local[r, a] = var / tot if var > 0.0 else 0.0
                se[r, a] = np.sqrt(local[r, a] + inherited)
            ev[r] = se[r, best] if best >= 0 else 1e6
    return se


@njit(cache=True, inline="always")
def dyna_action(keys, rows, q, n, margin, rkeys, rrows, rule, shift, rshift, mask, tls, nn, bits):  # noqa: ANN001
    """The learned strategy's action in one full state.

    The default is the management's preference among the Pick&Place the agent knows to
    be permitted (it mounted that part on that assembly before): the highest TL, else
    None. Where the agent has estimates of the default and of another action, it takes
    the other one if it is better by more than the ``margin`` of the two (``z``
    standard errors, see :func:`learning.costs.preferred_choice`).
    """
    c = tls.shape[0]
    key = np.int64(mask)
    for k in range(c):
        key |= np.int64(tls[k]) << np.int64(nn + k * bits)
    default = 0
    for k in range(c, 0, -1):
        rr = find_row(rkeys, rrows, 0, rule_key(mask, tls[k - 1], nn), rshift)
        if rr >= 0 and rule[rr] == RULE_PERMITTED:
            default = k
            break
    row = find_row(keys, rows, 0, key, shift)
    return preferred_choice(q, n, margin, row, default, c)


@njit(cache=True)
def dyna_actions(
    keys, rows, q, n, margin, rkeys, rrows, rule, shift, rshift, masks, digits, nn, bits
):  # noqa: ANN001
    """:func:`dyna_action` in every dense state (:func:`sbc.kernel.mdp.state_space` order;
    ``digits``: :func:`learning.kernel_core.belt_digits`)."""
    belts = digits.shape[0]
    out = np.empty(masks.shape[0] * belts, dtype=np.int64)
    for i in range(masks.shape[0]):
        for b in range(belts):
            tls = digits[b]
            out[i * belts + b] = dyna_action(
                keys, rows, q, n, margin, rkeys, rrows, rule, shift, rshift, masks[i], tls,
                nn, bits,
            )  # fmt: skip
    return out
