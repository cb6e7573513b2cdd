"""The compiled step of :class:`learning.vector_env.AssemblyCellVectorEnv`: every
sub-environment in one numba loop.

A sub-environment's state is its state vector and the bit mask of its mounted parts
(a part p may be mounted when its bit is clear and its precedence mask ``prereq[p-1]`` is
mounted, as :meth:`sbc.kernel.product.Product.can_mount` decides); its random values come from its own row of a buffer that
the Python side fills from the sub-environment's generator (so the kernel itself draws
nothing and is deterministic). One call applies one action per sub-environment with
Gymnasium's next-step autoreset: a sub-environment whose episode ended in the previous
call is reset instead (its action ignored, reward 0, neither terminated nor truncated).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def _mountable(mask, prereq, n):  # noqa: ANN001, ANN202
    """Bit p (1..n) set for every part p that may be mounted on ``mask``; bit 0 (an empty
    TL) never."""
    ok = 0
    for p in range(1, n + 1):
        bit = 1 << (p - 1)
        need = prereq[p - 1]
        if not mask & bit and (mask & need) == need:
            ok |= 1 << p
    return ok


@njit(cache=True, inline="always")
def _reset_one(e, mi, ok, sv, cycles, pending, draws, pos, start, n, c):  # noqa: ANN001
    """Start an episode in sub-environment ``e``: empty assembly, TLs from its draws."""
    for p in range(n):
        sv[e, p] = 0
    for k in range(c):  # tl_1 first
        sv[e, n + k] = draws[e, pos[e]]
        pos[e] += 1
    mi[e] = 0
    ok[e] = start
    cycles[e] = 0
    pending[e] = False


@njit(cache=True)
def reset_all(mi, ok, sv, cycles, pending, draws, pos, prereq, n, c):  # noqa: ANN001
    """Start an episode in every sub-environment: empty assembly, TLs from the draws."""
    start = _mountable(0, prereq, n)
    for e in range(mi.shape[0]):
        _reset_one(e, mi, ok, sv, cycles, pending, draws, pos, start, n, c)


@njit(cache=True)
def write_views(ok, sv, n, c, obs, amask):  # noqa: ANN001
    """Copy the state vectors to ``obs`` and write every action mask."""
    for e in range(ok.shape[0]):
        for p in range(n + c):
            obs[e, p] = sv[e, p]
        amask[e, 0] = 1
        for k in range(c):
            amask[e, k + 1] = (ok[e] >> sv[e, n + k]) & 1


@njit(cache=True)
def step_all(  # noqa: PLR0913
    actions,  # noqa: ANN001
    mi,  # noqa: ANN001
    ok,  # noqa: ANN001
    sv,  # noqa: ANN001
    cycles,  # noqa: ANN001
    pending,  # noqa: ANN001
    draws,  # noqa: ANN001
    pos,  # noqa: ANN001
    prereq,  # noqa: ANN001
    n,  # noqa: ANN001
    c,  # noqa: ANN001
    full,  # noqa: ANN001
    max_cycles,  # noqa: ANN001
    forbidden_reward,  # noqa: ANN001
    obs,  # noqa: ANN001
    rew,  # noqa: ANN001
    term,  # noqa: ANN001
    trunc,  # noqa: ANN001
    amask,  # noqa: ANN001
    new_part,  # noqa: ANN001
    forbidden,  # noqa: ANN001
    stepped,  # noqa: ANN001
):  # noqa: ANN202
    """One step of every sub-environment (see the module doc); fills the output arrays.

    ``sv[e]`` is sub-environment e's state vector ``[a_1..a_n, tl_1..tl_c]``, ``mi[e]``
    the bit mask of its mounted parts (``full`` when complete), ``ok[e]`` the parts that
    may be mounted on it (:func:`_mountable`, updated when a part is mounted).

    Returns:
        The index of the first action outside 0..c (then nothing was stepped), else -1,
        or -2 when some draw buffer holds fewer than c values afterwards (refill it).
    """
    for e in range(actions.shape[0]):
        if actions[e] < 0 or actions[e] > c:
            return e
    room = draws.shape[1] - c
    low = False
    start = _mountable(0, prereq, n)
    for e in range(actions.shape[0]):
        rew[e] = 0.0
        term[e] = False
        trunc[e] = False
        forbidden[e] = False
        if pending[e]:  # next-step autoreset: the action is ignored
            _reset_one(e, mi, ok, sv, cycles, pending, draws, pos, start, n, c)
            stepped[e] = False
            new_part[e] = 0
            low |= pos[e] > room
            continue
        new = draws[e, pos[e]]  # drawn first, forbidden action or not
        pos[e] += 1
        low |= pos[e] > room
        stepped[e] = True
        new_part[e] = new
        cycles[e] += 1
        a = actions[e]
        i = mi[e]
        if a > 0:
            part = sv[e, n + a - 1]
            if not (ok[e] >> part) & 1:  # an empty TL (bit 0) or a part it may not take
                rew[e] = forbidden_reward
                term[e] = True
                forbidden[e] = True
                pending[e] = True
                continue
            sv[e, part - 1] = part
            sv[e, n + a - 1] = 0
            i |= 1 << (part - 1)
            mi[e] = i
            ok[e] = _mountable(i, prereq, n)
        for k in range(c - 1, 0, -1):  # the belt shifts; tl_c leaves the cell
            sv[e, n + k] = sv[e, n + k - 1]
        sv[e, n] = new
        if i == full:
            rew[e] = 1.0
            term[e] = True
            pending[e] = True
        elif cycles[e] >= max_cycles:
            trunc[e] = True
            pending[e] = True
    write_views(ok, sv, n, c, obs, amask)
    return -2 if low else -1
