"""The runtime loop: a control model drives a cell through an interface, once per belt cycle.

Each cycle::

    observe (IM) -> state vector (PM) -> action (CM) -> guard + plan (PM) -> execute (IM)
    -> belt advances (IM)

On a continuous belt (an interface that :class:`~sbc.kernel.contracts.RunsBeltClock`
with ``belt_continuous``) the belt moves on its own clock, so the runtime never advances
it: after a plan it waits for the belt's next tick (``await_belt_tick``) and decides
there, at the instants the time-aware model (:mod:`sbc.kernel.smdp`) decides at: a task
of ``d`` robot seconds lasts ``ceil(d / cycle_s)`` ticks, a None one. The Pick&Place that
completes the module is followed directly by the ``stop`` (the model times them as one
step), and the run ends at the tick after the robot is home, so its ``sim_seconds`` are
the model's seconds for the module.

A run starts with ``interface.reset(seed)``. When the observed state is the target
(every part mounted), the process model's stop plan (robot to home) is executed and the
run ends. The loop depends only on the contracts of :mod:`sbc.kernel.contracts`, never on a
concrete layer, so any control model, process model and backend compose.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

from sbc.kernel.contracts import (
    AbstractProcessModel,
    Interface,
    MotionPlan,
    RunObserver,
    RunsBeltClock,
    Strategy,
)
from sbc.kernel.errors import (
    ConfigError,
    ControlModelError,
    ForbiddenTaskError,
    InterfaceError,
    PlanningError,
    SBCError,
)
from sbc.kernel.feed import check_seed
from sbc.kernel.mdp import UNKNOWN_PART, is_target, matches
from sbc.kernel.tasks import Task

log = logging.getLogger("sbc.kernel.runtime")

#: Cap on belt cycles when the caller gives none: far beyond any sensible assembly
#: (the module needs ~10-40 cycles), small enough to end a run that never finishes.
DEFAULT_MAX_CYCLES = 1000


@dataclass(frozen=True)
class TaskRecord:
    """One basic task sent to the interface.

    Attributes:
        cycle: Belt cycle (1-based) in which the task was sent.
        state: The state vector observed at the start of the cycle.
        action: The control model's action (0 = None, k = Pick&Place TL k; -1 for stop).
        task: The basic task.
        sim_time_s: Interface clock when the task's plan started.
    """

    cycle: int
    state: tuple[int, ...]
    action: int
    task: Task
    sim_time_s: float

    def key(self) -> tuple[int, tuple[int, ...], int, dict[str, Any]]:
        """The backend-independent part of the record (no timing), for comparisons."""
        return (self.cycle, self.state, self.action, self.task.to_dict())


#: Action code logged for the final ``stop``.
STOP_ACTION = -1


@dataclass
class RunResult:
    """Outcome of :func:`run`.

    Attributes:
        assembled: Whether the target state was observed (and the robot stopped at home).
        cycles: Belt cycles started (the final, stopping cycle included).
        sim_seconds: Interface clock at the end.
        wall_seconds: Wall time of the loop.
        realtime_factor: ``sim_seconds / wall_seconds``.
        log: Every task sent, in order.
        final_state: The last observed state vector.
        deviations: Cycles whose observed state differed from the state the process
            model expected after the previous action (a dropped part, a failed grasp).
    """

    assembled: bool
    cycles: int
    sim_seconds: float
    wall_seconds: float
    realtime_factor: float
    log: list[TaskRecord] = field(default_factory=list)
    final_state: tuple[int, ...] = ()
    deviations: list[int] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """The CLI's result mapping."""
        return {
            "assembled": self.assembled,
            "cycles": self.cycles,
            "sim_seconds": round(self.sim_seconds, 3),
            "wall_seconds": round(self.wall_seconds, 3),
            "realtime_factor": round(self.realtime_factor, 1),
        }


