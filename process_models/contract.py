"""The task-transformer contract and its conformance check.

A transformer turns one basic task (:mod:`sbc.kernel.tasks`) and the robot's joint
configuration into a :class:`sbc.kernel.contracts.MotionPlan`. The docstrings of
:class:`TaskTransformer` are the contract; :func:`check_transformer` verifies an
implementation against it, in the style of gymnasium's ``env_checker``.
"""

from __future__ import annotations

import abc
from typing import ClassVar, NoReturn

import numpy as np

from process_models.collision import Scene
from process_models.meter import MotionMeter
from process_models.planning import PlanningContext, scene_after, scene_before
from process_models.timing import plan_end
from sbc.kernel.contracts import (
    CellObservation,
    GripperCommand,
    MotionPlan,
    TrajectorySegment,
    is_contact_move,
)
from sbc.kernel.errors import PlanningError
from sbc.kernel.tasks import Pick, Place, Task


class TransformerContractError(PlanningError):
    """A task transformer violates its contract (raised by :func:`check_transformer`)."""


class TaskTransformer(abc.ABC):
    """Turns tasks of one type into motion plans.

    Contract of every implementation:

    - ``task_type`` is the :class:`sbc.kernel.tasks.Task` subclass it handles;
      :meth:`transform` raises :class:`sbc.kernel.errors.PlanningError` for any other task.
    - It does not check product rules (the process model's rule guard does that first)
      and does not touch the cell: it only computes.
    - It is deterministic and keeps no state: the same task, start configuration and
      scene give the same plan.
    - Its plan is collision-free in the cell ``scene`` describes (as
      :func:`process_models.planning.scene_before` adjusts it for the task): transit
      moves keep the layout's clearance from every body, grasp and place moves
      (segments marked ``contact_move``) touch nothing but the part being grasped or
      released and what it lies on; a plan it cannot make so raises ``PlanningError``.

    Args:
        context: Robot, layout, taught points and trajectory generator.
    """

    task_type: ClassVar[type[Task]]

    def __init__(self, context: PlanningContext) -> None:
        self.context = context

    @abc.abstractmethod
    def transform(
        self, task: Task, start_rad: np.ndarray, scene: Scene | None = None
    ) -> MotionPlan:
        """Plan ``task`` from the configuration ``start_rad`` (the robot at rest) in the
        cell ``scene`` (parts on the belt, mounted, held; None: an empty cell).

        Returns:
            A plan whose ``tasks`` is ``(task,)`` and whose steps are trajectory segments
            and gripper commands in execution order. The first segment starts at
            ``start_rad``, each further segment where the previous one ended; every
            segment starts and ends at rest and stays within the robot's position,
            velocity, acceleration and jerk limits. Moves of zero length are omitted.

        Raises:
            PlanningError: for a task of another type.
            CellError: for a TL, part or target the cell does not have.
            UnreachablePoseError: if a pose the task needs is out of reach.
            TrajectoryError: if trajectory generation fails.
        """

    def wrong_task(self, task: Task) -> PlanningError:
        """The error to raise for a task this transformer does not handle."""
        return PlanningError(
            f"{type(self).__name__} transforms {self.task_type.kind!r} tasks, got {task!r}"
        )


def final_configuration(plan: MotionPlan, start_rad: np.ndarray) -> np.ndarray:
    """Where the robot is after ``plan`` (``start_rad`` if it has no motion):
    :func:`process_models.timing.plan_end`, which follows a gripper command's motion."""
    return plan_end(plan, start_rad)


