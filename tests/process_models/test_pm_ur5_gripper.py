"""The UR5's two-finger gripper (the Franka Hand on a flange adapter): its finger joints
and limits, the TCP between the finger pads, the fingers in the collision world, and
the only self-collision pairs its SRDF leaves unchecked."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import coal
import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from process_models.robot import load_robot

FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
GRIPPER_LINKS = {"hand_adapter", "panda_hand", "panda_leftfinger", "panda_rightfinger"}
#: The rubber pad of each Franka Hand finger: its collision box (size and centre in the
#: finger's frame) as example-robot-data's panda.urdf gives it.
PAD_SIZE = np.array([0.0175, 0.0152, 0.0185])


def test_ur5_has_two_prismatic_fingers_within_their_limits():
    robot = load_robot("ur5")
    assert robot.gripper_joint_names == FINGERS
    assert robot.tcp_link == "panda_hand_tcp"
    urdf = yourdfpy.URDF.load(str(robot.urdf_path), load_meshes=False)
    for name, opened, closed in zip(
        FINGERS, robot.gripper_open_positions, robot.gripper_closed_positions, strict=True
    ):
        joint = urdf.joint_map[name]
        assert joint.type == "prismatic"
        assert joint.limit.lower <= closed < opened <= joint.limit.upper
    assert robot.gripper_actuation_s > 0


def _pads(robot, fingers: float) -> dict[str, np.ndarray]:
    """World pose of each finger's pad (the box of ``PAD_SIZE``) at ``fingers``."""
    kin = robot.kinematics
    geom = kin.geometry
    data, gdata = kin.model.createData(), pin.GeometryData(geom)
    full = kin.full_configuration(robot.home_rad, np.array([fingers, fingers]))
    pin.updateGeometryPlacements(kin.model, data, geom, gdata, full)
    out = {}
    for i, obj in enumerate(geom.geometryObjects):
        link = kin.model.frames[obj.parentFrame].name
        shape = obj.geometry
        if isinstance(shape, coal.Box) and np.allclose(2 * shape.halfSide, PAD_SIZE):
            out[link] = gdata.oMg[i].homogeneous
    assert set(out) == {"panda_leftfinger", "panda_rightfinger"}
    return out


@pytest.mark.parametrize("fingers", [0.04, 0.006, 0.0])
def test_the_tcp_lies_between_the_finger_pads(fingers):
    robot = load_robot("ur5")
    tcp = robot.fk(robot.home_rad)
    pads = _pads(robot, fingers)
    left, right = (pads[n][:3, 3] for n in ("panda_leftfinger", "panda_rightfinger"))
    # The pads face each other across the TCP's y axis, their inner faces 2 x fingers
    # apart, and the TCP lies on the line between their centres ...
    np.testing.assert_allclose((left + right) / 2, tcp[:3, 3], atol=3e-4)
    across = tcp[:3, :3].T @ (left - right)
    np.testing.assert_allclose(abs(across[1]) - PAD_SIZE[1], 2 * fingers, atol=1e-4)
    np.testing.assert_allclose(across[[0, 2]], 0.0, atol=1e-9)
    # ... within the pad's height: a part grasped at the TCP is held by the pads.
    along = tcp[:3, :3].T @ (left - tcp[:3, 3])
    assert abs(along[2]) < PAD_SIZE[2] / 2


def test_the_collision_world_closes_the_fingers_on_each_part(pm_ur5):
    pm, product = pm_ur5, pm_ur5.product
    world = pm.context.world
    np.testing.assert_allclose(world.finger_open, [0.04, 0.04])
    for p in range(1, product.n_parts + 1):
        width = min(pm.layout.part_geometry(p).size_m[:2])
        np.testing.assert_allclose(world.finger_closed[p], [width / 2, width / 2])
    np.testing.assert_allclose(world.finger_closed[4], [0.006, 0.006])  # the 12 mm pin


def _distance(robot, a: str, b: str, fingers: float) -> float:
    kin = robot.kinematics
    geom = kin.geometry
    data, gdata = kin.model.createData(), pin.GeometryData(geom)
    full = kin.full_configuration(robot.home_rad, np.array([fingers, fingers]))
    pin.updateGeometryPlacements(kin.model, data, geom, gdata, full)
    best = np.inf
    for i, gi in enumerate(geom.geometryObjects):
        for j, gj in enumerate(geom.geometryObjects):
            names = (kin.model.frames[gi.parentFrame].name, kin.model.frames[gj.parentFrame].name)
            if names == (a, b):
                res = coal.DistanceResult()
                best = min(
                    best,
                    coal.distance(
                        gi.geometry,
                        coal.Transform3s(gdata.oMg[i]),
                        gj.geometry,
                        coal.Transform3s(gdata.oMg[j]),
                        coal.DistanceRequest(),
                        res,
                    ),
                )
    return float(best)


def test_the_srdf_leaves_unchecked_only_gripper_pairs_that_touch_by_design(pm_ur5):
    robot = load_robot("ur5")
    assert robot.srdf_path is not None and robot.srdf_path.name == "ur5_franka_hand.srdf"
    disabled = {
        frozenset((e.get("link1"), e.get("link2")))
        for e in ET.parse(robot.srdf_path).getroot().iter("disable_collisions")
    }
    gripper = {pair for pair in disabled if pair & GRIPPER_LINKS}
    assert gripper == {
        frozenset(("panda_hand", "panda_leftfinger")),
        frozenset(("panda_hand", "panda_rightfinger")),
        frozenset(("panda_leftfinger", "panda_rightfinger")),
    }
    # Each finger slides in the hand (their hulls overlap wherever it is); the pads
    # meet when the hand closes on nothing, and are apart while open.
    for fingers in (0.0, 0.02, 0.04):
        assert _distance(robot, "panda_hand", "panda_leftfinger", fingers) <= 0.0
    assert _distance(robot, "panda_leftfinger", "panda_rightfinger", 0.0) <= 1e-6
    assert _distance(robot, "panda_leftfinger", "panda_rightfinger", 0.04) > 0.05
    # Checked: the hand against the arm's links ahead of the wrist.
    world = pm_ur5.context.world
    checked = {
        frozenset((world.names[a], world.names[b]))
        for a, b in zip(world.pair_first, world.pair_second, strict=True)
    }
    for link in ("wrist_1_link", "wrist_2_link", "forearm_link"):
        assert frozenset((link, "panda_hand")) in checked
