"""The time-aware cell model: the cell MDP of :mod:`sbc.kernel.mdp` with durations (a semi-MDP).

Same states, actions, rules and target as :mod:`sbc.kernel.mdp`; what changes is time
(:mod:`sbc.kernel.timing`). Every step has a duration in seconds, and on a continuous belt a
step moves the belt by as many TLs as the step lasts belt cycles: after a Pick&Place of
``s`` shifts, ``s`` new parts (each uniform in 0..n) have arrived on TL 1 and the parts of
TLs ``c - s + 1 .. c`` have left. On an indexed belt every step shifts once, so the
transitions are the paper's and only the objective changes.

Dense view (:func:`timed_transitions`): after ``s`` shifts the new belt is
``[new_s .. new_1, tl_1 .. tl_{c-s}]``; with belt index ``tl_1 + (n+1) tl_2 + ...`` the
new parts fill the ``L = min(s, c)`` lowest digits, so the ``(n+1)^L`` equally likely
successors are one contiguous block of the dense state array: dense states
``block * (n+1)^L .. (block + 1) * (n+1)^L - 1``. One block sum per level serves every
state that leads into the block (the method of :mod:`learning.exact`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sbc.kernel.errors import CellError
from sbc.kernel.feed import shift_belt
from sbc.kernel.mdp import (
    COMPLETES,
    FORBIDDEN,
    MISSING,
    NORMAL,
    TARGET,
    CellModel,
    State,
    StateSpace,
    reachable,
    transitions,
)
from sbc.kernel.timing import CellTiming, StepTime


@dataclass(frozen=True)
class TimedStep:
    """Outcome of one step of the time-aware model.

    Attributes:
        state: The next state (unchanged after a forbidden action).
        completed: The action completed the module.
        forbidden: The action broke a rule (the episode aborts; no time passes).
        time: Duration, robot time and belt shifts of the step (None if forbidden).
    """

    state: State
    completed: bool
    forbidden: bool
    time: StepTime | None

    @property
    def terminated(self) -> bool:
        return self.completed or self.forbidden


class TimedCellModel(CellModel):
    """The cell MDP with step durations, one state vector at a time (the reference the
    dense view and the compiled kernel are tested against).

    Args:
        timing: Belt clock and task times; its TLs and parts must match.
    """

    def __init__(self, product, tls: int, timing: CellTiming) -> None:  # noqa: ANN001
        super().__init__(product, tls)
        if timing.tls != self.tls or timing.n_parts != self.n_parts:
            raise CellError(
                f"timing {timing.source!r}: made for c = {timing.tls} TLs and "
                f"{timing.n_parts} parts, not c = {self.tls} and {self.n_parts}"
            )
        self.timing = timing

    def forbidden_reason(self, state: Sequence[int], action: int) -> str | None:
        """Rules 1-6, and on a continuous belt whether the robot can intercept the part
        before it leaves the belt (:attr:`sbc.kernel.timing.TaskTimes.reachable`)."""
        reason = super().forbidden_reason(state, action)
        if reason is not None or action == 0:
            return reason
        part = int(state[self.n_parts + action - 1])
        if not self.timing.reachable(self.mask_of(state) == 0, action, part):
            return (
                f"action {action}: part {part} on TL {action} leaves the belt before the "
                "robot can grasp it"
            )
        return None

    def step_time(self, state: Sequence[int], action: int) -> StepTime:
        """Duration and shifts of a permitted ``action`` in ``state``."""
        n = self.n_parts
        mask = self.mask_of(state)
        part = int(state[n + action - 1]) if action > 0 else 0
        completes = action > 0 and (mask | 1 << (part - 1)) == self.product.full_mask
        return self.timing.step(mask == 0, action, part, completes)

    def shifts(self, state: Sequence[int], action: int) -> int:
        """New parts a permitted ``action`` lets arrive (belt shifts)."""
        return self.step_time(state, action).shifts

    def timed_step(self, state: Sequence[int], action: int, new_parts: Sequence[int]) -> TimedStep:
        """Apply ``action``; ``new_parts`` arrive on TL 1 in this order (first arrival
        first, so it ends furthest along the belt), one per shift.

        Raises:
            CellError: if ``len(new_parts)`` is not the step's number of shifts.
        """
        if self.forbidden_reason(state, action) is not None:
            return TimedStep(tuple(int(v) for v in state), False, True, None)
        t = self.step_time(state, action)
        if len(new_parts) != t.shifts:
            raise CellError(f"expected {t.shifts} new parts for this step, got {len(new_parts)}")
        n = self.n_parts
        sv = [int(v) for v in state]
        if action > 0:
            part = sv[n + action - 1]
            sv[part - 1] = part
            sv[n + action - 1] = 0
        belt = tuple(sv[n:])
        for p in new_parts:
            belt = shift_belt(belt, int(p))
        nxt = tuple(sv[:n]) + belt
        return TimedStep(nxt, self.is_target(nxt), False, t)


@dataclass(frozen=True, eq=False)
class TimedTransitions:
    """Where a strategy leads from every dense state, and how long each step lasts.

    Attributes:
        kind: As :func:`sbc.kernel.mdp.transitions` (NORMAL, COMPLETES, FORBIDDEN, MISSING,
            TARGET).
        level: NORMAL and COMPLETES states: ``L``, the successors are ``(n+1)^L``
            states (-1 / 0 elsewhere).
        block: Their successors are ``block * (n+1)^L .. + (n+1)^L - 1`` (for COMPLETES
            states of the complete assembly: the belt the next module starts with).
        seconds: Duration of the state's step (NORMAL and COMPLETES), else 0.
        robot_s: Robot time within it.
    """

    kind: np.ndarray
    level: np.ndarray
    block: np.ndarray
    seconds: np.ndarray
    robot_s: np.ndarray


def timed_transitions(
    space: StateSpace, actions: np.ndarray, timing: CellTiming
) -> TimedTransitions:
    """The time-aware successors of a strategy (see the module doc).

    Args:
        space: The state space.
        actions: The strategy's action in every dense state; -1 where it has none.
        timing: Belt clock and task times of the cell.
    """
    kind, _ = transitions(space, actions)  # the rules' kinds, then the belt's reach
    c, m, belts = space.tls, space.n_parts + 1, space.belts
    act = np.asarray(actions, dtype=np.int64).ravel()
    idx = np.arange(space.size, dtype=np.int64)
    i = idx // belts
    tl = space.digits(idx)
    pick = act > 0
    a0 = np.clip(act - 1, 0, c - 1)
    part = np.where(pick, tl[idx, a0], 0)
    first = (space.masks[i] == 0).astype(np.int64)
    aa = np.where(pick, act, 0)
    lost = pick & ~timing.reachable_table()[first, aa, part]
    kind = np.where(lost & ((kind == NORMAL) | (kind == COMPLETES)), FORBIDDEN, kind)
    j = np.where(pick & (part > 0), space.up[i, np.maximum(part - 1, 0)], i)
    seconds_t, shifts_t = timing.tables()
    robot_t = np.zeros_like(seconds_t)
    for f in (0, 1):
        for d in (0, 1):
            for a in range(1, c + 1):
                for p in range(1, space.n_parts + 1):
                    robot_t[f, d, a, p] = timing.robot_seconds(bool(f), a, p, bool(d))
    done = (kind == COMPLETES).astype(np.int64)
    seconds = seconds_t[first, done, aa, part]
    robot = robot_t[first, done, aa, part]
    shifts = shifts_t[first, done, aa, part]
    level = np.minimum(shifts, c)
    tl[idx[pick], a0[pick]] = 0  # the picked TL is empty before the belt moves
    # digits that stay on the belt: tl_1 .. tl_{c-L} become the high digits
    kept = np.zeros(space.size, dtype=np.int64)
    for k in range(c - 1, -1, -1):
        kept = np.where(k < c - level, kept * m + tl[:, k], kept)
    keep = (kind == NORMAL) | (kind == COMPLETES)
    # A completing step leads into the complete assembly's states: the belt the next
    # module starts with (learning.time_exact's long-run figures follow it).
    block = np.where(keep, np.maximum(j, 0) * m ** (c - level) + kept, -1)
    return TimedTransitions(
        kind,
        np.where(keep, level, 0).astype(np.int64),
        block.astype(np.int64),
        np.where(keep, seconds, 0.0),
        np.where(keep, robot, 0.0),
    )


def reachable_timed(space: StateSpace, tt: TimedTransitions) -> np.ndarray:
    """Which dense states a strategy can meet from any start state on the time-aware
    model (successor blocks of every level; boolean array)."""
    normal = tt.kind == NORMAL
    if not (tt.level[normal] > 1).any():
        return reachable(space, tt.kind, np.where(normal, tt.block, -1))
    m = space.n_parts + 1
    seen = np.zeros(space.size, dtype=bool)
    frontier = np.arange(space.belts, dtype=np.int64)  # empty assembly, any belt
    seen[frontier] = True
    while frontier.size:
        f = frontier[tt.kind[frontier] == NORMAL]
        parts = [np.zeros(0, dtype=np.int64)]
        for level in np.unique(tt.level[f]):
            blocks = np.unique(tt.block[f[tt.level[f] == level]])
            width = m ** int(level)
            parts.append((blocks[:, None] * width + np.arange(width)).ravel())
        nxt = np.unique(np.concatenate(parts))
        nxt = nxt[~seen[nxt]]
        seen[nxt] = True
        frontier = nxt
    return seen


__all__ = [
    "COMPLETES",
    "FORBIDDEN",
    "MISSING",
    "NORMAL",
    "TARGET",
    "TimedCellModel",
    "TimedStep",
    "TimedTransitions",
    "reachable_timed",
    "timed_transitions",
]
