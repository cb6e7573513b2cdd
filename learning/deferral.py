"""c agents that learn when to let their part pass: the default multi-agent learner.

The paper's management asks the agents from TL c down and takes the first Pick&Place
it is offered. Its agents see ``[a_1..a_n, tl_i]`` and learn, in effect, whether their
part fits; the strategy they express is then "mount what fits, highest TL first" (the
greedy rule), which is off by up to 1.7 % on cells where taking a lower part first
would let a part further along the belt be mounted before it leaves.

Here the management is the same, but an agent may *pass* a part that fits, so that the
lower TLs are asked. To decide that it needs to know what it would pass to, and what
will still be on the belt after this cycle, so agent i sees ``[a_1..a_n, tl_i, U_i,
W_i, N_i]``: ``U_i`` the set of part types not yet mounted that lie on the TLs below
it (1..i-1), ``W_i`` the same set for the TLs above it that stay on the belt (i+1..c-1;
TL c leaves), and ``N_i`` the part on TL i - 1 if it is not mounted yet: the one that
reaches TL i next. Without ``N_i`` an agent on TL 5 could not tell a part it waits for
one TL below from the same part four TLs below, and on a 4-part cell at c = 5 one seed
in ten stayed 0.14 % off for it. A belt that moves several TLs during one Pick&Place (a
continuous belt on the time objective) leaves ``N_i`` out: the part below is not the one
that comes next, and the larger table only learns slower. Sets, not positions: at most ``F (n+1)^2 4^n``
states per agent, never growing with ``(n+1)^c`` (see :func:`per_agent_states`); with
c <= 2, agent 1 sees the paper's ``F (n+1)``. Agent i also keeps the paper's ``[a_1..a_n, tl_i]`` table of what it has
learned about the rules (this part cannot be mounted now: the paper's -inf), shared by
all its contexts, so a rule is learned once per agent, not once per context.

Learning: every agent that decided in a step (took, or passed a part it knew could be
mounted) learns from that step, the agents below the one that took were not asked and
learn nothing, and an agent with nothing it could mount has no decision. What an agent
learns is the cost that followed its decision: the cycles (or seconds) until the module
was complete, a Monte Carlo return. An agent sees only part of the state, so a
bootstrapped target (the next decision's estimate, itself an average over states the
agent cannot tell apart) would be biased; a return is not. Each estimate is a running
average with step size ``n^-omega`` (count-based: early returns, taken under a worse
strategy, fade). Exploration is epsilon-greedy on each decision with a linear decay,
and an agent tries its Pick&Place before ever passing. The final strategy follows the
management's preference unless passing is better by more than ``z`` standard errors
(:mod:`learning.costs`).
"""

from __future__ import annotations

from math import comb

import numpy as np
from numba import njit

from learning.costs import RULE_FORBIDDEN, RULE_PERMITTED, RULE_UNKNOWN, rule_key
from learning.kernel import (
    ST_CYCLES,
    ST_EPISODES,
    ST_FORBIDDEN,
    ST_STEPS,
    ST_SUCCESS,
    ST_TRUNCATED,
    find_row,
    get_row,
    rand_float,
    rand_int,
    shift_belt,
)

PICK, PASS = 0, 1


@njit(cache=True, inline="always")
def context_key(mask, tls, i, n, bits, near):  # noqa: ANN001
    """Agent ``i``'s (0-based) state ``[a, tl_i, U_i, W_i]`` (and, with ``near``, ``N_i``) as
    one integer key."""
    below = np.int64(0)
    for j in range(i):
        p = tls[j]
        if p > 0 and not (mask >> (p - 1)) & 1:
            below |= np.int64(1) << np.int64(p - 1)
    above = np.int64(0)
    for j in range(i + 1, tls.shape[0] - 1):  # TL c leaves now: not part of any future
        p = tls[j]
        if p > 0 and not (mask >> (p - 1)) & 1:
            above |= np.int64(1) << np.int64(p - 1)
    nxt = np.int64(0)
    if near and i > 0:
        p = tls[i - 1]
        if p > 0 and not (mask >> (p - 1)) & 1:
            nxt = np.int64(p)
    return (
        np.int64(mask)
        | (np.int64(tls[i]) << np.int64(n))
        | (below << np.int64(n + bits))
        | (above << np.int64(2 * n + bits))
        | (nxt << np.int64(3 * n + bits))
    )


