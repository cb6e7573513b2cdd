"""The ProcessModel facade: whole Pick&Place plans, rollouts, the second robot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pm_test_helpers import assert_plan_continuous, assert_segment_ok, segments

from process_models import ProcessModel, load_layout, load_robot
from process_models.contract import final_configuration
from process_models.ik import ORIENTATION_TOL_RAD, POSITION_TOL_M, pose_error
from sbc.kernel.contracts import GripperCommand, JointState
from sbc.kernel.errors import CellError
from sbc.kernel.feed import PartFeed, shift_belt
from sbc.kernel.tasks import pick_place_tasks

ROBOTS = Path(__file__).parents[2] / "process_models" / "data" / "robots"


def test_facade_attributes(pm: ProcessModel):
    assert pm.joint_names == pm.robot.joint_names
    assert pm.home_configuration_rad.shape == (pm.robot.dof,)
    np.testing.assert_allclose(pm.robot.base_pose, pm.layout.robot_base_pose)


def test_pick_place_is_one_plan(pm: ProcessModel):
    state = (1, 0, 0, 0, 0, 0, 0, 0, 0, 6, 0)
    start = JointState(tuple(pm.home_configuration_rad), (0.0,) * pm.robot.dof)
    plan = pm.plan_action(2, state, start)
    assert plan.tasks == pick_place_tasks(2, 6)
    grips = [s for s in plan.steps if isinstance(s, GripperCommand)]
    assert grips == [GripperCommand(True, 6), GripperCommand(False, 6)]
    q_end = assert_plan_continuous(plan, pm.home_configuration_rad)
    for seg in segments(plan):
        assert_segment_ok(seg, pm.robot, n=100)
    pos, rot = pose_error(pm.layout.mount_approach_pose(6), pm.robot.fk(q_end))
    assert pos <= POSITION_TOL_M and rot <= ORIENTATION_TOL_RAD
    assert 0.5 < plan.duration_s < 10.0


def test_seeded_rollout_plans_chain(pm_panda: ProcessModel):
    """A greedy rollout on a seeded belt until assembly: every plan starts where the last
    ended, and the final stop returns home."""
    pm = pm_panda
    feed = PartFeed(pm.product.n_parts, pm.tls, seed=4)
    belt = feed.initial()
    assembly = [0] * pm.product.n_parts
    q = pm.home_configuration_rad
    for _ in range(400):
        state = (*assembly, *belt)
        mask = sum(1 << (p - 1) for p in assembly if p)
        action = next(
            (
                k
                for k in range(pm.tls, 0, -1)
                if belt[k - 1] and pm.product.can_mount(belt[k - 1], mask)
            ),
            0,
        )
        plan = pm.plan_action(action, state, q)
        q = assert_plan_continuous(plan, q)
        listed = list(belt)
        if action:
            assembly[belt[action - 1] - 1] = belt[action - 1]
            listed[action - 1] = 0
        if all(assembly):
            break
        belt = shift_belt(tuple(listed), feed.next_part())
    assert all(assembly)
    final = pm.plan_stop((*assembly, *listed), q)
    np.testing.assert_allclose(final_configuration(final, q), pm.home_configuration_rad)


def test_second_robot_through_configuration_alone(product, tmp_path: Path):
    """A robot file copied elsewhere (only the name changed) drives the same cell."""
    text = (ROBOTS / "ur5.toml").read_text().replace('name = "ur5"', 'name = "my-ur5"')
    path = tmp_path / "my_ur5.toml"
    path.write_text(text)
    pm = ProcessModel.create(product, 2, str(path))
    assert pm.robot.name == "my-ur5" and pm.robot.dof == 6
    plan = pm.plan_action(1, (0,) * 8 + (1, 0), pm.home_configuration_rad)
    assert len(segments(plan)) > 0


def test_layout_home_override_and_mismatch(product, tmp_path: Path):
    default = Path(__file__).parents[2] / "process_models" / "data" / "layout_default.toml"
    home = [0.1, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]
    path = tmp_path / "layout.toml"
    path.write_text(default.read_text() + f"\n[home]\npanda = {home}\n")
    pm = ProcessModel.create(product, 1, "panda", path)
    np.testing.assert_allclose(pm.home_configuration_rad, home)
    path.write_text(default.read_text() + "\n[home]\npanda = [0.0, 0.0]\n")
    with pytest.raises(CellError, match="home.panda"):
        ProcessModel.create(product, 1, "panda", path)
    other = load_layout(None, product, 1)
    small = type(product).from_dict({"name": "two", "parts": [{"number": 1, "name": "a"}]})
    with pytest.raises(CellError, match="layout describes"):
        ProcessModel(small, other, load_robot("panda"))
