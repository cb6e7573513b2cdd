"""Robot models: URDF discovery, FK, resolved URDF copies, config errors."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from process_models.robot import load_robot
from process_models.urdf import resolve_uri, robots_dir
from sbc.kernel.errors import CellError

PANDA_TOML = Path(__file__).parents[2] / "process_models" / "data" / "robots" / "panda.toml"


def test_panda_model_from_example_robot_data():
    robot = load_robot("panda")
    assert robot.urdf_path == robots_dir() / "panda_description/urdf/panda.urdf"
    assert robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert robot.tcp_link == "panda_hand_tcp"
    assert robot.gripper_joint_names == ("panda_finger_joint1", "panda_finger_joint2")
    assert robot.gripper_open_positions == (0.04, 0.04)
    np.testing.assert_allclose(robot.lower_rad[3], -3.0718)
    np.testing.assert_allclose(robot.max_velocity_rad_s[4], 2.61)
    assert robot.max_jerk_rad_s3.shape == (7,)
    # Home points the tool down (TCP z = -world z).
    np.testing.assert_allclose(robot.fk(robot.home_rad)[:3, 2], [0, 0, -1], atol=1e-6)


@pytest.mark.parametrize("name,tcp", [("panda", "panda_hand_tcp"), ("ur5", "panda_hand_tcp")])
def test_fk_matches_yourdfpy(name: str, tcp: str):
    robot = load_robot(name)
    urdf = yourdfpy.URDF.load(str(robot.urdf_path), load_meshes=False)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(robot.lower_rad, robot.upper_rad)
        cfg = dict(zip(robot.joint_names, q, strict=True))
        urdf.update_cfg(cfg)
        expected = urdf.get_transform(tcp, urdf.base_link) @ np.asarray(robot.tcp_offset)
        np.testing.assert_allclose(robot.fk(q), expected, atol=1e-9)


def test_ur5_tcp_convention_matches_panda():
    ur5 = load_robot("ur5")
    np.testing.assert_allclose(ur5.fk(ur5.home_rad)[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-5)


def test_base_pose_moves_fk():
    robot = load_robot("panda")
    base = np.eye(4)
    base[:3, 3] = [1.0, 2.0, 0.5]
    moved = robot.with_base_pose(base)
    np.testing.assert_allclose(
        moved.fk(robot.home_rad), base @ robot.fk(robot.home_rad), atol=1e-12
    )


def test_resolved_urdf_has_absolute_existing_meshes(tmp_path: Path):
    robot = load_robot("panda")
    path = robot.resolved_urdf_path(tmp_path)
    assert path.parent == tmp_path / "urdf"
    text = path.read_text()
    meshes = re.findall(r'filename="([^"]+)"', text)
    assert len(meshes) > 10
    assert all(Path(m).is_absolute() and Path(m).is_file() for m in meshes)
    assert "package://" not in text
    # Idempotent, and no temporary files left behind.
    assert robot.resolved_urdf_path(tmp_path) == path
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]
    yourdfpy.URDF.load(str(path), load_meshes=False)


def test_resolve_ros_style_package_uri():
    got = resolve_uri("package://panda_description/meshes/visual/link0.dae", Path("/nowhere"))
    assert got.is_file()


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


def _panda_text() -> str:
    return PANDA_TOML.read_text()


def test_second_robot_config_by_path(tmp_path: Path):
    text = (
        _panda_text()
        .replace('name = "panda"', 'name = "panda-slow"')
        .replace(
            "max_acceleration_rad_s2 = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]",
            "max_acceleration_rad_s2 = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]",
        )
    )
    robot = load_robot(str(_write(tmp_path, text)))
    assert robot.name == "panda-slow"
    np.testing.assert_allclose(robot.max_acceleration_rad_s2, 1.0)


@pytest.mark.parametrize(
    "old,new,message",
    [
        ('tcp_link = "panda_hand_tcp"', 'tcp_link = "nope"', "robot.tcp_link"),
        ('"panda_joint7",', '"panda_joint9",', "robot.arm_joints"),
        ('"panda_joint7",', "", "robot.arm_joints"),
        ("max_jerk_rad_s3 = [7500.0,", "max_jerk_rad_s3 = [-1.0,", "limits.max_jerk_rad_s3"),
        ("max_jerk_rad_s3 = [7500.0, ", "max_jerk_rad_s3 = [", "limits.max_jerk_rad_s3"),
        ("home_rad = [0.0, -0.785398", "home_rad = [0.0, -2.5", "robot.home_rad"),
        ('urdf = "panda_description/urdf/panda.urdf"', 'urdf = "missing.urdf"', "robot.urdf"),
        ("[robot]", "[robot\n", "TOML syntax error"),
    ],
)
def test_bad_robot_toml(tmp_path: Path, old: str, new: str, message: str):
    text = _panda_text()
    assert old in text
    path = _write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(CellError) as err:
        load_robot(str(path))
    assert message in str(err.value) and str(path) in str(err.value)
    assert "\n" not in str(err.value)


def test_unknown_robot_name():
    with pytest.raises(CellError, match="unknown"):
        load_robot("kuka")
