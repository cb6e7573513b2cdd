"""The process-model facade: product rules, cell layout, robot, and task planning."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from process_models import guard, state
from process_models.cell import Box, rgba4, vec3
from process_models.collision import Scene
from process_models.contract import TaskTransformer, final_configuration
from process_models.intercept import belt_motion, plan_pick_place
from process_models.layout import CellLayout, load_layout
from process_models.meter import MotionMeter
from process_models.planning import PlanningContext, scene_after
from process_models.robot import RobotModel, load_robot
from process_models.tasks import build_transformers
from sbc.kernel import contracts
from sbc.kernel.contracts import (
    BoxSpec,
    CellObservation,
    CellSpec,
    JointState,
    MotionPlan,
    MotionReport,
    RobotSpec,
    TrajectorySegment,
)
from sbc.kernel.errors import CellError, PlanningError
from sbc.kernel.product import Product
from sbc.kernel.tasks import Stop, Task, action_tasks


class ProcessModel(contracts.AbstractProcessModel):
    """Turns learned actions and basic tasks into motion plans for one robot cell.

    Every taught point (home, above and at each TL, above and at each mount pose) is
    solved by IK when the model is built, and checked against the static cell, so an
    unreachable layout fails at once with :class:`sbc.kernel.errors.UnreachablePoseError` (or
    :class:`sbc.kernel.errors.PlanningError` naming the taught point and the obstacle). Every
    planned move is then checked against the collision world of the cell in the state
    the plan starts in (:mod:`process_models.collision`) and planned around obstacles
    where the direct move collides; those checks are cached per move and per body, so
    after the first cycles planning mostly runs ruckig.

    Args:
        product: The product and its precedence rules.
        layout: The cell layout for this product and number of TLs.
        robot: The robot; it is re-mounted at the layout's robot base pose.
        speed_scale: Fraction (0, 1] of the velocity limits to plan with.
        teach: Solve and check every taught point now (False only to inspect a layout
            that may not work, as :mod:`process_models.layout_check` does: taught points
            are then solved when first used, and an unreachable one fails there).

    Attributes:
        product: The product.
        layout: The cell layout.
        robot: The robot at the layout's base pose (its ``fk`` is in the world frame).
        joint_names: The robot's arm joints, in the order of every joint vector.
        home_configuration_rad: Home configuration (the layout's override, else the robot's).
        transformers: One transformer per task kind.

    Raises:
        CellError: if the layout does not fit the product or the home configuration is bad.
        UnreachablePoseError: if a taught point of the cell is out of reach.
    """

    def __init__(
        self,
        product: Product,
        layout: CellLayout,
        robot: RobotModel,
        speed_scale: float = 1.0,
        *,
        teach: bool = True,
    ) -> None:
        if len(layout.parts) != product.n_parts:
            raise CellError(
                f"{layout.source}: layout describes {len(layout.parts)} parts, product "
                f"{product.name!r} has {product.n_parts}"
            )
        self.product = product
        self.layout = layout
        self.robot = robot.with_base_pose(layout.robot_base_pose)
        override = layout.home_rad(robot.name)
        home = np.array(override if override is not None else robot.home_rad, dtype=float)
        if home.shape != (robot.dof,) or not self.robot.within_limits(home):
            raise CellError(
                f"{layout.source}: field 'home.{robot.name}': expected {robot.dof} joint "
                f"angles within the limits, got {home.tolist()}"
            )
        home.flags.writeable = False
        self.home_configuration_rad = home
        self.joint_names: tuple[str, ...] = self.robot.joint_names
        self.context = PlanningContext(self.robot, layout, home, speed_scale)
        pre = product.prerequisite_masks
        n = product.n_parts
        self.context.detours.may_mount = {
            p: frozenset(q for q in range(1, n + 1) if q != p and not (pre[q - 1] >> (p - 1)) & 1)
            for p in range(1, n + 1)
        }
        self.transformers: dict[str, TaskTransformer] = build_transformers(self.context)
        if teach:
            self.context.taught.teach_all()
            self.context.check_taught_points()
        self._meter: MotionMeter | None = None

    @classmethod
    def create(
        cls,
        product: Product,
        tls: int,
        robot: str = "panda",
        layout_path: str | Path | None = None,
    ) -> ProcessModel:
        """Build from a robot name or TOML path and a layout file (None: the default).

        Raises:
            CellError: for a bad robot or layout file.
            UnreachablePoseError: if a taught point is out of reach.
        """
        return cls(product, load_layout(layout_path, product, tls), load_robot(robot))

    @property
    def tls(self) -> int:
        """Number of transfer locations c."""
        return self.layout.tls

    # --- what a backend builds -------------------------------------------------------

    def cell_spec(self) -> CellSpec:
        """The cell as plain data for a backend (see :class:`sbc.kernel.contracts.CellSpec`)."""
        lay = self.layout
        n = self.product.n_parts
        moving = belt_motion(lay)
        return CellSpec(
            source=str(lay.source),
            tls=lay.tls,
            table=_box(lay.table),
            belt=_box(lay.belt),
            station=_box(lay.station),
            tl_positions_m=tuple(vec3(map(float, p)) for p in lay.tl_positions_m),
            part_sizes_m=tuple(vec3(lay.part_geometry(p).size_m) for p in range(1, n + 1)),
            part_rgba=tuple(rgba4(lay.part_geometry(p).rgba) for p in range(1, n + 1)),
            mount_centers_m=tuple(vec3(lay.mount_part_center_m(p)) for p in range(1, n + 1)),
            obstacles=tuple(
                BoxSpec(
                    vec3(ob.center_xyz_m),
                    vec3(ob.size_m),
                    float(ob.rpy_rad[2]),
                    rgba4(ob.rgba),
                    float(ob.rpy_rad[0]),
                    float(ob.rpy_rad[1]),
                    ob.name,
                )
                for ob in lay.obstacles
            ),
            clearance_m=float(lay.clearance_m),
            belt_mode=str(lay.belt_mode),
            belt_cycle_s=float(lay.belt_cycle_s),
            belt_direction=vec3(float(x) for x in moving.direction) if moving else (1.0, 0.0, 0.0),
            belt_pitch_m=float(lay.belt_pitch_m),
        )

    def robot_spec(self) -> RobotSpec:
        """The robot, mounted in the cell, as plain data for a backend (its URDF with
        absolute mesh paths, written once to the cache)."""
        r = self.robot
        return RobotSpec(
            name=r.name,
            urdf_path=str(r.resolved_urdf_path()),
            joint_names=tuple(r.joint_names),
            lower_rad=tuple(map(float, r.lower_rad)),
            upper_rad=tuple(map(float, r.upper_rad)),
            max_velocity_rad_s=tuple(map(float, r.max_velocity_rad_s)),
            tcp_link=r.tcp_link,
            tcp_offset=np.asarray(r.tcp_offset, dtype=float),
            gripper_joint_names=tuple(r.gripper_joint_names),
            gripper_open_positions=tuple(r.gripper_open_positions),
            gripper_closed_positions=tuple(r.gripper_closed_positions),
            base_pose=np.asarray(r.base_pose, dtype=float),
            home_rad=tuple(map(float, self.home_configuration_rad)),
            gripper_actuation_s=float(r.gripper_actuation_s),
        )

    def motion_model(self) -> _MotionModel:
        """Forward kinematics and the collision world (its meter), for backends and
        viewers that have neither (see :class:`sbc.kernel.contracts.MotionModel`)."""
        return _MotionModel(self.robot, self.motion_meter())

    def motion_meter(self) -> MotionMeter:
        """The collision world as a measuring function for backends (one per model, so
        its cache serves every run)."""
        if self._meter is None:
            self._meter = MotionMeter(self.context.world, self.layout, self.context.taught.home_rad)
        return self._meter

    # --- state mapping -------------------------------------------------------------

    def state_vector(self, obs: CellObservation) -> tuple[int, ...]:
        """``[a_1..a_n, tl_1..tl_c]`` of an observation (see :mod:`process_models.state`)."""
        return state.state_vector(self.product, self.tls, obs)

    def expected_state(self, sv: Sequence[int], action: int) -> tuple[int, ...]:
        """State after ``action``; TL 1 holds ``sbc.kernel.mdp.UNKNOWN_PART`` (-1)."""
        return state.expected_state(self.product, self.tls, sv, action)

    # --- rule guard ----------------------------------------------------------------

    def check_action(self, action: int, state_vector: Sequence[int]) -> None:
        """Refuse a forbidden action.

        Raises:
            ForbiddenTaskError: empty TL, mounted part, precedence, or no such action.
            CellError: for a malformed state vector.
        """
        guard.check_action(self.product, self.tls, action, state_vector)

    def check_task(self, task: Task, state_vector: Sequence[int]) -> None:
        """Refuse a ``pick``/``place`` the rules forbid in ``state_vector``.

        Raises:
            ForbiddenTaskError: naming the task and the rule.
        """
        guard.check_task(self.product, self.tls, task, state_vector)

    # --- planning ------------------------------------------------------------------

    def plan_action(
        self,
        action: int,
        state_vector: Sequence[int],
        joint_state: JointState | np.ndarray | Sequence[float],
    ) -> MotionPlan:
        """One plan for a learned action: 0 = wait, k = Pick&Place of the part on TL k.

        The rule guard runs first, so a forbidden action never produces motion.

        Raises:
            ForbiddenTaskError: if the rules forbid ``action``.
        """
        self.check_action(action, state_vector)
        belt = tuple(int(v) for v in tuple(state_vector)[self.product.n_parts :])
        tasks = action_tasks(int(action), belt)
        moving = belt_motion(self.layout)
        if moving is None or action == 0:
            return self.plan_tasks(tasks, joint_state, self.scene_of(state_vector))
        # A continuous belt: the pick intercepts the moving part (process_models.intercept);
        # the decision is at a belt tick, the part then exactly on its TL.
        k = int(action)
        grip = float(self.robot.gripper_actuation_s)
        return plan_pick_place(self.context, k, belt[k - 1], self._start(joint_state),
                               self.scene_of(state_vector), grip, moving,
                               lambda q, scene: self.plan_tasks(tasks[2:], q, scene))  # fmt: skip

    def scene_of(self, state_vector: Sequence[int]) -> Scene:
        """The collision scene of a state vector: parts on the belt, mounted parts, and
        nothing held (every plan starts with an empty gripper)."""
        values = tuple(int(v) for v in state_vector)
        n = self.product.n_parts
        belt = tuple(max(0, v) for v in values[n:])  # UNKNOWN_PART (-1): nothing known
        return Scene(belt, frozenset(p for p in values[:n] if p > 0), 0)

    def plan_task(
        self,
        task: Task,
        joint_state: JointState | np.ndarray | Sequence[float],
        state_vector: Sequence[int] | None = None,
        scene: Scene | None = None,
    ) -> MotionPlan:
        """Plan one basic task from ``joint_state``.

        Args:
            task: ``Move``, ``Pick``, ``Place``, ``Wait`` or ``Stop``.
            joint_state: Current joint positions (the robot at rest).
            state_vector: If given, the rule guard checks ``task`` against it first,
                and the plan is collision-checked in the cell it describes.
            scene: Without ``state_vector``: the cell to check in (None: empty).

        Raises:
            ForbiddenTaskError: if ``state_vector`` is given and the rules forbid ``task``.
            PlanningError: for an unknown task type or a bad joint state.
        """
        if state_vector is not None:
            self.check_task(task, state_vector)
            scene = self.scene_of(state_vector)
        transformer = self.transformers.get(task.kind)
        if transformer is None or not isinstance(task, transformer.task_type):
            raise PlanningError(f"no transformer for task {task!r}")
        return transformer.transform(task, self._start(joint_state), scene)

    def plan_tasks(
        self,
        tasks: Iterable[Task],
        joint_state: JointState | np.ndarray | Sequence[float],
        scene: Scene | None = None,
    ) -> MotionPlan:
        """Plan tasks one after another (each from where the previous ends, in the cell
        the previous leaves) as one plan; ``scene`` is the cell at the start."""
        q = self._start(joint_state)
        scene = self.context.empty_scene if scene is None else scene
        plan = MotionPlan()
        for task in tasks:
            part = self.plan_task(task, q, scene=scene)
            scene = scene_after(task, scene)
            plan = plan.then(part)
            q = final_configuration(part, q)
        return plan

    def plan_stop(
        self, state_vector: Sequence[int], joint_state: JointState | np.ndarray | Sequence[float]
    ) -> MotionPlan:
        """Plan the final ``stop``: back to home, checked in the cell ``state_vector``
        describes (the parts on the belt, everything mounted)."""
        return self.plan_task(Stop(), joint_state, scene=self.scene_of(state_vector))

    def _start(self, joint_state: JointState | np.ndarray | Sequence[float]) -> np.ndarray:
        if isinstance(joint_state, JointState):
            joint_state = joint_state.positions_rad
        return self.context.start_configuration(joint_state)


def _box(box: Box) -> BoxSpec:
    return BoxSpec(vec3(box.center_xyz_m), vec3(box.size_m), float(box.yaw_rad), rgba4(box.rgba))


class _MotionModel:
    """:class:`sbc.kernel.contracts.MotionModel` of a process model: the robot's forward
    kinematics and the meter of its collision world."""

    def __init__(self, robot: RobotModel, meter: MotionMeter) -> None:
        self._robot = robot
        self._meter = meter

    def tcp_pose(self, q_rad: np.ndarray) -> np.ndarray:
        return self._robot.fk(q_rad)

    def check_motion(self, segment: TrajectorySegment, cell: CellObservation) -> MotionReport:
        return self._meter(segment, cell)