def run(
    control_model: Strategy,
    process_model: AbstractProcessModel,
    interface: Interface,
    *,
    seed: int,
    max_cycles: int = DEFAULT_MAX_CYCLES,
    on_cycle: Callable[[int, tuple[int, ...], int], None] | None = None,
    observers: Sequence[RunObserver] = (),
) -> RunResult:
    """Run the control model on a connected interface until the target or ``max_cycles``.

    Args:
        control_model: Chooses the action per state.
        process_model: Maps observations to states, guards and plans actions.
        interface: A connected backend (the caller owns ``connect``/``close``).
        seed: The run's seed: ``interface.reset(seed)`` starts the cell (belt feed).
        max_cycles: Maximum number of belt cycles; the run ends unassembled after them.
        on_cycle: Called as ``on_cycle(cycle, state, action)`` before each plan is sent
            (progress bars); ``action`` is ``STOP_ACTION`` for the final stop.
        observers: :class:`sbc.kernel.contracts.RunObserver` objects (viewers, recorders).

    Returns:
        The :class:`RunResult`; ``assembled`` is False if ``max_cycles`` ran out.

    Raises:
        ConfigError: for a bad ``max_cycles``.
        ForbiddenTaskError: "cycle N: ..." if the control model chose a forbidden task;
            nothing of that task was sent.
        PlanningError: "cycle N: ..." if the process model could not plan the task.
        InterfaceError: "cycle N: ..." if the backend failed; the run stops there.
        ControlModelError: if the control model has no action for an observed state.
    """
    if type(max_cycles) is not int or max_cycles < 1:
        raise ConfigError(f"max_cycles: expected a positive integer, got {max_cycles!r}")
    check_seed(seed)
    product = control_model.product
    records: list[TaskRecord] = []
    assembled = False
    state: tuple[int, ...] = ()
    expected: tuple[int, ...] | None = None
    deviations: list[int] = []
    cycle = 0
    _call(0, "reset", lambda: interface.reset(seed))
    clock = interface if isinstance(interface, RunsBeltClock) else None
    continuous = clock is not None and bool(
        _call(0, "belt_continuous", lambda: clock.belt_continuous)
    )
    decided = 0.0  # sim time of the last decision (a belt tick on a continuous belt)
    owed = False  # a tick wait deferred: the module's last Pick&Place, then its stop
    for o in observers:
        o.run_started(interface, seed)

    def send(action: int, plan: MotionPlan) -> float:
        """Execute ``plan``; returns the sim time it started at (a decision's instant)."""
        if on_cycle is not None:
            on_cycle(cycle, state, action)
        t = float(_call(cycle, "sim_time_s", lambda: interface.sim_time_s))
        for o in observers:
            o.plan_started(cycle, state, action, plan, t)
        _send(cycle, state, action, plan, interface, records, t)
        return t

    def wait_tick() -> int:
        assert clock is not None  # only called on a continuous belt
        return int(_call(cycle, "await_belt_tick", lambda: clock.await_belt_tick(decided)))

    start_wall = time.perf_counter()
    while cycle < max_cycles:
        cycle += 1
        obs = _call(cycle, "observe", interface.observe)
        state = tuple(int(x) for x in process_model.state_vector(obs))
        if owed and not is_target(product, state):
            # The completing Pick&Place did not complete: decide at the tick, as always.
            owed = False
            wait_tick()  # (its belt is expected unknown already: no shift to apply)
            obs = _call(cycle, "observe", interface.observe)
            state = tuple(int(x) for x in process_model.state_vector(obs))
        if expected is not None and not matches(state, expected):
            # Measured, not predicted: the cell did not do what the plan should have done.
            log.warning("cycle %d: observed state %s, expected %s", cycle, list(state), expected)
            deviations.append(cycle)
        joints = _call(cycle, "read_joint_state", interface.read_joint_state)
        if observers:
            now = float(_call(cycle, "sim_time_s", lambda: interface.sim_time_s))
            for o in observers:
                o.cell_observed(cycle, obs, state, joints, now)
        if is_target(product, state):
            plan = _plan(cycle, partial(process_model.plan_stop, state, joints))
            send(STOP_ACTION, plan)
            if owed:
                # The stop ends the module's last step: the run ends at the tick after it.
                wait_tick()
            assembled = True
            break
        try:
            action = int(control_model.action_for(state))
        except ControlModelError as exc:
            raise ControlModelError(f"cycle {cycle}: {exc}") from exc
        try:
            # plan_action runs the rule guard first (once), before anything of the task
            # is planned or reaches the interface.
            plan = _plan(cycle, partial(process_model.plan_action, action, state, joints))
        except ForbiddenTaskError as exc:
            log.error(
                "cycle %d: state %s: refused forbidden action %d: %s", cycle, state, action, exc
            )
            raise ForbiddenTaskError(
                f"cycle {cycle}: state {list(state)}: action {action} refused: {exc}"
            ) from exc
        decided = send(action, plan)
        expected = tuple(int(x) for x in process_model.expected_state(state, action))
        if not continuous:
            _call(cycle, "advance_belt", interface.advance_belt)
        elif is_target(product, expected):
            # The stop follows at once (see the module doc); the belt is then observed
            # between its ticks, so only the assembly is expected.
            owed = True
            expected = expected[: product.n_parts] + (UNKNOWN_PART,) * (
                len(expected) - product.n_parts
            )
        else:
            expected = _shifted(expected, product.n_parts, wait_tick() - 1)
    wall = time.perf_counter() - start_wall
    sim = float(_call(cycle, "sim_time_s", lambda: interface.sim_time_s))
    if not assembled:
        log.warning("no assembly after %d cycles (state %s)", cycle, state)
    for o in observers:
        o.run_ended(assembled, cycle, sim)
    return RunResult(
        assembled=assembled,
        cycles=cycle,
        sim_seconds=sim,
        wall_seconds=wall,
        realtime_factor=sim / wall if wall > 0 else float("inf"),
        log=records,
        final_state=state,
        deviations=deviations,
    )