@njit(cache=True, inline="always")
def _rate(eps_start, eps_end, frac, decay):  # noqa: ANN001
    if frac >= decay or decay <= 0.0:
        return eps_end
    return eps_start + (eps_end - eps_start) * frac / decay


@njit(cache=True)
def train_deferral(
    run,
    rng,
    keys,
    rows,
    n_rows,
    q,
    n,
    s2,
    rkeys,
    rrows,
    rn_rows,
    rule,
    shift,
    rshift,
    stats,
    step_limit,
    episode_limit,
    schedule,
    total,
    eps_start,
    eps_end,
    decay,
    omega,
    rates,
    buf,
    tbuf,
    near,
):  # noqa: ANN001
    """Episodes until ``stats[ST_STEPS]`` reaches ``step_limit`` or ``stats[ST_EPISODES]``
    ``episode_limit`` (0), or a table must grow first (1); the draws do not depend on
    where a batch ends.

    ``run`` is a :class:`learning.costs.CostRun`; ``total`` the run's budget in the
    unit of ``stats[schedule]`` (steps or episodes: the exploration schedule's time
    base); ``rates[k]`` is ``k ** -omega`` for small ``k`` (a power per update would cost
    more than the rest of it); ``buf`` and ``tbuf`` hold one episode's decisions (agent,
    row, choice) and the cost elapsed before each.
    """
    nn, c, bits, prereq = run.n, run.c, run.bits, run.prereq
    full = (np.int64(1) << np.int64(nn)) - 1
    tls = np.zeros(c, dtype=np.int64)
    cap = q.shape[1]
    rcap = rule.shape[1]
    max_cycles = run.max_cycles
    while stats[ST_STEPS] < step_limit and stats[ST_EPISODES] < episode_limit:
        for t in range(c):
            if n_rows[t] + max_cycles + 2 > cap or rn_rows[t] + max_cycles + 2 > rcap:
                return 1
        mask = np.int64(0)
        for k in range(c):
            tls[k] = rand_int(rng, nn + 1)
        decisions = 0
        elapsed = 0.0
        length = 0
        status = 0
        eps = _rate(eps_start, eps_end, stats[schedule] / total, decay)
        while True:
            sel = -1
            for i in range(c - 1, -1, -1):
                p = tls[i]
                if p == 0:
                    continue  # an empty TL: nothing to decide
                rr = get_row(rkeys, rrows, rn_rows, i, rule_key(mask, p, nn), rshift)
                if rule[i, rr] == RULE_FORBIDDEN:
                    continue
                r = get_row(keys, rows, n_rows, i, context_key(mask, tls, i, nn, bits, near), shift)
                if rand_float(rng) < eps:
                    a = rand_int(rng, 2)
                elif n[i, r, PICK] == 0:
                    a = PICK  # try the part before ever letting it pass
                elif n[i, r, PASS] == 0:
                    a = rand_int(rng, 2)
                else:
                    a = PICK if q[i, r, PICK] <= q[i, r, PASS] else PASS
                if a == PICK and rule[i, rr] == RULE_UNKNOWN:
                    bit = np.int64(1) << np.int64(p - 1)
                    ok = (mask & bit) == 0 and (mask & prereq[p - 1]) == prereq[p - 1]
                    if not ok:
                        rule[i, rr] = RULE_FORBIDDEN
                        status = 2
                        break
                    rule[i, rr] = RULE_PERMITTED
                buf[decisions, 0] = i
                buf[decisions, 1] = r
                buf[decisions, 2] = a
                tbuf[decisions] = elapsed
                decisions += 1
                if a == PICK:
                    sel = i
                    break
            if status == 2:
                stats[ST_FORBIDDEN] += 1
                break
            first = 1 if mask == 0 else 0
            action = sel + 1
            part = tls[sel] if sel >= 0 else 0
            if sel >= 0:
                mask |= np.int64(1) << np.int64(part - 1)
                tls[sel] = 0
            done = 1 if mask == full else 0
            step_cost = 1.0
            moves = 1
            if run.timed:
                step_cost = run.seconds[first, done, action, part]
                moves = run.shifts[first, done, action, part]
            elapsed += step_cost
            length += 1
            stats[ST_STEPS] += 1
            if done:
                status = 1
                stats[ST_SUCCESS] += 1
                stats[ST_CYCLES] += length
                break
            for _ in range(moves):
                shift_belt(tls, rand_int(rng, nn + 1))
            if length >= max_cycles:
                stats[ST_TRUNCATED] += 1
                break  # its returns are censored at the cap: still a (lower) bound
        if status != 2:
            for e in range(decisions):
                i, r, a = buf[e, 0], buf[e, 1], buf[e, 2]
                g = elapsed - tbuf[e]
                n[i, r, a] += 1
                k = n[i, r, a]
                alpha = rates[k] if k < rates.shape[0] else k**-omega
                q[i, r, a] += alpha * (g - q[i, r, a])
                s2[i, r, a] += alpha * (g * g - s2[i, r, a])
        stats[ST_EPISODES] += 1
    return 0


