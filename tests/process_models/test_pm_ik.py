"""Inverse kinematics against forward kinematics; unreachable poses; taught points."""

from __future__ import annotations

import numpy as np
import pytest

from process_models import ProcessModel
from process_models.ik import ORIENTATION_TOL_RAD, POSITION_TOL_M, pose_error, solve_ik
from process_models.robot import load_robot
from sbc.kernel.errors import UnreachablePoseError


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_ik_reaches_fk_targets(name: str):
    robot = load_robot(name)
    rng = np.random.default_rng(7)
    for _ in range(20):
        # Targets from FK of configurations near home: reachable by construction.
        q_true = np.clip(
            robot.home_rad + rng.uniform(-0.5, 0.5, robot.dof), robot.lower_rad, robot.upper_rad
        )
        target = robot.fk(q_true)
        q = solve_ik(robot, target, robot.home_rad, "random")
        assert robot.within_limits(q)
        pos, rot = pose_error(target, robot.fk(q))
        assert pos <= POSITION_TOL_M and rot <= ORIENTATION_TOL_RAD


def test_unreachable_pose_names_the_pose():
    robot = load_robot("panda")
    target = robot.fk(robot.home_rad)
    target[:3, 3] = [2.0, 0.0, 0.5]
    with pytest.raises(UnreachablePoseError, match="'far away'"):
        solve_ik(robot, target, robot.home_rad, "far away")


def test_unreachable_layout_fails_at_construction(product, tmp_path):
    from pathlib import Path

    default = Path(__file__).parents[2] / "process_models" / "data" / "layout_default.toml"
    text = default.read_text().replace(
        "center_xyz_m = [0.50, -0.20, 0.02]", "center_xyz_m = [1.50, -0.20, 0.02]"
    )
    path = tmp_path / "far.toml"
    path.write_text(text)
    with pytest.raises(UnreachablePoseError, match="station"):
        ProcessModel.create(product, 3, "panda", path)


def test_taught_points_meet_their_poses(pm: ProcessModel):
    taught, layout, robot = pm.context.taught, pm.layout, pm.robot
    cases = []
    for k in range(1, pm.tls + 1):
        cases.append((taught.tl_above(k), layout.tl_approach_pose(k)))
        for p in range(1, pm.product.n_parts + 1):
            cases.append((taught.tl_at(k, p), layout.tl_pose(k, p)))
    for p in range(1, pm.product.n_parts + 1):
        cases.append((taught.station_above(p), layout.mount_approach_pose(p)))
        cases.append((taught.station_at(p), layout.mount_pose(p)))
    for q, pose in cases:
        assert robot.within_limits(q)
        pos, rot = pose_error(pose, robot.fk(q))
        assert pos <= POSITION_TOL_M and rot <= ORIENTATION_TOL_RAD


def test_taught_points_share_the_home_branch(pm: ProcessModel):
    # Elbow up: every taught point keeps the sign of the elbow joint at home, and the
    # solutions are cached (the same object on a second request).
    elbow = 3 if pm.robot.name == "panda" else 2
    home_sign = np.sign(pm.home_configuration_rad[elbow])
    taught = pm.context.taught
    for k in range(1, pm.tls + 1):
        assert np.sign(taught.tl_at(k, 1)[elbow]) == home_sign
        assert taught.tl_above(k) is taught.tl_above(k)
    for p in range(1, pm.product.n_parts + 1):
        assert np.sign(taught.station_at(p)[elbow]) == home_sign