def _shifted(expected: tuple[int, ...], n_parts: int, shifts: int) -> tuple[int, ...]:
    """``expected`` after ``shifts`` more belt shifts (new parts unknown)."""
    belt = expected[n_parts:]
    k = min(max(shifts, 0), len(belt))
    return expected[:n_parts] + (UNKNOWN_PART,) * k + belt[: len(belt) - k]


def _send(
    cycle: int,
    state: tuple[int, ...],
    action: int,
    plan: MotionPlan,
    interface: Interface,
    records: list[TaskRecord],
    sim_time_s: float,
) -> None:
    for task in plan.tasks:
        records.append(TaskRecord(cycle, state, action, task, sim_time_s))
        log.info("cycle %d: state %s: action %d: %s", cycle, list(state), action, task.to_dict())
    _call(cycle, "execute", lambda: interface.execute(plan))


def _plan(cycle: int, fn: Callable[[], MotionPlan]) -> MotionPlan:
    try:
        return fn()
    except PlanningError as exc:
        raise type(exc)(f"cycle {cycle}: {exc}") from exc


def _call(cycle: int, what: str, fn: Callable[[], Any]) -> Any:
    """Call an interface method; any failure becomes InterfaceError naming the cycle."""
    try:
        return fn()
    except InterfaceError as exc:
        log.error("cycle %d: interface failed in %s: %s", cycle, what, exc)
        raise type(exc)(f"cycle {cycle}: {what}: {exc}") from exc
    except SBCError:
        raise
    except Exception as exc:  # backend-specific errors (pybullet.error, OSError, ...)
        log.error("cycle %d: interface failed in %s: %r", cycle, what, exc)
        raise InterfaceError(f"cycle {cycle}: {what}: {type(exc).__name__}: {exc}") from exc