@njit(cache=True, inline="always")
def _takes(q, n, s2, i, r, omega, z):  # noqa: ANN001
    """Whether agent ``i`` takes its (permitted) part in context row ``r``: yes, unless
    passing was tried and is better by more than ``z`` standard errors."""
    if r < 0 or n[i, r, PASS] == 0 or n[i, r, PICK] == 0:
        return True
    var = 0.0
    for a in (PICK, PASS):
        spread = s2[i, r, a] - q[i, r, a] ** 2
        if spread > 0.0:
            var += spread * n[i, r, a] ** -omega  # the running average's own variance
    return not q[i, r, PASS] + z * np.sqrt(var) < q[i, r, PICK]


@njit(cache=True, inline="always")
def deferral_action(
    keys, rows, q, n, s2, rkeys, rrows, rule, shift, rshift, mask, tls, nn, bits, omega, z, near
):  # noqa: ANN001
    """The derived strategy's action in one full state (0 None, k Pick&Place of TL k)."""
    c = tls.shape[0]
    for i in range(c - 1, -1, -1):
        p = tls[i]
        if p == 0:
            continue
        rr = find_row(rkeys, rrows, i, rule_key(mask, p, nn), rshift)
        if rr < 0 or rule[i, rr] != RULE_PERMITTED:
            continue  # not known to be permitted: the agent does not offer it
        r = find_row(keys, rows, i, context_key(mask, tls, i, nn, bits, near), shift)
        if _takes(q, n, s2, i, r, omega, z):
            return i + 1
    return 0


@njit(cache=True)
def deferral_actions(
    keys, rows, q, n, s2, rkeys, rrows, rule, shift, rshift, masks, digits, nn, bits, omega, z, near
):  # noqa: ANN001
    """The derived strategy in every dense state (:func:`sbc.kernel.mdp.state_space` order;
    ``digits``: :func:`learning.kernel_core.belt_digits`)."""
    belts = digits.shape[0]
    out = np.empty(masks.shape[0] * belts, dtype=np.int64)
    for i in range(masks.shape[0]):
        for b in range(belts):
            tls = digits[b]
            out[i * belts + b] = deferral_action(
                keys, rows, q, n, s2, rkeys, rrows, rule, shift, rshift, masks[i], tls, nn,
                bits, omega, z, near,
            )  # fmt: skip
    return out


def per_agent_states(
    feasible: list[int], n_parts: int, agent: int, tls: int, near: bool = True
) -> int:
    """States agent ``agent`` (1-based) of ``tls`` can see: ``[a, tl_i, U_i, W_i, N_i]``
    over the feasible assemblies, ``U_i`` a set of at most ``agent - 1`` and ``W_i`` one of
    at most ``tls - 1 - agent`` of the parts not yet mounted, ``N_i`` (with ``near``) the
    part of ``U_i`` on TL i - 1, or none.

    With c = 1 or 2, agent 1 sees the paper's ``F (n+1)``. It is at most ``F (n+1)^2 4^n``
    whatever c is, and never grows with ``(n+1)^c``.
    """

    def sets(free: int, most: int) -> int:
        return sum(comb(free, j) for j in range(min(max(most, 0), free) + 1))

    def below(free: int, lower: int) -> int:
        """``(U_i, N_i)`` pairs from ``lower`` TLs: N none and U from the TLs under
        TL i - 1, or N one of the parts of U."""
        if not near or lower == 0:
            return sets(free, lower)
        return sets(free, lower - 1) + sum(
            j * comb(free, j) for j in range(1, min(lower, free) + 1)
        )

    total = 0
    for mask in feasible:
        free = n_parts - bin(mask).count("1")
        total += (n_parts + 1) * below(free, agent - 1) * sets(free, tls - 1 - agent)
    return total
