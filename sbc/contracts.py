"""Data that crosses layer boundaries, and the interface-model contract.

The process model produces :class:`MotionPlan` objects (timed joint trajectory segments
and gripper commands); an :class:`Interface` executes them and reports the cell as a
:class:`CellObservation`. Neither side knows the other's implementation: a PyBullet
simulation, a kinematic dry run and a real controller all sit behind :class:`Interface`.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from sbc.tasks import Task


@dataclass(frozen=True)
class JointState:
    """Positions and velocities of the robot's actuated joints (order of ``joint_names``)."""

    positions_rad: tuple[float, ...]
    velocities_rad_s: tuple[float, ...]


@runtime_checkable
class TrajectorySegment(Protocol):
    """A timed joint trajectory that starts and ends at rest.

    Implementations: the process model's ruckig segments and :class:`SampledSegment`.
    """

    joint_names: tuple[str, ...]

    @property
    def duration_s(self) -> float:
        """Duration in seconds."""
        ...

    def sample(self, time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions [rad], velocities [rad/s], accelerations [rad/s^2] at ``time_s``.

        Times outside ``[0, duration_s]`` are clamped.
        """
        ...


@dataclass(frozen=True)
class SampledSegment:
    """A trajectory segment given as samples; linear interpolation in between.

    Used to carry a segment across a process boundary (e.g. OPC UA) at a chosen rate.
    """

    joint_names: tuple[str, ...]
    times_s: np.ndarray
    positions_rad: np.ndarray
    velocities_rad_s: np.ndarray

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])

    def sample(self, time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = min(max(time_s, 0.0), self.duration_s)
        q = np.array([np.interp(t, self.times_s, col) for col in self.positions_rad.T])
        dq = np.array([np.interp(t, self.times_s, col) for col in self.velocities_rad_s.T])
        return q, dq, np.zeros_like(q)

    @staticmethod
    def from_segment(segment: TrajectorySegment, rate_hz: float) -> SampledSegment:
        """Sample any segment at ``rate_hz`` (always including both end points)."""
        n = max(2, int(np.ceil(segment.duration_s * rate_hz)) + 1)
        times = np.linspace(0.0, segment.duration_s, n)
        qs, dqs = [], []
        for t in times:
            q, dq, _ = segment.sample(float(t))
            qs.append(q)
            dqs.append(dq)
        return SampledSegment(tuple(segment.joint_names), times, np.array(qs), np.array(dqs))


@dataclass(frozen=True)
class GripperCommand:
    """Open or close the gripper.

    Attributes:
        close: True to grasp, False to release.
        part: The part being grasped or released (0 if none).
    """

    close: bool
    part: int = 0


@dataclass(frozen=True)
class MotionPlan:
    """What one task (or one expanded Pick&Place) becomes: segments and gripper events.

    Attributes:
        tasks: The basic tasks this plan carries out.
        steps: In execution order.
    """

    tasks: tuple[Task, ...]
    steps: tuple[TrajectorySegment | GripperCommand, ...] = field(default=())

    @property
    def duration_s(self) -> float:
        """Robot time of all segments (gripper events take no time here)."""
        return float(sum(s.duration_s for s in self.steps if not isinstance(s, GripperCommand)))


@dataclass(frozen=True)
class CellObservation:
    """What an interface reports about the cell.

    Attributes:
        tl_parts: Part number on each transfer location 1..c (0 = empty).
        mounted_parts: Part numbers mounted at the assembly station, ascending.
        held_part: The part in the gripper (0 = none).
    """

    tl_parts: tuple[int, ...]
    mounted_parts: tuple[int, ...]
    held_part: int = 0


class Interface(abc.ABC):
    """The contract of a robot-cell backend (the IM layer).

    A backend is constructed with the product, the cell layout, the robot model and a
    seed, and owns the cell's physical (or simulated) state: robot, gripper, belt with
    its seeded :class:`sbc.feed.PartFeed`, assembly station, clock. Every method may raise
    :class:`sbc.errors.InterfaceError` (or its subclass ``ConnectionLostError``); none
    returns a partial result.

    Lifecycle: ``connect()`` -> any number of calls -> ``close()``. ``close()`` is
    idempotent. Instances are context managers.
    """

    #: Name under which the backend is registered (``--interface NAME``).
    name: str = ""

    @abc.abstractmethod
    def connect(self) -> None:
        """Open the backend and build the cell: robot at home, gripper open, belt at its
        initial seeded state, empty assembly station, clock at zero."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release every resource. Safe to call twice or before ``connect``."""

    @property
    @abc.abstractmethod
    def joint_names(self) -> tuple[str, ...]:
        """Names of the actuated arm joints, in the order of every joint vector."""

    @abc.abstractmethod
    def read_joint_state(self) -> JointState:
        """The robot's measured joint positions [rad] and velocities [rad/s]."""

    @abc.abstractmethod
    def execute_segment(self, segment: TrajectorySegment) -> None:
        """Follow ``segment`` (which starts at the current joint state) until its end.

        Blocks until the segment has been executed; advances the clock by its duration
        (plus any settling the backend needs).
        """

    @abc.abstractmethod
    def close_gripper(self, part: int) -> None:
        """Close the gripper on ``part``, which lies under the tool centre point."""

    @abc.abstractmethod
    def open_gripper(self) -> None:
        """Open the gripper, releasing whatever it holds where it is."""

    @abc.abstractmethod
    def observe(self) -> CellObservation:
        """The cell as the backend measures it (not as the commands would predict)."""

    @abc.abstractmethod
    def advance_belt(self) -> None:
        """Advance the belt one cycle: the part on TL c leaves, TL k takes TL k-1's part,
        and a new part from the seeded feed (possibly none) arrives on TL 1."""

    @property
    @abc.abstractmethod
    def sim_time_s(self) -> float:
        """The cell clock in seconds since ``connect`` (simulated or wall time)."""

    def execute(self, plan: MotionPlan) -> None:
        """Execute every step of ``plan`` in order."""
        for step in plan.steps:
            if isinstance(step, GripperCommand):
                if step.close:
                    self.close_gripper(step.part)
                else:
                    self.open_gripper()
            else:
                self.execute_segment(step)

    def __enter__(self) -> Interface:
        try:
            self.connect()
        except BaseException:
            self.close()  # __exit__ will not run: release what connect() got
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