def check_transformer(
    transformer: TaskTransformer,
    task: Task,
    start_rad: np.ndarray,
    samples_per_segment: int = 40,
    rel_tol: float = 1e-6,
    scene: Scene | None = None,
) -> MotionPlan:
    """Check ``transformer`` against the contract on ``task``; return its plan.

    The collision clause is measured independently of the planner's checks: every
    segment is sampled in time (:class:`process_models.meter.MotionMeter`) in the
    scene it runs in, which changes at the plan's gripper commands.

    Raises:
        TransformerContractError: naming the first violated clause.
    """

    def fail(msg: str) -> NoReturn:
        raise TransformerContractError(f"{type(transformer).__name__}: {msg}")

    if not isinstance(transformer, TaskTransformer):
        fail("is not a TaskTransformer")
    tt = getattr(type(transformer), "task_type", None)
    if not (isinstance(tt, type) and issubclass(tt, Task)):
        fail("task_type must be a sbc.kernel.tasks.Task subclass")
    if not isinstance(task, tt):
        fail(f"check called with {task!r}, not a {tt.__name__}")
    robot = transformer.context.robot
    start = np.asarray(start_rad, dtype=float)
    plan = transformer.transform(task, start.copy(), scene)
    if not isinstance(plan, MotionPlan):
        fail(f"transform returned {type(plan).__name__}, not MotionPlan")
    if plan.tasks != (task,):
        fail(f"plan.tasks is {plan.tasks!r}, expected ({task!r},)")
    q = start
    limits = (robot.max_velocity_rad_s, robot.max_acceleration_rad_s2, robot.max_jerk_rad_s3)
    for i, step in enumerate(plan.steps):
        if isinstance(step, GripperCommand):
            if type(step.part) is not int or step.part < 0:
                fail(f"step {i}: gripper command part must be an int >= 0")
            continue
        if not isinstance(step, TrajectorySegment):
            fail(f"step {i} is neither a TrajectorySegment nor a GripperCommand")
        if tuple(step.joint_names) != robot.joint_names:
            fail(f"step {i}: joint names {step.joint_names} differ from the robot's")
        dur = step.duration_s
        if not (np.isfinite(dur) and dur > 0.0):
            fail(f"step {i}: duration {dur} must be finite and > 0 (zero moves are omitted)")
        q0, dq0, ddq0 = step.sample(0.0)
        q1, dq1, ddq1 = step.sample(dur)
        if not np.allclose(q0, q, atol=1e-9):
            fail(f"step {i}: starts at {q0.tolist()}, not where the robot is ({q.tolist()})")
        if np.max(np.abs(np.concatenate([dq0, ddq0, dq1, ddq1]))) > 1e-9:
            fail(f"step {i}: does not start and end at rest")
        if not (np.allclose(step.sample(-1.0)[0], q0) and np.allclose(step.sample(dur + 1)[0], q1)):
            fail(f"step {i}: sample() does not clamp times outside [0, duration]")
        dt = dur / samples_per_segment
        times = np.linspace(0.0, dur, samples_per_segment + 1)
        prev_acc = None
        for t in times:
            qs, dqs, ddqs = step.sample(float(t))
            if not robot.within_limits(qs, 1e-9):
                fail(f"step {i}: position {qs.tolist()} at t={t:.4f} s outside joint limits")
            for value, limit, what in ((dqs, limits[0], "velocity"), (ddqs, limits[1], "acc")):
                if np.any(np.abs(value) > limit * (1 + rel_tol) + 1e-9):
                    fail(f"step {i}: {what} {value.tolist()} at t={t:.4f} s exceeds its limit")
            if prev_acc is not None:
                jerk = np.abs(ddqs - prev_acc) / dt
                if np.any(jerk > limits[2] * (1 + rel_tol) + 1e-6):
                    fail(f"step {i}: jerk {jerk.tolist()} near t={t:.4f} s exceeds its limit")
            prev_acc = ddqs
        q = q1
    _check_collisions(transformer, task, plan, fail, scene)
    again = transformer.transform(task, start.copy(), scene)
    if len(again.steps) != len(plan.steps) or abs(again.duration_s - plan.duration_s) > 1e-12:
        fail("transform is not deterministic")
    try:
        transformer.transform(_OtherTask(), start.copy(), scene)
    except PlanningError:
        pass
    else:
        fail("accepted a task of another type")
    return plan


def _check_collisions(
    transformer: TaskTransformer, task: Task, plan: MotionPlan, fail, start: Scene | None
) -> None:
    """The plan's collision clause, measured segment by segment."""
    ctx = transformer.context
    meter = MotionMeter(ctx.world, ctx.layout, ctx.taught.home_rad)
    scene = scene_before(task, ctx.empty_scene if start is None else start)
    clearance = ctx.layout.clearance_m
    for i, step in enumerate(plan.steps):
        if isinstance(step, GripperCommand):
            if isinstance(task, Pick | Place):
                scene = scene_after(task, scene)
            continue
        obs = CellObservation(scene.belt, tuple(sorted(scene.mounted)), scene.held)
        report = meter(step, obs)
        if report.contacts:
            pairs = ", ".join(f"{a} - {b}" for a, b in report.contacts)
            fail(f"step {i}: touches {pairs}")
        if not is_contact_move(step) and report.min_clearance_m < clearance - 1e-9:
            fail(
                f"step {i}: clearance {report.min_clearance_m * 1000:.2f} mm is below the "
                f"layout's {clearance * 1000:.2f} mm"
            )


class _OtherTask(Task):
    """A task type no transformer handles (used to probe type checks)."""

    kind: ClassVar[str] = "other"
