"""The plain data that crosses the SBC layers: motion plans and their segments, what an
interface observes, and what a process model tells a backend about the cell and the
robot (:class:`CellSpec`, :class:`RobotSpec`).

Everything here is data (frozen dataclasses and one protocol); the contracts that
produce and consume it are in :mod:`sbc.kernel.contracts`, the segment checks in
:mod:`sbc.kernel.validation`. ``from sbc.kernel.contracts import X`` works for every
name defined here.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Protocol, runtime_checkable

import numpy as np

from sbc.kernel.contacts import CollisionEvent
from sbc.kernel.tasks import Task

State = tuple[int, ...]


@dataclass(frozen=True)
class JointState:
    """Positions and velocities of the robot's actuated joints (order of ``joint_names``)."""

    positions_rad: tuple[float, ...]
    velocities_rad_s: tuple[float, ...]


@runtime_checkable
class TrajectorySegment(Protocol):
    """A timed joint trajectory that starts and ends at rest.

    Implementations: the process model's ruckig segments and :class:`SampledSegment`.
    A segment may carry ``contact_move = True`` (see :func:`is_contact_move`).
    """

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints it moves, in the order of its vectors."""
        ...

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
    # Keyword-only: subclasses (the OPC UA server's) add positional fields after these.
    contact_move: bool = field(default=False, kw_only=True)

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
        return SampledSegment(
            tuple(segment.joint_names),
            times,
            np.array(qs),
            np.array(dqs),
            contact_move=is_contact_move(segment),
        )


def is_contact_move(segment: TrajectorySegment) -> bool:
    """Whether ``segment`` is a grasp or place move (its ``contact_move`` attribute).

    The process model marks the vertical moves into and out of a grasp or a place: on
    them the gripper may touch the part it takes or leaves and that part may touch what
    it lies on, and the clearance of the layout does not apply (the fingers pass the belt
    and the stack within millimetres). Every other move is a transit move: no contact,
    and at least the clearance from every body.
    """
    return bool(getattr(segment, "contact_move", False))


@dataclass(frozen=True)
class GripperCommand:
    """Open or close the gripper.

    Attributes:
        close: True to grasp, False to release.
        part: The part being grasped or released (0 if none).
        motion: What the arm follows while the gripper acts (None: it holds still). A
            pick on a continuous belt closes the gripper while the arm moves with the
            part (:mod:`process_models.intercept`); the motion lasts the gripper's
            actuation time and starts where the previous segment ended, moving.
    """

    close: bool
    part: int = 0
    motion: TrajectorySegment | None = None


#: One step of a plan: a trajectory segment or a gripper event.
Step = TrajectorySegment | GripperCommand


@dataclass(frozen=True)
class TaskMotion:
    """One basic task and the steps that carry it out.

    Attributes:
        task: The basic task (``move``, ``pick``, ``place``, ``wait``, ``stop``).
        steps: Its segments and gripper events, in execution order (none for ``wait``).
    """

    task: Task
    steps: tuple[Step, ...] = ()


@dataclass(frozen=True)
class MotionPlan:
    """What one task (or one expanded Pick&Place) becomes: per basic task, its steps.

    Attributes:
        motions: One :class:`TaskMotion` per basic task, in execution order.
    """

    motions: tuple[TaskMotion, ...] = ()

    @classmethod
    def of(cls, task: Task, steps: Iterable[Step] = ()) -> MotionPlan:
        """The plan of one basic task."""
        return cls((TaskMotion(task, tuple(steps)),))

    def then(self, other: MotionPlan) -> MotionPlan:
        """This plan followed by ``other``."""
        return MotionPlan(self.motions + other.motions)

    # Cached: a plan is frozen, and the runtime, the backends and the observers read these
    # several times per cycle.
    @cached_property
    def tasks(self) -> tuple[Task, ...]:
        """The basic tasks this plan carries out."""
        return tuple(m.task for m in self.motions)

    @cached_property
    def steps(self) -> tuple[Step, ...]:
        """Every step, in execution order (what a backend executes)."""
        return tuple(s for m in self.motions for s in m.steps)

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


# -- what a backend is told about the cell and the robot (plain data) -------------------
@dataclass(frozen=True)
class BoxSpec:
    """A box of the scene: centre [m], full size [m], orientation, colour.

    The orientation is roll-pitch-yaw ``(roll_rad, pitch_rad, yaw_rad)``, R = Rz Ry Rx.
    """

    center_xyz_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    yaw_rad: float = 0.0
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    name: str = ""

    @property
    def rpy_rad(self) -> tuple[float, float, float]:
        """``(roll, pitch, yaw)``."""
        return (self.roll_rad, self.pitch_rad, self.yaw_rad)


@dataclass(frozen=True)
class CellSpec:
    """The cell a backend builds: static boxes, the belt's TLs, the parts.

    Attributes:
        source: Where the description came from (for messages).
        tls: Transfer locations c.
        table: The table (robot, belt and station stand on it).
        belt: The belt.
        station: The assembly station.
        tl_positions_m: Per TL, the point on the belt surface under a part's centre.
        part_sizes_m: Per part 1..n (index p - 1), the full box size.
        part_rgba: Per part, its colour.
        mount_centers_m: Per part, its box centre when mounted at the station.
        obstacles: Further static boxes of the cell.
        clearance_m: Distance transit moves keep from every body.
        belt_mode: ``"indexed"`` (the belt waits for the robot and indexes once per
            cycle) or ``"continuous"`` (it moves its parts at ``pitch / belt_cycle_s``
            on its own clock, ticking one TL every ``belt_cycle_s``: see
            :class:`sbc.kernel.timing.BeltClock`).
        belt_cycle_s: Seconds the belt takes for one TL pitch (continuous belt).
        belt_direction: Unit vector of the belt's travel (TL 1 -> TL c).
        belt_pitch_m: Distance between neighbouring TLs.
    """

    source: str
    tls: int
    table: BoxSpec
    belt: BoxSpec
    station: BoxSpec
    tl_positions_m: tuple[tuple[float, float, float], ...]
    part_sizes_m: tuple[tuple[float, float, float], ...]
    part_rgba: tuple[tuple[float, float, float, float], ...]
    mount_centers_m: tuple[tuple[float, float, float], ...]
    obstacles: tuple[BoxSpec, ...] = ()
    clearance_m: float = 0.0
    belt_mode: str = "indexed"
    belt_cycle_s: float = 1.0
    belt_direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    belt_pitch_m: float = 0.1

    @property
    def belt_continuous(self) -> bool:
        """Whether the belt moves its parts while the robot works."""
        return self.belt_mode == "continuous"

    @property
    def n_parts(self) -> int:
        return len(self.part_sizes_m)

    def tl_part_center_m(self, tl: int, part: int) -> tuple[float, float, float]:
        """Centre of ``part`` (1..n) lying on TL ``tl`` (1..c)."""
        x, y, z = self.tl_positions_m[tl - 1]
        return (x, y, z + self.part_sizes_m[part - 1][2] / 2)


@dataclass(frozen=True, eq=False)
class RobotSpec:
    """The robot a backend drives, mounted in the cell.

    Attributes:
        name: Robot name (``panda``, ``ur5``, ...).
        urdf_path: A URDF with absolute mesh paths (what a simulator loads).
        joint_names: Actuated arm joints, in the order of every joint vector.
        lower_rad: Lower position limits.
        upper_rad: Upper position limits.
        max_velocity_rad_s: Velocity limits.
        tcp_link: URDF link of the tool centre point.
        tcp_offset: 4x4 transform from ``tcp_link`` to the TCP.
        gripper_joint_names: Finger joints (empty for a rigid gripper).
        gripper_open_positions: Finger positions when open.
        gripper_closed_positions: Finger positions when fully closed.
        base_pose: 4x4 world pose of the URDF root link.
        home_rad: Where the robot starts and ends.
        gripper_actuation_s: Seconds one close or open takes in the process model's
            plans and task times (0: not modelled); a backend running a continuous
            belt lets its gripper events last this, so its clock stays on the plan's.

    Plain data only: what computes (forward kinematics, the collision world) is the
    process model's :class:`MotionModel`, handed to a backend next to this.
    """

    name: str
    urdf_path: str
    joint_names: tuple[str, ...]
    lower_rad: tuple[float, ...]
    upper_rad: tuple[float, ...]
    max_velocity_rad_s: tuple[float, ...]
    tcp_link: str
    tcp_offset: np.ndarray
    gripper_joint_names: tuple[str, ...]
    gripper_open_positions: tuple[float, ...]
    gripper_closed_positions: tuple[float, ...]
    base_pose: np.ndarray
    home_rad: tuple[float, ...]
    gripper_actuation_s: float = 0.0


@runtime_checkable
class MotionModel(Protocol):
    """The process model's geometry of the robot in its cell, for backends and viewers
    that have none of their own (``AbstractProcessModel.motion_model()``; passed
    explicitly, next to the plain-data :class:`RobotSpec`)."""

    def tcp_pose(self, q_rad: np.ndarray) -> np.ndarray:
        """Forward kinematics: arm joint positions [rad] -> the 4x4 world TCP pose."""
        ...

    def check_motion(self, segment: TrajectorySegment, cell: CellObservation) -> MotionReport:
        """The collision world as a measuring instrument: what ``segment`` touches and
        the clearance it keeps, with the cell's contents ``cell`` while it runs."""
        ...


