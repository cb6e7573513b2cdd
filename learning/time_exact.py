"""Exact evaluation of a strategy on the time-aware model: seconds per module, no sampling.

Two figures, both exact:

- **Per module from the episode start** (empty assembly, every TL uniform in 0..n, as
  :mod:`learning.exact` defines episodes): finite-horizon policy evaluation over at
  most ``max_cycles`` decisions of the success probability ``P``, and of
  ``E[seconds * 1{success}]``, ``E[cycles * 1{success}]`` and ``E[robot seconds *
  1{success}]``. The successors of a step of ``L`` belt shifts are one block of
  ``(n+1)^L`` dense states (:mod:`sbc.kernel.smdp`), so one block sum per level and iteration
  serves every state leading into a block. With unit durations it is exactly
  :func:`learning.exact.evaluate_actions` (a test checks it).
- **Long run** (:func:`long_run`): in a line, module i + 1 starts with the belt module
  i left behind, not with a fresh uniform belt. The start belts form a Markov chain;
  forward propagation of the start distribution through one module gives the next
  module's, repeated until it is stationary, and the stationary expected seconds per
  module are what a long simulation of the line converges to (renewal-reward
  theorem); its robot utilisation is expected robot seconds over expected seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from learning.model import DEFAULT_MAX_CYCLES
from learning.report import SUCCESS_TOLERANCE, TimedEvaluation
from sbc.kernel.mdp import COMPLETES, FORBIDDEN, MISSING, NORMAL, TARGET, StateSpace
from sbc.kernel.smdp import TimedTransitions, reachable_timed, timed_transitions
from sbc.kernel.timing import CellTiming


@njit(cache=True)
def _offsets(size, m, c):  # noqa: ANN001, ANN202
    """Start of each level's block sums in one flat buffer (level 0 unused)."""
    off = np.zeros(c + 2, dtype=np.int64)
    width = size
    for L in range(1, c + 1):
        width //= m
        off[L + 1] = off[L] + width
    return off


@njit(cache=True)
def _level_sums(x, buf, off, m, c):  # noqa: ANN001
    """``buf[off[L] + b]``: sum of ``x`` over block b of ``m^L`` consecutive states."""
    for L in range(1, c + 1):
        lo = off[L]
        width = off[L + 1] - lo
        for b in range(width):
            acc = 0.0
            base = b * m
            if L == 1:
                for k in range(m):
                    acc += x[base + k]
            else:
                prev = off[L - 1]
                for k in range(m):
                    acc += buf[prev + base + k]
            buf[lo + b] = acc


@njit(cache=True)
def _iterate_timed(kind, level, block, seconds, robot, absorbing, n, c, max_cycles):  # noqa: ANN001
    """Finite-horizon evaluation of P(absorbed in ``absorbing``) and, for COMPLETES, of
    the expected seconds, cycles and robot seconds times the success indicator.

    Returns:
        Per-state arrays ``(p, g_seconds, g_cycles, g_robot)`` and the iterations.
    """
    m = n + 1
    size = kind.shape[0]
    off = _offsets(size, m, c)
    p = np.zeros(size)
    gs = np.zeros(size)
    gc = np.zeros(size)
    gr = np.zeros(size)
    bp = np.zeros(off[c + 1])
    bs = np.zeros(off[c + 1])
    bc = np.zeros(off[c + 1])
    br = np.zeros(off[c + 1])
    normal = np.flatnonzero(kind == NORMAL)
    scale = np.empty(c + 1)
    for L in range(c + 1):
        scale[L] = 1.0 / m**L
    for s in range(size):
        if kind[s] == absorbing:
            p[s] = 1.0
            if absorbing == COMPLETES:
                gs[s] = seconds[s]
                gc[s] = 1.0
                gr[s] = robot[s]
    t = 1
    while t < max_cycles:
        _level_sums(p, bp, off, m, c)
        _level_sums(gs, bs, off, m, c)
        _level_sums(gc, bc, off, m, c)
        _level_sums(gr, br, off, m, c)
        check = (t & 7) == 0 or t + 1 == max_cycles
        change = 0.0
        for i in range(normal.shape[0]):
            s = normal[i]
            L = level[s]
            at = off[L] + block[s]
            f = scale[L]
            ps = bp[at] * f
            ss = seconds[s] * ps + bs[at] * f
            cs = ps + bc[at] * f
            rs = robot[s] * ps + br[at] * f
            if check:
                d = max(abs(ps - p[s]), abs(ss - gs[s]) / (1.0 + ss))
                d = max(d, abs(cs - gc[s]) / (1.0 + cs))
                if d > change:
                    change = d
            p[s] = ps
            gs[s] = ss
            gc[s] = cs
            gr[s] = rs
        t += 1
        if check and change <= 1e-15:
            break
    return p, gs, gc, gr, t


