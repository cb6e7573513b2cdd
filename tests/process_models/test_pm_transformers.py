"""Task transformers: the contract check on each, and each task type's motion."""

from __future__ import annotations

import numpy as np
import pytest
import ruckig
from pm_test_helpers import assert_plan_continuous, assert_segment_ok, segments

from process_models import ProcessModel
from process_models.collision import Scene
from process_models.contract import (
    TaskTransformer,
    TransformerContractError,
    check_transformer,
    final_configuration,
)
from process_models.ik import ORIENTATION_TOL_RAD, POSITION_TOL_M, pose_error
from process_models.tasks import MoveTransformer
from process_models.trajectory import RuckigSegment
from sbc.kernel.contracts import GripperCommand, MotionPlan, SampledSegment, TrajectorySegment
from sbc.kernel.errors import CellError, PlanningError, TrajectoryError
from sbc.kernel.tasks import Move, Pick, Place, Stop, Task, Wait

TASKS = [Move("home"), Move("tl:2"), Move("station:4"), Pick(3, 2), Place(7), Wait(2), Stop()]


def _away(pm: ProcessModel) -> np.ndarray:
    return pm.context.taught.station_above(8).copy()


@pytest.mark.parametrize("task", TASKS, ids=lambda t: repr(t))
def test_check_transformer_on_every_transformer(pm: ProcessModel, task: Task):
    for start in (pm.home_configuration_rad, _away(pm)):
        plan = check_transformer(pm.transformers[task.kind], task, start)
        for seg in segments(plan):
            assert isinstance(seg, RuckigSegment) and isinstance(seg, TrajectorySegment)
            assert_segment_ok(seg, pm.robot)


def test_move_ends_at_target(pm: ProcessModel):
    layout = pm.layout
    for task, pose in [
        (Move("tl:1"), layout.tl_approach_pose(1)),
        (Move("tl:3"), layout.tl_approach_pose(3)),
        (Move("station:5"), layout.mount_approach_pose(5)),
    ]:
        plan = pm.plan_task(task, pm.home_configuration_rad)
        assert len(plan.steps) == 1
        q = assert_plan_continuous(plan, pm.home_configuration_rad)
        pos, rot = pose_error(pose, pm.robot.fk(q))
        assert pos <= POSITION_TOL_M and rot <= ORIENTATION_TOL_RAD
    plan = pm.plan_task(Move("home"), pm.home_configuration_rad)
    assert plan.steps == ()  # already there


def test_pick_descends_grasps_and_retreats(pm: ProcessModel):
    start = pm.home_configuration_rad
    plan = pm.plan_task(Pick(2, 5), start)
    grips = [s for s in plan.steps if isinstance(s, GripperCommand)]
    assert grips == [GripperCommand(True, 5)]
    i = plan.steps.index(grips[0])
    q_grasp = final_configuration(MotionPlan.of(Pick(2, 5), plan.steps[:i]), start)
    pos, rot = pose_error(pm.layout.tl_pose(2, 5), pm.robot.fk(q_grasp))
    assert pos <= POSITION_TOL_M and rot <= ORIENTATION_TOL_RAD
    q_end = assert_plan_continuous(plan, start)
    np.testing.assert_allclose(q_end, pm.context.taught.tl_above(2))
    # Moving to the TL first (home is elsewhere), then the descent and the retreat.
    assert len(segments(plan)) == 1 + 2 * (pm.layout.approach_waypoints + 1)


def test_place_descends_releases_and_retreats(pm: ProcessModel):
    start = pm.context.taught.station_above(7)
    plan = pm.plan_task(Place(7), start)
    assert isinstance(plan.steps[0], RuckigSegment)  # already above: descent first
    grips = [s for s in plan.steps if isinstance(s, GripperCommand)]
    assert grips == [GripperCommand(False, 7)]
    i = plan.steps.index(grips[0])
    q_at = final_configuration(MotionPlan.of(Place(7), plan.steps[:i]), start)
    pos, rot = pose_error(pm.layout.mount_pose(7), pm.robot.fk(q_at))
    assert pos <= POSITION_TOL_M and rot <= ORIENTATION_TOL_RAD
    np.testing.assert_allclose(assert_plan_continuous(plan, start), start)


