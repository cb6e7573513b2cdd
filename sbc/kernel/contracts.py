"""Every contract between the SBC layers, and the data that crosses them.

One control cycle of :func:`sbc.kernel.runtime.run` reads, in terms of this module only::

    Interface.observe() -> CellObservation
      -> ProcessModel.state_vector() -> state [a_1..a_n, tl_1..tl_c]
      -> ControlModel.action_for(state) -> action (0 None, k Pick&Place TL k)
      -> ProcessModel.check_action() (the rule guard) -> ProcessModel.plan_action()
      -> MotionPlan (TrajectorySegment + GripperCommand steps)
      -> Interface.execute(plan) -> Interface.advance_belt()
      -> ProcessModel.expected_state() (compared with the next observation)

- :class:`ControlModel` (CM layer): a strategy on state vectors.
- :class:`ProcessModel` (PM layer): state mapping, rule guard, task transformation; it
  also describes the cell and the robot to backends as plain data
  (:class:`CellSpec`, :class:`RobotSpec`), so a backend never calls into the PM.
- :class:`Interface` (IM layer): a backend that executes plans and measures the cell.
  Optional capabilities are declared by inheriting :class:`Renders` (frames for
  recordings), :class:`ReportsPartPoses` (measured part poses, for accuracy) or
  :class:`ReportsCollisions` (robot contacts and the clearance kept), and tested with
  ``isinstance``.

Each abstract class's docstring is the contract; ``interfaces.check_interface`` and
``process_models.contract.check_transformer`` are the conformance checks.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from sbc.kernel.errors import InterfaceError, SegmentError
from sbc.kernel.product import Product
from sbc.kernel.tasks import Task

State = tuple[int, ...]

#: A segment must start within this distance [rad] of the measured joint state.
SEGMENT_START_TOL_RAD = 0.05
#: Longest segment any backend follows [s]. No rest-to-rest move of a cell robot takes
#: this long; the bound keeps a typo (``Times = [0, 1e9]``) from occupying a robot for ever.
MAX_SEGMENT_S = 600.0
#: Positions may pass a joint limit by this much [rad]: round-off of IK and ruckig, never
#: a motion anybody could see.
LIMIT_TOL_RAD = 1e-6
#: Velocities may exceed their limit by this fraction (round-off, as above).
VELOCITY_TOL = 1e-6
#: Rate [Hz] at which :func:`check_segment_limits` samples a segment that is not a
#: :class:`SampledSegment` (whose samples are checked one by one); end points always.
CHECK_RATE_HZ = 20.0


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


def check_segment_start(
    segment: TrajectorySegment, joint_names: Sequence[str], q_now: Sequence[float]
) -> None:
    """The check every backend makes before following a segment: same joints, and a
    start within :data:`SEGMENT_START_TOL_RAD` of the joint state ``q_now``.

    Raises:
        InterfaceError: naming what does not fit.
    """
    if tuple(segment.joint_names) != tuple(joint_names):
        raise InterfaceError(
            f"segment joints {tuple(segment.joint_names)} do not match the robot's "
            f"{tuple(joint_names)}"
        )
    q0, _, _ = segment.sample(0.0)
    err = float(np.max(np.abs(np.asarray(q0, dtype=float) - np.asarray(q_now, dtype=float))))
    if not err <= SEGMENT_START_TOL_RAD:
        raise InterfaceError(
            f"segment starts {err:.3f} rad away from the measured joint state "
            f"(limit {SEGMENT_START_TOL_RAD} rad)"
        )


def check_segment_limits(segment: TrajectorySegment, robot: RobotSpec) -> None:
    """Check ``segment`` against the robot alone (no joint state): its joints, a duration
    in ``[0, MAX_SEGMENT_S]``, every position within ``[lower_rad, upper_rad]`` and every
    velocity within ``max_velocity_rad_s``.

    A :class:`SampledSegment` is checked at every sample, and between samples through the
    velocity its linear interpolation implies (``dq / dt``), so nothing it can produce
    escapes the check; any other segment at :data:`CHECK_RATE_HZ` plus its end points.

    Raises:
        SegmentError: naming the joint, the sample time, the value and the limit.
    """
    names = tuple(robot.joint_names)
    if tuple(segment.joint_names) != names:
        raise SegmentError(
            f"segment joints {tuple(segment.joint_names)} do not match the robot's {names}",
            "joint_names",
        )
    duration = float(segment.duration_s)
    if not 0.0 <= duration <= MAX_SEGMENT_S:
        raise SegmentError(
            f"segment lasts {duration:.6g} s; expected 0..{MAX_SEGMENT_S:g} s", "times"
        )
    if isinstance(segment, SampledSegment):
        times = np.asarray(segment.times_s, dtype=float)
        q = np.asarray(segment.positions_rad, dtype=float)
        dq = np.asarray(segment.velocities_rad_s, dtype=float)
    else:
        n = max(2, int(np.ceil(duration * CHECK_RATE_HZ)) + 1)
        times = np.linspace(0.0, duration, n)
        samples = [segment.sample(float(t)) for t in times]
        q = np.array([np.asarray(s[0], dtype=float) for s in samples])
        dq = np.array([np.asarray(s[1], dtype=float) for s in samples])
    j = len(names)
    if q.shape != (len(times), j) or dq.shape != (len(times), j):
        raise SegmentError(
            f"segment samples have shape {q.shape}, expected ({len(times)}, {j})", "positions"
        )
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
        raise SegmentError(
            "segment positions and velocities must be finite",
            "positions" if not np.all(np.isfinite(q)) else "velocities",
        )
    lower = np.asarray(robot.lower_rad, dtype=float) - LIMIT_TOL_RAD
    upper = np.asarray(robot.upper_rad, dtype=float) + LIMIT_TOL_RAD
    vmax = np.asarray(robot.max_velocity_rad_s, dtype=float) * (1.0 + VELOCITY_TOL)

    below, above = q < lower, q > upper
    if below.any() or above.any():
        i, k = (int(x) for x in np.argwhere(below | above)[0])
        raise SegmentError(
            f"segment position of joint {names[k]} at t={times[i]:.4g} s is {q[i, k]:.6g} "
            f"rad, outside its limits [{robot.lower_rad[k]:.6g}, {robot.upper_rad[k]:.6g}] rad",
            "positions",
        )
    fast = np.abs(dq) > vmax
    if len(times) >= 2:
        # The velocity the interpolation between two samples implies.
        implied = np.abs(np.diff(q, axis=0)) / np.diff(times)[:, None]
        too_fast = implied > vmax
    else:
        implied, too_fast = np.zeros((0, j)), np.zeros((0, j), dtype=bool)
    if fast.any():
        i, k = (int(x) for x in np.argwhere(fast)[0])
        raise SegmentError(
            f"segment velocity of joint {names[k]} at t={times[i]:.4g} s is {dq[i, k]:.6g} "
            f"rad/s, beyond its limit {robot.max_velocity_rad_s[k]:.6g} rad/s",
            "velocities",
        )
    if too_fast.any():
        i, k = (int(x) for x in np.argwhere(too_fast)[0])
        raise SegmentError(
            f"segment moves joint {names[k]} by {q[i + 1, k] - q[i, k]:.6g} rad between "
            f"t={times[i]:.4g} s and t={times[i + 1]:.4g} s ({implied[i, k]:.6g} rad/s), beyond "
            f"its velocity limit {robot.max_velocity_rad_s[k]:.6g} rad/s",
            "positions",
        )


def check_segment(segment: TrajectorySegment, robot: RobotSpec, q_now: Sequence[float]) -> None:
    """The one check every backend (and a controller serving one) makes before following
    a segment: :func:`check_segment_limits` against ``robot``, then
    :func:`check_segment_start` against the measured joint state ``q_now``.

    Raises:
        SegmentError: if the segment does not fit the robot (joints, duration, position
            or velocity limits) -- whatever the robot's state.
        InterfaceError: if it does not start at ``q_now``.
    """
    check_segment_limits(segment, robot)
    check_segment_start(segment, robot.joint_names, q_now)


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
        station: The assembly station (parts are not simulated against it).
        tl_positions_m: Per TL, the point on the belt surface under a part's centre.
        part_sizes_m: Per part 1..n (index p - 1), the full box size.
        part_rgba: Per part, its colour.
        mount_centers_m: Per part, its box centre when mounted at the station.
        obstacles: Further static boxes of the cell.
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
        tcp_pose: Forward kinematics: arm joint positions [rad] -> 4x4 world TCP pose
            (a backend without its own physics uses it to know where the gripper is).
        check_motion: The process model's collision world as a function: a segment and
            the cell's contents while it runs -> :class:`MotionReport` (a backend
            without its own geometry measures contacts and clearance with it; None if
            the process model has no collision world).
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
    tcp_pose: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    check_motion: Callable[[TrajectorySegment, CellObservation], MotionReport] | None = field(
        default=None, repr=False
    )


@dataclass(frozen=True)
class MotionReport:
    """What a segment does in the collision world (:attr:`RobotSpec.check_motion`).

    Attributes:
        contacts: Body pairs ``(a, b)`` that touch during the segment, other than the
            contacts a grasp or place move is for.
        min_clearance_m: Smallest distance of the robot and its held part from every
            other body over a transit move (``inf`` for grasp and place moves, which are
            held to no clearance).
    """

    contacts: tuple[tuple[str, str], ...] = ()
    min_clearance_m: float = float("inf")


# -- the interface model ----------------------------------------------------------------
class Interface(abc.ABC):
    """The contract of a robot-cell backend (the IM layer).

    A backend is constructed with the product, a :class:`CellSpec`, a :class:`RobotSpec`
    and its own options, and owns the cell's physical (or simulated) state: robot,
    gripper, belt with its seeded :class:`sbc.kernel.feed.PartFeed`, assembly station, clock.
    Every method may raise :class:`sbc.kernel.errors.InterfaceError` (or its subclass
    ``ConnectionLostError``); none returns a partial result.

    Lifecycle: ``connect()`` -> ``reset(seed)`` -> any number of calls (and further
    resets) -> ``close()``. The cell methods before the first ``reset`` raise
    ``InterfaceError``. ``close()`` is idempotent. Instances are context managers.
    """

    #: Name under which the backend is registered (``--interface NAME``).
    name: str = ""

    @abc.abstractmethod
    def connect(self) -> None:
        """Open the backend (a simulator, a connection to a controller)."""

    @abc.abstractmethod
    def reset(self, seed: int) -> None:
        """Start a run: robot at home, gripper open, empty assembly station, clock at
        zero, and the belt fed by ``sbc.kernel.feed.PartFeed(n, c, seed)`` (its initial
        allocation on the TLs). The only place a backend is seeded."""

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


#: The camera views every :class:`Renders` backend offers by name.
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


class Renders(abc.ABC):
    """Capability of an :class:`Interface`: images of the cell (for recordings)."""

    @abc.abstractmethod
    def render_rgb(self, width: int, height: int, view: str | Camera = "cell") -> np.ndarray:
        """An RGB image ``(height, width, 3)`` uint8 from the camera ``view``: a name of
        :data:`CAMERA_VIEWS` (``"cell"``: belt, robot and station; ``"station"``: the
        assembly; ``"belt"``: the TLs; ``"work"``: belt and station close, the parts
        large; ``"top"``: from above) or a :class:`Camera`.

        Raises:
            ConfigError: for an unknown view name.
        """

    @abc.abstractmethod
    def add_step_listener(self, fn: Callable[[float], None]) -> None:
        """Call ``fn(sim_time_s)`` after every simulation step."""

    @abc.abstractmethod
    def remove_step_listener(self, fn: Callable[[float], None]) -> None:
        """Undo :meth:`add_step_listener` (no error if ``fn`` is not registered)."""


class ReportsPartPoses(abc.ABC):
    """Capability of an :class:`Interface`: measured part poses (for accuracy reports)."""

    @abc.abstractmethod
    def part_poses(self) -> dict[int, np.ndarray]:
        """Part number -> measured 4x4 world pose of every part placed at the station."""

    @abc.abstractmethod
    def loose_parts(self) -> list[tuple[int, np.ndarray]]:
        """Parts neither on a TL, nor held, nor at the station (dropped), with poses."""


@dataclass(frozen=True)
class CollisionReport:
    """Robot contacts and clearance measured since the last ``reset``.

    Attributes:
        collisions: Contacts of the robot or its held part with anything, other than
            the grasp contacts (gripper and the part it takes or leaves, that part and
            its support, during grasp and place moves and gripper commands), and the
            robot's base standing on the table. Each contact counts once, when it starts.
        pairs: The body pairs of the first few of them.
        min_clearance_m: Smallest distance of the robot and its held part from every
            other body measured during transit moves (``inf`` if none was measured).
    """

    collisions: int = 0
    pairs: tuple[tuple[str, str], ...] = ()
    min_clearance_m: float = float("inf")


class ReportsCollisions(abc.ABC):
    """Capability of an :class:`Interface`: it measures robot contacts and clearance."""

    @abc.abstractmethod
    def collision_report(self) -> CollisionReport:
        """Contacts and clearance since the last ``reset`` (see :class:`CollisionReport`)."""


class RunObserver:
    """Watches a run without taking part: viewers, recorders, progress bars.

    :func:`sbc.kernel.runtime.run` calls, in this order: :meth:`run_started` once, then per
    belt cycle :meth:`cell_observed` (the measured cell at the start of the cycle) and,
    unless the run stops there, :meth:`plan_started` just before the plan is sent; then
    :meth:`run_ended`. Every method is a no-op unless overridden. An observer must not
    command the interface (it may read it: render, measure); an exception it raises
    ends the run like any other failure.
    """

    def run_started(self, interface: Interface, seed: int) -> None:
        """The cell has been reset with ``seed``."""

    def cell_observed(
        self, cycle: int, obs: CellObservation, state: State, joints: JointState, sim_time_s: float
    ) -> None:
        """Cycle ``cycle`` (1-based) starts with this measured cell."""

    def plan_started(
        self, cycle: int, state: State, action: int, plan: MotionPlan, sim_time_s: float
    ) -> None:
        """``plan`` (for ``action``; -1 is the final stop) is about to be executed."""

    def run_ended(self, assembled: bool, cycles: int, sim_time_s: float) -> None:
        """The run is over (the module assembled, or the cycles ran out)."""


# -- the control model and the process model --------------------------------------------
@runtime_checkable
class ControlModel(Protocol):
    """The contract of a control model (CM layer): a strategy over state vectors.

    ``control_models.ControlModel`` (a learned strategy read from a file) and
    ``control_models.baseline.GreedyStrategy`` implement it.
    """

    product: Product
    tls: int

    def action_for(self, state: State) -> int:
        """The action (0 = None, k = Pick&Place of TL k) for a non-target state.

        Raises:
            sbc.kernel.errors.ControlModelError: if the strategy has no action for ``state``.
        """
        ...


class ProcessModel(abc.ABC):
    """The contract of a process model (PM layer) as the runtime uses it.

    It maps observations to state vectors and back, guards actions with the product's
    rules, and turns actions into :class:`MotionPlan` objects for its robot; every plan
    starts at the joint state it is given and ends at rest. It also tells backends what
    to build: :meth:`cell_spec` and :meth:`robot_spec`.

    Collision guarantee of every plan (in the cell the state vector describes, the parts
    it moves included): on transit moves the robot and the part it holds keep at least
    ``cell_spec().clearance_m`` from every other body and from each other's links; on
    grasp and place moves (:func:`is_contact_move`) nothing touches except the gripper
    and the part it takes or leaves, and that part and what it lies on. The guarantee
    holds for the continuous motion, not only at samples; where the direct move would
    collide, the plan goes around, and where no way is found, ``plan_action`` raises
    ``PlanningError`` naming the task and the colliding bodies.
    """

    product: Product

    @property
    @abc.abstractmethod
    def tls(self) -> int:
        """Transfer locations c."""

    @abc.abstractmethod
    def state_vector(self, obs: CellObservation) -> State:
        """Map an observation to ``[a_1..a_n, tl_1..tl_c]``.

        Raises:
            sbc.kernel.errors.CellError: for an observation that does not fit the cell.
        """

    @abc.abstractmethod
    def check_action(self, action: int, state: State) -> None:
        """The rule guard: return if ``action`` is permitted in ``state``.

        Raises:
            sbc.kernel.errors.ForbiddenTaskError: naming the violated rule.
        """

    @abc.abstractmethod
    def expected_state(self, state: State, action: int) -> State:
        """The state after a permitted ``action`` and the belt advance; the unknown new
        part on TL 1 is ``sbc.kernel.mdp.UNKNOWN_PART`` (negative: matches any part)."""

    @abc.abstractmethod
    def plan_action(self, action: int, state: State, joint_state: JointState) -> MotionPlan:
        """The motion of ``action`` from ``joint_state`` (guarded first).

        Raises:
            sbc.kernel.errors.ForbiddenTaskError: if the rules forbid ``action``.
            sbc.kernel.errors.PlanningError: if no collision-free motion can be planned (one
                line naming the task and the colliding bodies).
        """

    @abc.abstractmethod
    def plan_stop(self, joint_state: JointState) -> MotionPlan:
        """The task ``stop``: back to home."""

    @abc.abstractmethod
    def cell_spec(self) -> CellSpec:
        """The cell, as a backend builds it."""

    @abc.abstractmethod
    def robot_spec(self) -> RobotSpec:
        """The robot, mounted in the cell, as a backend drives it."""