def evaluate_timed(
    space: StateSpace,
    actions: np.ndarray,
    timing: CellTiming,
    max_cycles: int = DEFAULT_MAX_CYCLES,
    detail: bool = True,
) -> TimedEvaluation:
    """Exact time-aware figures of a strategy given by its action in every dense state.

    Args:
        space: The state space.
        actions: Action per dense state; -1 where the strategy has none.
        timing: Belt clock and task times.
        max_cycles: Cap on decisions per episode.
        detail: Also the forbidden/missing/truncated probabilities and reachable states.
    """
    tt = timed_transitions(space, actions, timing)
    return _evaluate(space, tt, max_cycles, detail)


def _evaluate(
    space: StateSpace, tt: TimedTransitions, max_cycles: int, detail: bool
) -> TimedEvaluation:
    n, c, belts = space.n_parts, space.tls, space.belts
    args = (tt.kind, tt.level, tt.block, tt.seconds, tt.robot_s)
    p, gs, gc, gr, _ = _iterate_timed(*args, COMPLETES, n, c, max_cycles)
    ps = p[:belts].sum() / belts
    if ps > 0:
        sec, cyc, rob = (x[:belts].sum() / belts / ps for x in (gs, gc, gr))
    else:
        sec = cyc = rob = math.nan
    if not detail:
        return TimedEvaluation(ps, cyc, math.nan, math.nan, math.nan, max_cycles, -1, sec, rob)

    def absorbed(kind: int) -> float:
        if not (tt.kind == kind).any():
            return 0.0
        return float(_iterate_timed(*args, kind, n, c, max_cycles)[0][:belts].sum() / belts)

    fs, xs = absorbed(FORBIDDEN), absorbed(MISSING)
    seen = reachable_timed(space, tt)
    reach = int((seen & (tt.kind != TARGET)).sum())
    trunc = max(0.0, 1.0 - ps - fs - xs)
    return TimedEvaluation(ps, cyc, fs, xs, trunc, max_cycles, reach, sec, rob)


@dataclass(frozen=True)
class LongRun:
    """Stationary figures of a strategy run module after module (the belt carried over).

    Attributes:
        mean_seconds: Expected seconds per module in the long run.
        mean_cycles: Expected decisions per module.
        robot_utilisation: Expected robot seconds over expected seconds.
        modules_per_hour: ``3600 / mean_seconds``.
        modules: Modules propagated until the start distribution was stationary.
    """

    mean_seconds: float
    mean_cycles: float
    robot_utilisation: float
    modules_per_hour: float
    modules: int


@njit(cache=True)
def _one_module(start, kind, level, block, seconds, robot, n, c, max_cycles):  # noqa: ANN001
    """Forward propagation of a start-belt distribution through one module.

    Returns:
        ``(end belt distribution, E[seconds], E[cycles], E[robot s], unfinished mass)``.
    """
    m = n + 1
    size = kind.shape[0]
    belts = m**c
    full0 = size - belts  # first state of the complete assembly
    off = _offsets(size, m, c)
    d = np.zeros(size)
    d[:belts] = start
    mass = np.zeros(off[c + 1])
    end = np.zeros(belts)
    es = 0.0
    ec = 0.0
    er = 0.0
    left = 0.0
    for _ in range(max_cycles):
        mass[:] = 0.0
        for s in range(size):
            w = d[s]
            if w == 0.0:
                continue
            if kind[s] in (NORMAL, COMPLETES):
                es += w * seconds[s]
                er += w * robot[s]
                ec += w
                mass[off[level[s]] + block[s]] += w
        d[:] = 0.0
        for L in range(1, c + 1):
            width = m**L
            f = 1.0 / width
            for b in range(off[L + 1] - off[L]):
                w = mass[off[L] + b]
                if w != 0.0:
                    w *= f
                    base = b * width
                    for r in range(width):
                        d[base + r] += w
        left = 0.0
        for b in range(belts):
            end[b] += d[full0 + b]
            d[full0 + b] = 0.0
        for s in range(full0):
            if kind[s] in (NORMAL, COMPLETES):
                left += d[s]
        if left < 1e-16:
            break
    return end, es, ec, er, left


def long_run(
    space: StateSpace,
    actions: np.ndarray,
    timing: CellTiming,
    max_cycles: int = DEFAULT_MAX_CYCLES,
    max_modules: int = 500,
    tol: float = 1e-12,
) -> LongRun:
    """Exact long-run seconds per module of a strategy that always succeeds.

    Raises:
        ValueError: if the strategy can fail (then there is no long run).
    """
    tt = timed_transitions(space, actions, timing)
    n, c, belts = space.n_parts, space.tls, space.belts
    mu = np.full(belts, 1.0 / belts)
    args = (tt.kind, tt.level, tt.block, tt.seconds, tt.robot_s, n, c, max_cycles)
    modules = 0
    while True:
        end, es, ec, er, _ = _one_module(mu, *args)
        modules += 1
        done = float(end.sum())
        if done < 1.0 - SUCCESS_TOLERANCE:
            raise ValueError(f"the strategy completes a module with probability {done:.6g} < 1")
        nxt = end / done
        change = float(np.abs(nxt - mu).sum())
        mu = nxt
        if change <= tol or modules >= max_modules:
            break
    return LongRun(es, ec, er / es, 3600.0 / es, modules)