def test_approach_is_nearly_straight(pm: ProcessModel):
    start = pm.context.taught.tl_above(1)
    plan = pm.plan_task(Pick(1, 1), start)
    top = pm.layout.tl_approach_pose(1)[:3, 3]
    bottom = pm.layout.tl_pose(1, 1)[:3, 3]
    axis = (bottom - top) / np.linalg.norm(bottom - top)
    for seg in segments(plan):
        for t in np.linspace(0.0, seg.duration_s, 30):
            p = pm.robot.fk(seg.sample(float(t))[0])[:3, 3] - top
            assert np.linalg.norm(p - (p @ axis) * axis) < 1.5e-3


def test_wait_has_no_motion_and_stop_goes_home(pm: ProcessModel):
    assert pm.plan_task(Wait(3), _away(pm)).steps == ()
    with pytest.raises(PlanningError, match="cycles"):
        pm.plan_task(Wait(0), _away(pm))
    finished = (*range(1, pm.product.n_parts + 1), *(0,) * pm.tls)
    plan = pm.plan_stop(finished, _away(pm))
    assert plan.tasks == (Stop(),)
    np.testing.assert_allclose(assert_plan_continuous(plan, _away(pm)), pm.home_configuration_rad)


def test_bad_targets_and_joint_states(pm: ProcessModel):
    with pytest.raises(CellError, match="transfer location"):
        pm.plan_task(Move("tl:9"), pm.home_configuration_rad)
    with pytest.raises(CellError, match="part"):
        pm.plan_task(Place(12), pm.home_configuration_rad)
    with pytest.raises(PlanningError, match="joint state"):
        pm.plan_task(Stop(), [0.0, 1.0])
    with pytest.raises(PlanningError, match="joint state"):
        pm.plan_task(Stop(), np.full(pm.robot.dof, np.nan))


def test_plan_sampled_at_any_rate(pm_panda: ProcessModel):
    plan = pm_panda.plan_task(Move("tl:1"), pm_panda.home_configuration_rad)
    seg = segments(plan)[0]
    for rate in (50.0, 1000.0):
        sampled = SampledSegment.from_segment(seg, rate)
        np.testing.assert_allclose(sampled.positions_rad[-1], seg.sample(seg.duration_s)[0])
        assert len(sampled.times_s) >= seg.duration_s * rate


def test_ruckig_invalid_input_raises_trajectory_error(pm_panda: ProcessModel):
    gen = pm_panda.context.generator
    q = pm_panda.home_configuration_rad
    with pytest.raises(TrajectoryError):
        gen.segment(q, q[:3])
    with pytest.raises(TrajectoryError):
        gen.segment(q, np.full_like(q, np.inf))
    jerk = gen._jerk
    gen._jerk = np.full(pm_panda.robot.dof, -1.0)  # corrupt limits: ruckig refuses
    try:
        with pytest.raises(TrajectoryError, match="ruckig"):
            gen.segment(q, q + 0.1)
    finally:
        gen._jerk = jerk
    assert isinstance(gen.segment(q, q + 0.1)._trajectory, ruckig.Trajectory)


class _Teleporting(MoveTransformer):
    """Broken on purpose: its first segment starts at home whatever the start is."""

    def transform(
        self, task: Task, start_rad: np.ndarray, scene: Scene | None = None
    ) -> MotionPlan:
        return super().transform(task, self.context.taught.home_rad, scene)


class _Greedy(TaskTransformer):
    """Broken on purpose: accepts every task."""

    task_type = Move

    def transform(
        self, task: Task, start_rad: np.ndarray, scene: Scene | None = None
    ) -> MotionPlan:
        return MotionPlan.of(task)


def test_check_transformer_catches_violations(pm_panda: ProcessModel):
    ctx = pm_panda.context
    with pytest.raises(TransformerContractError, match="starts at"):
        check_transformer(_Teleporting(ctx), Move("tl:1"), _away(pm_panda))
    with pytest.raises(TransformerContractError, match="another type"):
        check_transformer(_Greedy(ctx), Move("tl:1"), _away(pm_panda))
    with pytest.raises(TransformerContractError, match="not a"):
        check_transformer(MoveTransformer(ctx), Stop(), _away(pm_panda))