@dataclass(frozen=True)
class MotionReport:
    """What a segment does in the collision world (:meth:`MotionModel.check_motion`).

    Attributes:
        contacts: Body pairs ``(a, b)`` that touch during the segment, other than the
            contacts the rules of :data:`sbc.kernel.contacts.ALLOWED_CONTACTS` allow.
        min_clearance_m: Smallest distance of the robot and its held part over the move
            from every body no rule allows it to touch (``inf``: nothing in range).
        depths_m: Per pair of ``contacts``, its deepest penetration [m].
        at_start: The pairs of ``contacts`` that touch at the segment's first sample.
        at_end: ... at its last sample (a contact continuing into the next move).
    """

    contacts: tuple[tuple[str, str], ...] = ()
    min_clearance_m: float = float("inf")
    depths_m: tuple[float, ...] = ()
    at_start: frozenset[tuple[str, str]] = frozenset()
    at_end: frozenset[tuple[str, str]] = frozenset()


#: The camera views every :class:`~sbc.kernel.contracts.Renders` backend offers by name.
CAMERA_VIEWS = ("cell", "station", "belt", "work", "top")


@dataclass(frozen=True)
class Camera:
    """An explicit camera: where it is, what it looks at, its vertical field of view.

    Attributes:
        eye_m: Camera position in the world [m].
        target_m: The point it looks at [m] (world z is up in the picture).
        fov_deg: Vertical field of view [degrees].
    """

    eye_m: tuple[float, float, float]
    target_m: tuple[float, float, float]
    fov_deg: float = 50.0


@dataclass(frozen=True)
class CollisionReport:
    """Robot contacts and clearance measured since the last ``reset``.

    Attributes:
        collisions: Contacts of the robot or its held part with anything that no rule
            of :data:`sbc.kernel.contacts.ALLOWED_CONTACTS` allows; each contact counts
            once (one :class:`~sbc.kernel.contacts.CollisionEvent`), not once per step.
        pairs: The body pairs of the first few of them.
        min_clearance_m: Smallest distance of the robot and its held part from every
            other body measured during transit moves (``inf`` if none was measured).
        events: Every collision: its pair, depth and cycle.
        min_contact_clearance_m: Smallest distance measured during grasp and place
            moves from every body the move's rules do not allow (``inf``: none).
    """

    collisions: int = 0
    pairs: tuple[tuple[str, str], ...] = ()
    min_clearance_m: float = float("inf")
    events: tuple[CollisionEvent, ...] = ()
    min_contact_clearance_m: float = float("inf")
