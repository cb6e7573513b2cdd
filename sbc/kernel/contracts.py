"""Every contract between the SBC layers, and the data that crosses them.

One control cycle of :func:`sbc.kernel.runtime.run` reads, in terms of this module only::

    Interface.observe() -> CellObservation
      -> AbstractProcessModel.state_vector() -> state [a_1..a_n, tl_1..tl_c]
      -> Strategy.action_for(state) -> action (0 None, k Pick&Place TL k)
      -> AbstractProcessModel.plan_action() (the rule guard first, then the plan)
      -> MotionPlan (per task: TrajectorySegment + GripperCommand steps)
      -> Interface.execute(plan) -> Interface.advance_belt()
      -> AbstractProcessModel.expected_state() (compared with the next observation)

The contracts are named for what they are (``Strategy``, ``AbstractProcessModel``), so
they never share a name with their implementations (``control_models.ControlModel``,
``process_models.ProcessModel``).

- :class:`Strategy` (CM layer): a strategy on state vectors.
- :class:`AbstractProcessModel` (PM layer): state mapping, rule guard, task
  transformation; it
  also describes the cell and the robot to backends as plain data
  (:class:`CellSpec`, :class:`RobotSpec`), so a backend never calls into the PM.
- :class:`Interface` (IM layer): a backend that executes plans and measures the cell.
  Optional capabilities are declared by inheriting :class:`Renders` (frames for
  recordings), :class:`NotifiesSteps` (a call after every simulation step), :class:`ReportsPartPoses` (measured part poses, for accuracy) or
  :class:`ReportsCollisions` (robot contacts and the clearance kept), and tested with
  ``isinstance``.

Each abstract class's docstring is the contract; ``interfaces.check_interface`` and
``process_models.contract.check_transformer`` are the conformance checks.

The data that crosses the layers lives in :mod:`sbc.kernel.specs`, the one segment check
in :mod:`sbc.kernel.validation` and the run observer in :mod:`sbc.kernel.observer`;
every name of theirs is importable from here as well.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from sbc.kernel.contacts import ALLOWED_CONTACTS, CollisionEvent, ContactLedger
from sbc.kernel.errors import InterfaceError
from sbc.kernel.observer import RunObserver
from sbc.kernel.product import Product
from sbc.kernel.specs import (
    CAMERA_VIEWS,
    BoxSpec,
    Camera,
    CellObservation,
    CellSpec,
    CollisionReport,
    GripperCommand,
    JointState,
    MotionModel,
    MotionPlan,
    MotionReport,
    RobotSpec,
    SampledSegment,
    State,
    Step,
    TaskMotion,
    TrajectorySegment,
    is_contact_move,
)
from sbc.kernel.validation import (
    CHECK_RATE_HZ,
    LIMIT_TOL_RAD,
    MAX_SEGMENT_S,
    SEGMENT_START_TOL_RAD,
    VELOCITY_TOL,
    check_segment,
    check_segment_limits,
    check_segment_start,
)

__all__ = [
    "ALLOWED_CONTACTS",
    "AbstractProcessModel",
    "CAMERA_VIEWS",
    "CHECK_RATE_HZ",
    "LIMIT_TOL_RAD",
    "MAX_SEGMENT_S",
    "SEGMENT_START_TOL_RAD",
    "VELOCITY_TOL",
    "BoxSpec",
    "Camera",
    "CellObservation",
    "CellSpec",
    "CollisionEvent",
    "CollisionReport",
    "ContactLedger",
    "GripperCommand",
    "Interface",
    "JointState",
    "MotionModel",
    "MotionPlan",
    "MotionReport",
    "NotifiesSteps",
    "Renders",
    "ReportsCollisions",
    "ReportsPartPoses",
    "RobotSpec",
    "RunObserver",
    "RunsBeltClock",
    "SampledSegment",
    "State",
    "Strategy",
    "Step",
    "TaskMotion",
    "TrajectorySegment",
    "check_segment",
    "check_segment_limits",
    "check_segment_start",
    "is_contact_move",
]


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
                if step.motion is not None:
                    self.grip_moving(step)
                elif step.close:
                    self.close_gripper(step.part)
                else:
                    self.open_gripper()
            else:
                self.execute_segment(step)

    def grip_moving(self, command: GripperCommand) -> None:
        """Act with the gripper while the arm follows ``command.motion`` (a pick from a
        continuous belt: the gripper closes moving with the part).

        The default refuses: a backend whose belt does not move its parts while the
        robot works cannot carry out an interception, and doing the motion and then the
        grasp would grasp where the part no longer is.

        Raises:
            InterfaceError: always, unless the backend overrides it.
        """
        raise InterfaceError(
            f"interface {self.name or type(self).__name__!r}: cannot move the arm while the "
            "gripper acts (a pick from a continuous belt); its belt does not run on its own "
            'clock, so run it with an indexed belt (belt.mode = "indexed")'
        )

    def __enter__(self) -> Interface:
        try:
            self.connect()
        except BaseException:
            self.close()  # __exit__ will not run: release what connect() got
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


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


class NotifiesSteps(abc.ABC):
    """Capability of an :class:`Interface`: it simulates in steps and says when each
    ends (a recorder samples frames in simulated time with it)."""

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


class RunsBeltClock(abc.ABC):
    """Capability: the backend's belt runs on its own clock (``CellSpec.belt_mode =
    "continuous"``): it moves its parts at ``pitch / belt_cycle_s`` every instant, a new
    part from the seeded feed arrives on TL 1 at every tick (every ``belt_cycle_s``
    from ``reset``) and a part leaves at the belt's end. The runtime then never calls
    ``advance_belt``; it waits for the belt's next tick, where the time-aware model
    (:mod:`sbc.kernel.smdp`) takes its decisions."""

    @property
    @abc.abstractmethod
    def belt_continuous(self) -> bool:
        """Whether this run's belt is continuous (False: ``advance_belt`` indexes it)."""

    @abc.abstractmethod
    def await_belt_tick(self, decided_s: float) -> int:
        """Hold the robot still until the first belt tick later than ``decided_s`` (the
        tick of the last decision) and not before now (a task that ended within
        :data:`sbc.kernel.timing.TICK_TOL_S` of a tick ends at it).

        Returns:
            How many ticks passed since ``decided_s`` (the step's belt shifts).
        """


class ReportsCollisions(abc.ABC):
    """Capability of an :class:`Interface`: it measures robot contacts and clearance."""

    @abc.abstractmethod
    def collision_report(self) -> CollisionReport:
        """Contacts and clearance since the last ``reset`` (see :class:`CollisionReport`)."""


# -- the control model and the process model --------------------------------------------
@runtime_checkable
class Strategy(Protocol):
    """The contract of a control model (CM layer): a strategy over state vectors.

    (Named ``Strategy`` so as not to collide with its implementation
    ``control_models.ControlModel``.)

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


class AbstractProcessModel(abc.ABC):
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
    def plan_stop(self, state: State, joint_state: JointState) -> MotionPlan:
        """The task ``stop``: back to home from ``joint_state``, in the cell ``state``
        describes (a process model keeps no state between calls)."""

    @abc.abstractmethod
    def cell_spec(self) -> CellSpec:
        """The cell, as a backend builds it."""

    @abc.abstractmethod
    def robot_spec(self) -> RobotSpec:
        """The robot, mounted in the cell, as a backend drives it."""

    @abc.abstractmethod
    def motion_model(self) -> MotionModel:
        """Its kinematics and collision world, for backends without their own."""
