"""The discrete-event model of the line on SimPy: upstream, buffer, belt, robot, station.

Processes (one SimPy process each):

- **upstream** (time arrivals only): makes part after part (Poisson: exponential gaps;
  a trace: the trace's gaps) and delivers each into the
  :class:`~line_models.buffer.UpstreamBuffer`. A full buffer blocks it (blocking after
  service): it holds the finished part, makes nothing meanwhile, and starts the next
  part once the held one is in. With ``on_full = "lose"`` a part that finds the buffer
  full is lost (counted) and production goes on. Per-cycle arrivals (the paper's feed,
  a part mix) have no process: the upstream section delivers one draw at every belt
  advance.
- **belt**: at every advance the part on TL c leaves the cell (passed by: removal of
  unused parts), TL k takes TL k-1's part and TL 1 the buffer's first part (empty when
  the buffer is). An indexed belt advances once after every robot task, taking one belt
  cycle (it waits for the robot); a continuous belt advances every belt cycle on its own
  clock.
- **robot**: decides at every decision epoch (indexed: after each advance; continuous:
  at the belt's ticks) from the state vector ``[a_1..a_n, tl_1..tl_c]``. A Pick&Place
  takes its part off its TL at once, lasts the robot time of its
  :class:`~sbc.kernel.timing.RobotClock`, mounts the part at its end and, after the last part,
  removes the finished module and runs the ``stop``; on a continuous belt the next
  decision is at the first tick after the robot is done (``sbc.kernel.timing.belt_shifts``).
  None waits one belt cycle.

With the paper's feed, empty buffer and table durations this is exactly the time-aware
model of :mod:`sbc.kernel.smdp`, run module after module (the belt carried over), so its long
run converges to ``learning.time_exact.long_run`` (a test checks it).

Random draws: ``numpy.random.SeedSequence(seed)`` spawns the streams of the arrivals
(part draws; production gaps), of the initial belt, of the initial buffer and of the
robot's random durations (``durations = "exponential"``), so the draws do not depend on
the strategy (common random numbers: two strategies run with one seed see the same
parts in the same belt cycles, or the same parts after the same production gaps; under
blocking, when a part arrives depends on when the line took the one before).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
import simpy
from numpy.typing import NDArray

from line_models.buffer import UpstreamBuffer
from line_models.config import Arrivals, LineConfig, LineError
from sbc.kernel.feed import check_seed
from sbc.kernel.mdp import State, forbidden_reason
from sbc.kernel.product import Product
from sbc.kernel.timing import CellTiming, RobotClock, TableClock, belt_shifts

#: Draws taken from a stream at once (the order of draws is the same as one by one).
_CHUNK = 4096


@dataclass(frozen=True)
class TaskRecord:
    """One robot task of the run (the Gantt strip).

    Attributes:
        start_s: When it started.
        end_s: When it ended.
        kind: ``"pick_place"`` or ``"stop"``.
        tl: The TL of a Pick&Place (0 for the stop).
        part: The part.
    """

    start_s: float
    end_s: float
    kind: str
    tl: int
    part: int


@dataclass(frozen=True)
class LineStep:
    """What one decision led to (the external, step-by-step use of the line).

    Attributes:
        seconds: Time from this decision to the next.
        robot_s: Robot time within it.
        shifts: Belt advances within it.
        completed: The step mounted the module's last part.
        state: The state at the next decision (a new module's when ``completed``).
    """

    seconds: float
    robot_s: float
    shifts: int
    completed: bool
    state: State


class _Stream:
    """A generator's draws taken in chunks (same values and order as one at a time)."""

    def __init__(self, draw: Callable[[int], np.ndarray]) -> None:
        self._draw = draw
        self._buf = np.zeros(0)
        self._i = 0

    def next(self) -> float:
        if self._i >= len(self._buf):
            self._buf = self._draw(_CHUNK)
            self._i = 0
        self._i += 1
        return self._buf[self._i - 1]


@dataclass
class Counters:
    """What happened on the line (plain counts and sums; see :class:`~line_models.report`)."""

    decisions: int = 0
    waits: int = 0
    advances: int = 0
    tl1_empty: int = 0
    mounted: int = 0
    passed_by: int = 0
    robot_busy_s: float = 0.0
    completions_s: list[float] = field(default_factory=list)
    arrivals_by_part: list[int] = field(default_factory=list)
    passed_by_part: list[int] = field(default_factory=list)
    lost: int = 0
    lost_by_part: list[int] = field(default_factory=list)


class ExponentialClock:
    """A robot whose task times vary: each is exponential with the mean another clock
    gives (``durations = "exponential"``; the M/M/1/K validation of the line uses it).

    Args:
        mean: The clock whose durations are the means.
        rng: The line's robot stream.
    """

    def __init__(self, mean: RobotClock, rng: np.random.Generator) -> None:
        self.mean, self.rng = mean, rng

    def reset(self) -> None:
        self.mean.reset()

    def pick_place_s(self, state: Sequence[int], action: int) -> float:
        return float(self.rng.exponential(self.mean.pick_place_s(state, action)))

    def stop_s(self, part: int) -> float:
        m = self.mean.stop_s(part)
        return float(self.rng.exponential(m)) if m > 0 else 0.0


class Line:
    """One line: a product's cell with ``tls`` TLs fed by an upstream section.

    Use :meth:`run` with a strategy, or drive it decision by decision with
    :meth:`begin` and :meth:`act` (the Gymnasium adapter does).

    Args:
        product: The product.
        tls: Transfer locations c.
        timing: The cell's belt clock (and, for ``durations = "table"``, task times).
        config: The line file.
        seed: The one seed of the run.
        clock: The robot's clock; default the timing's tables (:class:`TableClock`).
        record: Keep the tasks and the buffer level over time (for plots).

    Raises:
        LineError: for a timing of another cell.
    """

    def __init__(
        self,
        product: Product,
        tls: int,
        timing: CellTiming,
        config: LineConfig,
        seed: int,
        clock: RobotClock | None = None,
        record: bool = False,
    ) -> None:
        if timing.tls != tls or timing.n_parts != product.n_parts:
            raise LineError(f"timing {timing.source!r} is for another cell than c = {tls}")
        self.product, self.c, self.n = product, tls, product.n_parts
        self.timing, self.config = timing, config
        self.seed = check_seed(seed)
        self.clock: RobotClock = clock if clock is not None else TableClock(timing)
        self.clock.reset()
        self.env = simpy.Environment()
        self.record = record
        self.tasks: list[TaskRecord] = []
        self.arrival_times: list[float] = []
        self.count = Counters(
            arrivals_by_part=[0] * (self.n + 1),
            passed_by_part=[0] * (self.n + 1),
            lost_by_part=[0] * (self.n + 1),
        )
        self.buffer = UpstreamBuffer(self.env, config.buffer_capacity, record)
        arrivals, belt0, buffer0, robot0 = np.random.SeedSequence(self.seed).spawn(4)
        if clock is None and config.durations == "exponential":
            self.clock = ExponentialClock(TableClock(timing), np.random.default_rng(robot0))
            self.clock.reset()
        self._setup_arrivals(config.arrivals, arrivals)
        self.mask = 0
        self.belt = [0] * tls
        if config.arrivals.per_cycle:
            rng = np.random.default_rng(belt0)
            self.belt = [int(x) for x in rng.choice(self.n + 1, size=tls, p=self._p_cycle)]
        if config.buffer_initial:
            rng = np.random.default_rng(buffer0)
            probs = np.array(config.arrivals.probabilities(self.n))
            weights: NDArray[np.float64] | None = probs
            if config.arrivals.per_cycle:  # parts only: drop the gap and renormalise
                weights = probs[1:] / probs[1:].sum() if probs[1:].sum() > 0 else None
            parts = rng.choice(np.arange(1, self.n + 1), size=config.buffer_initial, p=weights)
            self.buffer.fill([int(p) for p in parts])
            for p in parts:
                self.count.arrivals_by_part[int(p)] += 1
        self.ticks = 0
        self._waiters: dict[int, simpy.Event] = {}
        self._policy: Callable[[State], int] | None = None
        self._asked: simpy.Event | None = None
        self._answer: simpy.Event | None = None
        self.forbidden: str | None = None
        if not config.arrivals.per_cycle:
            self.env.process(self._upstream())
        if timing.belt.mode == "continuous":
            self.env.process(self._belt_clock())
        self.env.process(self._robot())

    # -- arrivals ---------------------------------------------------------------------
    def _setup_arrivals(self, arr: Arrivals, ss: np.random.SeedSequence) -> None:
        parts_ss, times_ss = ss.spawn(2)
        parts_rng, times_rng = np.random.default_rng(parts_ss), np.random.default_rng(times_ss)
        probs = arr.probabilities(self.n)
        if arr.per_cycle:
            self._p_cycle = np.array(probs)
            if arr.process == "uniform":
                self._cycle = _Stream(lambda k: parts_rng.integers(0, self.n + 1, size=k))
            else:
                self._cycle = _Stream(lambda k: parts_rng.choice(self.n + 1, size=k, p=probs))
        elif arr.process == "poisson":
            self._types = _Stream(
                lambda k: parts_rng.choice(np.arange(1, self.n + 1), size=k, p=probs)
            )
            scale = 1.0 / arr.rate_per_s
            self._gaps = _Stream(lambda k: times_rng.exponential(scale, size=k))

    def _production(self) -> Iterator[tuple[float, int]]:
        """``(seconds the upstream section takes to make it, part)`` for every part: the
        gaps of a trace, or exponential gaps (Poisson production)."""
        arr = self.config.arrivals
        if arr.process == "trace":
            last = 0.0
            for t, part in arr.trace:
                yield t - last, part
                last = t
            return
        while True:
            yield float(self._gaps.next()), int(self._types.next())

    def _upstream(self):  # noqa: ANN202  (a SimPy process)
        """Blocking after service: a finished part waits until the buffer takes it, and
        the next part is made only then (production pauses while blocked). With
        ``on_full = "lose"`` a part that finds the buffer full is lost instead."""
        lose = self.config.on_full == "lose"
        for gap, part in self._production():
            if gap > 0:
                yield self.env.timeout(gap)
            if lose and not self.buffer.has_room():
                self.count.lost += 1
                self.count.lost_by_part[part] += 1
                continue
            yield self.buffer.put(part)  # waits while the buffer is full
            self.count.arrivals_by_part[part] += 1
            if self.record:
                self.arrival_times.append(self.env.now)

    # -- the belt ---------------------------------------------------------------------
    def _advance(self) -> None:
        """One belt advance (see the module doc)."""
        leaving = self.belt[-1]
        if leaving:
            self.count.passed_by += 1
            self.count.passed_by_part[leaving] += 1
        if self.config.arrivals.per_cycle:
            part = int(self._cycle.next())
            if part:
                self.count.arrivals_by_part[part] += 1
            new = self.buffer.pass_on(part)
        else:
            new = self.buffer.take()
        if not new:
            self.count.tl1_empty += 1
        self.belt = [new, *self.belt[:-1]]
        self.count.advances += 1
        self.ticks += 1
        ev = self._waiters.pop(self.ticks, None)
        if ev is not None:
            ev.succeed()

    def _belt_clock(self):  # noqa: ANN202  (a SimPy process: the continuous belt)
        cycle = float(self.timing.belt.cycle_s)
        while True:
            yield self.env.timeout(cycle)
            self._advance()

    def _tick(self, k: int) -> simpy.Event:
        """An event that fires at the belt's ``k``-th advance (at once if it has been:
        a task that ends exactly on a tick may be processed after the tick's advance)."""
        if self.ticks >= k:
            return self.env.timeout(0)
        ev = self._waiters.get(k)
        if ev is None:
            ev = self._waiters[k] = self.env.event()
        return ev

    # -- the robot --------------------------------------------------------------------
    @property
    def state(self) -> State:
        """The state vector now."""
        head = tuple(p + 1 if self.mask >> p & 1 else 0 for p in range(self.n))
        return head + tuple(self.belt)

    def permitted(self, action: int) -> bool:
        """Whether ``action`` is permitted now (rules 1-6; the fast check of the state
        the robot decides in)."""
        if action == 0:
            return True
        if not 0 < action <= self.c:
            return False
        part = self.belt[action - 1]
        if not (part > 0 and self.product.can_mount(part, self.mask)):
            return False
        # On a continuous belt the robot must also reach the part before it leaves.
        return self.timing.reachable(self.mask == 0, action, part)

    def _decide(self, state: State):  # noqa: ANN202  (a generator: yields while asked)
        if self._policy is not None:
            return int(self._policy(state))
        self._answer = self.env.event()
        assert self._asked is not None  # begin() or act() set it before the robot asks
        self._asked.succeed(state)
        action = yield self._answer
        return int(action)

    def _robot(self):  # noqa: ANN202  (a SimPy process)
        env, cycle = self.env, float(self.timing.belt.cycle_s)
        indexed = self.timing.belt.mode == "indexed"
        full = self.product.full_mask
        while True:
            state = self.state
            action = yield from self._decide(state)
            self.count.decisions += 1
            if not self.permitted(action):
                reason = forbidden_reason(self.product, self.c, state, action)
                self.forbidden = f"action {action} in {list(state)}: {reason}"
                return
            tick0 = self.ticks
            if action == 0:
                self.count.waits += 1
                if indexed:
                    yield env.timeout(cycle)
                    self._advance()
                else:
                    yield self._tick(tick0 + 1)
                continue
            part = self.belt[action - 1]
            self.belt[action - 1] = 0  # off the belt: the robot has it
            start = env.now
            robot = self.clock.pick_place_s(state, action)
            yield env.timeout(robot)
            self.mask |= 1 << (part - 1)
            self.count.mounted += 1
            if self.record:
                self.tasks.append(TaskRecord(start, env.now, "pick_place", action, part))
            if self.mask == full:
                self.count.completions_s.append(env.now)  # the module leaves the station
                self.mask = 0
                stop = self.clock.stop_s(part)
                start = env.now
                yield env.timeout(stop)
                robot += stop
                if self.record:
                    self.tasks.append(TaskRecord(start, env.now, "stop", 0, part))
            self.count.robot_busy_s += robot
            if indexed:
                yield env.timeout(cycle)
                self._advance()
            else:
                yield self._tick(tick0 + belt_shifts(robot, cycle))

    # -- running ----------------------------------------------------------------------
    def run(self, policy: Callable[[State], int], hours: float) -> None:
        """Run the line under ``policy`` for ``hours`` simulated hours.

        Raises:
            LineError: if the policy picks a forbidden action.
        """
        self._policy = policy
        self.env.run(until=float(hours) * 3600.0)
        if self.forbidden is not None:
            raise LineError(f"the strategy picked a forbidden {self.forbidden}")

    def begin(self) -> State:
        """Run to the first decision (the external use); returns its state."""
        self._asked = self.env.event()
        self.env.run(until=self._asked)
        return self._pending_state()

    def _pending_state(self) -> State:
        """The state of the pending decision: what the robot's last ask carried."""
        assert self._asked is not None
        return cast(State, self._asked.value)

    def act(self, action: int) -> LineStep:
        """Carry out a permitted ``action`` at the pending decision and run to the next.

        Raises:
            LineError: for a forbidden action (the caller checks first) or no decision.
        """
        if self._answer is None or self._answer.triggered:
            raise LineError("act(): no decision is pending; call begin() first")
        if not self.permitted(int(action)):
            reason = forbidden_reason(self.product, self.c, self._pending_state(), int(action))
            raise LineError(f"act(): action {action} is forbidden ({reason})")
        t0, busy0, adv0 = self.env.now, self.count.robot_busy_s, self.count.advances
        done0 = len(self.count.completions_s)
        self._asked = self.env.event()
        self._answer.succeed(int(action))
        self.env.run(until=self._asked)
        return LineStep(
            self.env.now - t0,
            self.count.robot_busy_s - busy0,
            self.count.advances - adv0,
            len(self.count.completions_s) > done0,
            self._pending_state(),
        )
