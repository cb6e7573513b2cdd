"""The robot's looks, loaded only for pictures: the same picture as PyBullet's own visuals,
pixel for pixel, on both built-in robots, and no effect on the physics."""

from __future__ import annotations

import numpy as np
import pytest

from control_models.baseline import GreedyStrategy
from interfaces import create_interface
from interfaces._quiet_pybullet import pb
from interfaces.pybullet_visuals import (
    URDF_FLAGS_WITH_VISUALS,
    URDF_FLAGS_WITHOUT_VISUALS,
    RobotVisuals,
    hide_shapes,
)
from sbc.kernel.runtime import run

BASE_XYZ = [0.1, -0.2, 0.05]
BASE_RPY = [0.0, 0.0, 0.7]


def _picture(cid: int) -> np.ndarray:
    view = pb.computeViewMatrix([1.2, 0.8, 0.9], [0.0, 0.0, 0.4], [0, 0, 1], physicsClientId=cid)
    proj = pb.computeProjectionMatrixFOV(50, 1.0, 0.05, 6.0, physicsClientId=cid)
    _, _, rgba, _, _ = pb.getCameraImage(
        200, 200, view, proj, renderer=pb.ER_TINY_RENDERER, shadow=0, physicsClientId=cid
    )
    return np.reshape(np.asarray(rgba, dtype=np.uint8), (200, 200, 4))[:, :, :3]


def _robot(urdf: str, flags: int) -> tuple[int, int]:
    cid = pb.connect(pb.DIRECT)
    body = pb.loadURDF(
        urdf,
        BASE_XYZ,
        pb.getQuaternionFromEuler(BASE_RPY),
        useFixedBase=True,
        flags=flags,
        physicsClientId=cid,
    )
    # A bent arm: every moving joint at its own angle, inside its limits.
    for j in range(pb.getNumJoints(body, physicsClientId=cid)):
        info = pb.getJointInfo(body, j, physicsClientId=cid)
        if info[2] == pb.JOINT_REVOLUTE:
            lo, hi = info[8], info[9]
            q = 0.35 * (j + 1) if hi <= lo else lo + (hi - lo) * (0.2 + 0.07 * j)
            pb.resetJointState(body, j, q, physicsClientId=cid)
    return cid, body


@pytest.mark.parametrize("robot", ["panda", "ur5"])  # the robot specs of conftest.py
def test_the_pictures_are_pybullets_own(request, robot: str) -> None:
    urdf = str(request.getfixturevalue(robot).urdf_path)
    cid, body = _robot(urdf, URDF_FLAGS_WITH_VISUALS)
    try:
        own = _picture(cid)
    finally:
        pb.disconnect(cid)
    cid, body = _robot(urdf, URDF_FLAGS_WITHOUT_VISUALS)
    try:
        drawn = _picture(cid)
        hide_shapes(cid, body)
        empty = _picture(cid)
        RobotVisuals(cid, body, urdf).follow()
        ours = _picture(cid)
    finally:
        pb.disconnect(cid)
    background = np.all(empty == empty[0, 0], axis=2)
    assert background.all(), "a hidden shape is still drawn"
    robot_pixels = int((~np.all(own == own[0, 0], axis=2)).sum())
    assert robot_pixels > 1000, "the robot is not in the picture"
    assert not np.array_equal(drawn, own)  # the collision shapes would be drawn instead
    # The same shapes at the same poses; a visual frame's orientation is converted once
    # more than PyBullet does (rpy -> matrix -> quaternion), which may move an edge pixel.
    differ = int((ours != own).any(axis=2).sum())
    assert differ <= robot_pixels // 500, f"{differ} of {robot_pixels} robot pixels differ"


@pytest.mark.slow  # two PyBullet runs (> 2.5 s)
def test_taking_pictures_changes_nothing_in_the_run(pm) -> None:
    module = pm.product
    finals = []
    for pictures in (False, True):
        iface = create_interface(
            "pybullet",
            product=module,
            cell=pm.cell_spec(),
            robot=pm.robot_spec(),
            motion=pm.motion_model(),
        )
        frames: list[np.ndarray] = []
        steps = [0]

        def take(_t: float, iface=iface, frames=frames, steps=steps) -> None:
            steps[0] += 1
            if steps[0] % 300 == 0:  # as a recorder does, a frame now and then
                frames.append(iface.render_rgb(64, 48))

        with iface:
            if pictures:
                iface.add_step_listener(take)
            # Sixteen cycles of seed 1 mount six parts; the first picture comes mid-run.
            result = run(GreedyStrategy(module, 3), pm, iface, seed=1, max_cycles=16)
            placed, loose = iface.part_poses(), iface.loose_parts()
        assert len(placed) >= 5
        assert not pictures or len(frames) > 5
        finals.append((result.log, placed, loose))
    (log_a, placed_a, loose_a), (log_b, placed_b, loose_b) = finals
    assert log_a == log_b
    assert placed_a.keys() == placed_b.keys()
    for part, pose in placed_a.items():
        assert np.array_equal(pose, placed_b[part]), f"part {part} ends elsewhere"
    assert len(loose_a) == len(loose_b)
    for (part_a, pose_a), (part_b, pose_b) in zip(loose_a, loose_b, strict=True):
        assert part_a == part_b and np.array_equal(pose_a, pose_b)
