"""pinocchio kinematics against the old hand-written chain code and against PyBullet."""

from __future__ import annotations

import legacy_chain
import numpy as np
import pytest
import yourdfpy

from process_models.ik import ORIENTATION_TOL_RAD, POSITION_TOL_M, pose_error, solve_ik
from process_models.kinematics import pose_from_xyz_rpy, tcp_pose_jacobian
from process_models.robot import load_robot

_BASE = pose_from_xyz_rpy((0.1, -0.2, 0.05), (0.0, 0.0, 0.3))


def _legacy(robot):
    urdf = yourdfpy.URDF.load(
        str(robot.urdf_path),
        build_scene_graph=False,
        build_collision_scene_graph=False,
        load_meshes=False,
        load_collision_meshes=False,
    )
    return legacy_chain.extract_chain(
        urdf, robot.tcp_link, robot.joint_names, _BASE, np.asarray(robot.tcp_offset), "test"
    )


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_fk_and_jacobian_match_the_old_chain(name: str):
    robot = load_robot(name).with_base_pose(_BASE)
    chain = _legacy(robot)
    data = robot.kinematics.create_data()
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.uniform(robot.lower_rad, robot.upper_rad)
        np.testing.assert_allclose(robot.fk(q), chain.fk(q), atol=1e-12)
        pose, jac = tcp_pose_jacobian(robot.kinematics, data, q)
        old_pose, old_jac = chain.fk_jacobian(q)
        np.testing.assert_allclose(pose, old_pose, atol=1e-12)
        np.testing.assert_allclose(jac, old_jac, atol=1e-12)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_ik_meets_the_tolerances_like_the_old_solver(name: str):
    robot = load_robot(name).with_base_pose(_BASE)
    chain = _legacy(robot)
    rng = np.random.default_rng(11)
    for _ in range(15):
        q_true = np.clip(
            robot.home_rad + rng.uniform(-0.5, 0.5, robot.dof), robot.lower_rad, robot.upper_rad
        )
        target = chain.fk(q_true)  # targets from the old implementation
        q = solve_ik(robot, target, robot.home_rad, "random")
        pos, rot = pose_error(target, chain.fk(q))
        assert pos <= POSITION_TOL_M and rot <= ORIENTATION_TOL_RAD
        assert robot.within_limits(q)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_fk_matches_pybullet(name: str, tmp_path):
    from interfaces._quiet_pybullet import connect, pb

    robot = load_robot(name).with_base_pose(_BASE)
    cid = connect(pb.DIRECT)
    try:
        r = np.asarray(robot.base_pose)
        m = np.eye(4)
        m[:3, :3] = r[:3, :3]
        from trimesh import transformations

        w, x, y, z = transformations.quaternion_from_matrix(m)
        body = pb.loadURDF(
            str(robot.resolved_urdf_path(tmp_path)),
            basePosition=r[:3, 3].tolist(),
            baseOrientation=[x, y, z, w],
            useFixedBase=True,
            physicsClientId=cid,
        )
        joints, links = {}, {}
        for i in range(pb.getNumJoints(body, physicsClientId=cid)):
            info = pb.getJointInfo(body, i, physicsClientId=cid)
            joints[info[1].decode()] = i
            links[info[12].decode()] = i
        rng = np.random.default_rng(5)
        for _ in range(20):
            q = rng.uniform(robot.lower_rad, robot.upper_rad)
            for name_j, value in zip(robot.joint_names, q, strict=True):
                pb.resetJointState(body, joints[name_j], float(value), physicsClientId=cid)
            st = pb.getLinkState(
                body, links[robot.tcp_link], computeForwardKinematics=True, physicsClientId=cid
            )
            link = np.eye(4)
            link[:3, :3] = np.array(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            link[:3, 3] = st[4]
            pos, rot = pose_error(link @ np.asarray(robot.tcp_offset), robot.fk(q))
            assert pos < 1e-6 and rot < 1e-6
    finally:
        pb.disconnect(physicsClientId=cid)
