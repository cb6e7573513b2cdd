"""Time in the cell: the belt's clock and the robot's task times, as plain data.

The paper's MDP (:mod:`sbc.kernel.mdp`) counts control cycles. A production cell is judged in
seconds per module, and there a Pick&Place from a far TL costs more than one from a near
TL, and a belt that runs on its own clock keeps moving while the robot works. This module
holds what the time-aware model (:mod:`sbc.kernel.smdp`) needs to know about time, computed once
by the process model (``process_models.timing.cell_timing``) so that no layer above has
to call into motion planning while it learns or solves:

- :class:`BeltClock`: how the belt moves. ``"indexed"`` (the paper's belt): it waits for
  the robot and indexes one TL after every task, taking ``cycle_s``; a None is one index.
  ``"continuous"``: it advances one TL every ``cycle_s`` on its own clock; decisions are
  taken when the parts stand at the TLs (at the belt's ticks), so a task of ``d`` robot
  seconds lasts ``ceil(d / cycle_s)`` belt cycles, during which as many parts arrive on
  TL 1 and as many leave after TL c.
- :class:`TaskTimes`: robot seconds of every Pick&Place (per TL and per part, that is per
  mount position) and of the final ``stop`` (per last part), gripper times included.
- :class:`CellTiming`: both together, with the duration and the belt shifts of every
  step (:meth:`CellTiming.step`) and the same as small tables for compiled code.

Where the robot starts a Pick&Place: the first of a module from home (the previous
module ended with ``stop``); a later one from above the mount pose where the robot last
placed. The state vector does not say which part that was, so a later Pick&Place of part
p is timed as the closed cycle that starts and ends above p's own mount pose; in the
default cell the real start differs from it by at most 17 ms of about 3.7 s (0.5 %).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np

from sbc.kernel.errors import CellError
from sbc.kernel.ranges import Range

#: How a belt can move (see the module doc).
BELT_MODES = ("indexed", "continuous")

#: Tolerance [s] when counting belt cycles: a task that ends within a microsecond of a
#: tick is counted as ending at it (planned durations carry rounding noise).
TICK_TOL_S = 1e-6

#: Seconds one belt cycle may take (``belt.cycle_s``): at least a millisecond, so the
#: work of a simulated hour is bounded (at most 3.6 million belt cycles), at most an hour.
CYCLE_S = Range(0.001, 3600.0, "s")

#: Most belt cycles one step may take (a task far longer than the belt cycle is a
#: layout mistake; it would also make every part pass by).
MAX_SHIFTS = 1000


def next_tick(decided_s: float, now_s: float, cycle_s: float) -> tuple[int, int]:
    """The belt ticks of a wait on a continuous belt: ``(first, tick)``, the tick the
    decision at ``decided_s`` was made at and the first tick after it not before
    ``now_s`` (the tick to decide at next; ``tick - first`` belt shifts lie between)."""
    first = math.floor((decided_s + TICK_TOL_S) / cycle_s)
    return first, max(first + 1, math.ceil((now_s - TICK_TOL_S) / cycle_s))


def belt_shifts(robot_s: float, cycle_s: float) -> int:
    """Belt cycles a task of ``robot_s`` seconds lasts on a continuous belt (at least 1):
    the robot decides again at the first tick after it is done."""
    return max(1, math.ceil(robot_s / cycle_s - TICK_TOL_S / cycle_s))


@dataclass(frozen=True)
class BeltClock:
    """How the belt moves.

    Attributes:
        mode: ``"indexed"`` (waits for the robot) or ``"continuous"`` (own clock).
        cycle_s: Seconds the belt takes to move one TL pitch.
    """

    mode: str = "indexed"
    cycle_s: float = 1.0

    def __post_init__(self) -> None:
        if self.mode not in BELT_MODES:
            raise CellError(f"belt.mode: expected one of {BELT_MODES}, got {self.mode!r}")
        CYCLE_S.check(self.cycle_s, "belt.cycle_s", CellError)

    def to_dict(self) -> dict[str, object]:
        return {"mode": self.mode, "cycle_s": float(self.cycle_s)}


def _times(values: object, shape: tuple[int, ...], where: str) -> np.ndarray:
    arr = np.array(values, dtype=float)
    if arr.shape != shape or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise CellError(f"{where}: expected {shape} non-negative finite seconds")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class TaskTimes:
    """Robot seconds of the tasks of one cell.

    Attributes:
        pick_place_s: ``(2, c, n)``: ``[0, k-1, p-1]`` a later Pick&Place of part p from
            TL k (from above p's mount pose); ``[1, k-1, p-1]`` the first of a module
            (from home).
        stop_s: ``(n,)``: the ``stop`` after mounting part p (from above its mount pose
            back to home); 0 for a part that is never the last one.
        reachable: ``(2, c, n)`` booleans like ``pick_place_s`` (None: all True):
            whether the robot can intercept part p from TL k before it leaves a
            continuous belt (:mod:`process_models.intercept`); a Pick&Place it cannot is
            not permitted in the time-aware model (its time entry is 0, never used).
    """

    pick_place_s: np.ndarray
    stop_s: np.ndarray
    reachable: np.ndarray | None = None

    def __post_init__(self) -> None:
        pp = np.asarray(self.pick_place_s, dtype=float)
        if pp.ndim != 3 or pp.shape[0] != 2:
            raise CellError(f"pick_place_s: expected shape (2, c, n), got {pp.shape}")
        object.__setattr__(self, "pick_place_s", _times(pp, pp.shape, "pick_place_s"))
        object.__setattr__(self, "stop_s", _times(self.stop_s, (pp.shape[2],), "stop_s"))
        ok = np.ones(pp.shape, dtype=bool) if self.reachable is None else self.reachable
        arr = np.array(ok)
        if arr.shape != pp.shape or arr.dtype != bool:
            raise CellError(f"reachable: expected {pp.shape} booleans")
        arr.flags.writeable = False
        object.__setattr__(self, "reachable", arr)

    @property
    def tls(self) -> int:
        return int(self.pick_place_s.shape[1])

    @property
    def n_parts(self) -> int:
        return int(self.pick_place_s.shape[2])

    @property
    def all_reachable(self) -> bool:
        """Whether every Pick&Place can be intercepted (always on an indexed belt)."""
        return bool(np.all(self.reachable))

    def to_dict(self) -> dict[str, object]:
        out: dict[str, object] = {
            "pick_place_s": self.pick_place_s.tolist(),
            "stop_s": self.stop_s.tolist(),
        }
        if not self.all_reachable:  # absent when all are (indexed files stay unchanged)
            out["reachable"] = np.asarray(self.reachable).tolist()
        return out


@dataclass(frozen=True, eq=False)
class StepTime:
    """Duration of one step of the time-aware model.

    Attributes:
        seconds: Time from this decision to the next (or to the end of the module).
        robot_s: Of which the robot works (the rest it waits for the belt).
        shifts: Belt shifts during the step: parts that arrive on TL 1 (and leave).
    """

    seconds: float
    robot_s: float
    shifts: int


@dataclass(frozen=True, eq=False)
class CellTiming:
    """The belt clock and the task times of one cell (see the module doc).

    Attributes:
        belt: How the belt moves.
        tasks: Robot seconds of the tasks.
        source: Where the figures came from (layout and robot), for messages and files.
    """

    belt: BeltClock
    tasks: TaskTimes
    source: str = ""

    @property
    def tls(self) -> int:
        return self.tasks.tls

    @property
    def n_parts(self) -> int:
        return self.tasks.n_parts

    def reachable(self, first: bool, action: int, part: int) -> bool:
        """Whether the robot can intercept ``part`` on TL ``action`` (None: always)."""
        if action == 0:
            return True
        return bool(self.tasks.reachable[1 if first else 0, action - 1, part - 1])  # type: ignore[index]

    def reachable_table(self) -> np.ndarray:
        """:meth:`reachable` as booleans ``(2, c + 1, n + 1)`` indexed ``[first, action,
        part]``; action 0 (None) True, part 0 (an empty TL) False for a Pick&Place."""
        c, n = self.tls, self.n_parts
        out = np.zeros((2, c + 1, n + 1), dtype=bool)
        out[:, 0, :] = True
        out[:, 1:, 1:] = np.asarray(self.tasks.reachable)
        return out

    def robot_seconds(self, first: bool, action: int, part: int, completes: bool) -> float:
        """Robot time of ``action`` (0 None: 0 s) on ``part``, ``stop`` included when
        the action completes the module; ``first``: the module's first Pick&Place."""
        if action == 0:
            return 0.0
        t = float(self.tasks.pick_place_s[1 if first else 0, action - 1, part - 1])
        return t + float(self.tasks.stop_s[part - 1]) if completes else t

    def step(self, first: bool, action: int, part: int, completes: bool) -> StepTime:
        """Duration and belt shifts of one step.

        Args:
            first: No part is mounted yet (the robot starts at home).
            action: 0 = None, k = Pick&Place from TL k.
            part: The part on TL k (ignored for None).
            completes: The action mounts the last part (``stop`` follows).
        """
        robot = self.robot_seconds(first, action, part, completes)
        cycle = float(self.belt.cycle_s)
        if self.belt.mode == "indexed":
            # The belt waits for the task, then indexes once.
            return StepTime(robot + cycle, robot, 1)
        if action == 0:
            return StepTime(cycle, 0.0, 1)
        shifts = belt_shifts(robot, cycle)
        if shifts > MAX_SHIFTS:
            raise CellError(
                f"{self.source or 'cell timing'}: a Pick&Place of {robot:.3f} s lasts "
                f"{shifts} belt cycles of {cycle} s (at most {MAX_SHIFTS}); is belt.cycle_s right?"
            )
        return StepTime(shifts * cycle, robot, shifts)

    def tables(self) -> tuple[np.ndarray, np.ndarray]:
        """Every step's duration and shifts as arrays for compiled code.

        Returns:
            ``(seconds, shifts)``, each of shape ``(2, 2, c + 1, n + 1)`` indexed
            ``[first, completes, action, part]``; action 0 (None) ignores the part and
            ``completes``; part 0 (an empty TL) holds the None entry (never used: a
            Pick&Place of an empty TL is forbidden).
        """
        c, n = self.tls, self.n_parts
        seconds = np.zeros((2, 2, c + 1, n + 1))
        shifts = np.ones((2, 2, c + 1, n + 1), dtype=np.int64)
        for f in (0, 1):
            for d in (0, 1):
                for a in range(c + 1):
                    for p in range(n + 1):
                        st = self.step(bool(f), a if p else 0, p, bool(d))
                        seconds[f, d, a, p] = st.seconds
                        shifts[f, d, a, p] = st.shifts
        return seconds, shifts

    @cached_property
    def one_tl_per_step(self) -> bool:
        """Whether every step moves the belt exactly one TL (an indexed belt, or a
        continuous one no Pick&Place of which outlasts a belt cycle)."""
        return bool(self.tables()[1].max() == 1)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (recorded with a time-objective control model)."""
        return {"source": self.source, "belt": self.belt.to_dict(), **self.tasks.to_dict()}

    @staticmethod
    def from_dict(data: object, where: str = "timing") -> CellTiming:
        """Rebuild from :meth:`to_dict`'s form.

        Raises:
            CellError: naming ``where`` for anything malformed.
        """
        if not isinstance(data, dict) or not isinstance(data.get("belt"), dict):
            raise CellError(f"{where}: expected an object with 'belt', 'pick_place_s', 'stop_s'")
        try:
            belt = BeltClock(**data["belt"])
            ok = data.get("reachable")
            tasks = TaskTimes(
                np.array(data["pick_place_s"], dtype=float),
                data["stop_s"],
                None if ok is None else np.array(ok),
            )
        except (TypeError, ValueError, KeyError) as exc:
            raise CellError(f"{where}: malformed timing ({exc})") from None
        except CellError as exc:
            raise CellError(f"{where}: {exc}") from None
        return CellTiming(belt, tasks, str(data.get("source", "")))


def uniform_timing(n_parts: int, tls: int, pick_place_s: float, cycle_s: float = 1.0,
                   mode: str = "indexed", stop_s: float = 0.0) -> CellTiming:  # fmt: skip
    """A timing where every Pick&Place takes the same time (tests and examples)."""
    pp = np.full((2, tls, n_parts), float(pick_place_s))
    return CellTiming(BeltClock(mode, cycle_s), TaskTimes(pp, np.full(n_parts, float(stop_s))))


class RobotClock(Protocol):
    """Robot seconds of the tasks a line runs (the line's robot; see ``line_models``).

    :class:`TableClock` reads them from a :class:`CellTiming` (what the time-aware model
    assumes); ``process_models.timing.PlannedClock`` plans every task from where the
    robot really is.
    """

    def reset(self) -> None:
        """The robot is at home (a new line, or after a module's ``stop``)."""
        ...

    def pick_place_s(self, state: Sequence[int], action: int) -> float:
        """Robot seconds of the permitted Pick&Place ``action`` in ``state``."""
        ...

    def stop_s(self, part: int) -> float:
        """Robot seconds of the ``stop`` after mounting the last part ``part``."""
        ...


class TableClock:
    """A :class:`RobotClock` that reads a :class:`CellTiming`'s tables (exactly the
    durations the time-aware model uses).

    Args:
        timing: The cell timing.
    """

    def __init__(self, timing: CellTiming) -> None:
        self.timing = timing

    def reset(self) -> None:
        """Nothing to do: table durations do not depend on where the robot is."""

    def pick_place_s(self, state: Sequence[int], action: int) -> float:
        n = self.timing.n_parts
        first = not any(int(v) for v in state[:n])
        part = int(state[n + action - 1])
        return float(self.timing.tasks.pick_place_s[1 if first else 0, action - 1, part - 1])

    def stop_s(self, part: int) -> float:
        return float(self.timing.tasks.stop_s[part - 1])
