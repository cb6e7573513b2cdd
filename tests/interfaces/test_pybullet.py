"""PyBullet backend specifics: measured observations, grasp/release physics, belt bodies,
segment checks, determinism, rendering. Headless (DIRECT)."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from interfaces import create_interface
from interfaces._cell import CellGeometry
from interfaces.conformance import smooth_segment
from process_models import ProcessModel
from sbc.kernel.errors import InterfaceError
from sbc.kernel.feed import PartFeed
from sbc.kernel.tasks import Move, Pick, Place
from tests.interfaces.conftest import running


@pytest.fixture(scope="module")
def pm(product):
    return ProcessModel.create(product, 3, robot="panda")


def _seed_with_part(n_parts, part, tl):
    """A seed whose initial belt holds ``part`` on ``tl``."""
    return next(s for s in range(1000) if PartFeed(n_parts, 3, s).initial()[tl - 1] == part)


def _iface(pm, seed, name="pybullet"):
    return running(name, pm, seed)


@pytest.mark.parametrize("name", ["pybullet", "kinematic"])
def test_pick_holds_and_place_mounts_the_part(pm, name):
    seed = _seed_with_part(pm.product.n_parts, 1, 2)
    with _iface(pm, seed, name) as iface:
        belt = iface.observe().tl_parts
        iface.execute(pm.plan_tasks([Move("tl:2"), Pick(2, 1)], iface.read_joint_state()))
        obs = iface.observe()
        assert obs.held_part == 1 and obs.tl_parts == (belt[0], 0, belt[2])
        iface.execute(pm.plan_tasks([Move("station:1"), Place(1)], iface.read_joint_state()))
        obs = iface.observe()
        assert obs.held_part == 0 and obs.mounted_parts == (1,)
        geometry = CellGeometry(pm.cell_spec(), pm.product.n_parts)
        err, angle = geometry.mount_error(1, iface.part_poses()[1])
        assert err < 1e-3 and angle < np.radians(0.5)


def test_released_part_falls_back_onto_the_belt(pm):
    seed = _seed_with_part(pm.product.n_parts, 3, 1)
    with _iface(pm, seed) as iface:
        iface.execute(pm.plan_tasks([Move("tl:1"), Pick(1, 3)], iface.read_joint_state()))
        assert iface.observe().held_part == 3 and iface.observe().tl_parts[0] == 0
        iface.open_gripper()  # 10 cm above the belt: the part drops
        iface._hold(1.0)
        obs = iface.observe()
        assert obs.held_part == 0 and obs.tl_parts[0] == 3 and obs.mounted_parts == ()


def test_observation_is_measured_not_bookkept(pm):
    seed = _seed_with_part(pm.product.n_parts, 5, 3)
    with _iface(pm, seed) as iface:
        assert iface.observe().tl_parts[2] == 5
        body = next(b for b, p in iface._parts.items() if p == 5)
        # Knock the part off the belt: the next observation must not see it on TL 3.
        pb.resetBasePositionAndOrientation(
            body, [0.2, 0.6, 0.2], [0, 0, 0, 1], physicsClientId=iface._cid
        )
        iface._hold(1.0)
        assert iface.observe().tl_parts[2] == 0
        assert [p for p, _ in iface.loose_parts()] == [5]


def test_belt_removes_leaving_parts_and_spawns_from_the_feed(pm):
    seed = 11
    feed = PartFeed(pm.product.n_parts, 3, seed)
    belt = feed.initial()
    with _iface(pm, seed) as iface:
        for _ in range(6):
            iface.advance_belt()
            belt = (feed.next_part(), *belt[:-1])
            assert iface.observe().tl_parts == belt
            assert len(iface._parts) == sum(1 for p in belt if p)  # left parts are gone


def test_segment_from_elsewhere_is_refused(pm):
    with _iface(pm, 0) as iface:
        q = np.asarray(iface.read_joint_state().positions_rad)
        seg = smooth_segment(pm.joint_names, q + 0.3, q, 0.5)
        with pytest.raises(InterfaceError, match="away from the measured joint state"):
            iface.execute_segment(seg)
        with pytest.raises(InterfaceError, match="do not match"):
            iface.execute_segment(smooth_segment(("a", "b"), [0, 0], [1, 1], 0.5))
    with pytest.raises(InterfaceError, match="not connected"):
        iface.observe()
    iface.connect()
    with pytest.raises(InterfaceError, match=r"call reset\(seed\) first"):
        iface.observe()
    iface.close()


def test_same_seed_is_deterministic_and_renders(pm):
    poses = []
    for _ in range(2):
        with _iface(pm, 4) as iface:
            q = np.asarray(iface.read_joint_state().positions_rad)
            iface.execute_segment(smooth_segment(pm.joint_names, q, q + 0.2, 1.0))
            iface.advance_belt()
            poses.append((iface.read_joint_state(), iface.sim_time_s, iface.observe()))
            img = iface.render_rgb(64, 48)
    assert poses[0] == poses[1]
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 5


def test_a_cell_at_rest_passes_its_time_without_physics_steps(pm):
    # The same run with and without skip_rest: the same clock, the same cell, the robot
    # where it was to a hair, but the holds of a cell at rest cost no physics steps.
    runs = []
    for skip in (True, False):
        with running("pybullet", pm, 3, skip_rest=skip) as iface:
            q = np.asarray(iface.read_joint_state().positions_rad)
            iface.execute_segment(smooth_segment(pm.joint_names, q, q + 0.2, 1.0))
            for _ in range(3):
                iface.advance_belt()
            runs.append(
                (
                    iface.sim_time_s,
                    iface.physics_steps,
                    iface.observe(),
                    np.asarray(iface.read_joint_state().positions_rad),
                    # every part's body, in spawn order (belt parts included)
                    [iface._body_pose(b)[:3, 3] for b in sorted(iface._parts)],
                )
            )
    (t_skip, n_skip, obs_skip, q_skip, parts_skip), (t_all, n_all, obs_all, q_all, parts_all) = runs
    assert t_skip == t_all and obs_skip == obs_all
    assert n_all == round(t_all * 120) and n_skip < 0.8 * n_all
    assert np.max(np.abs(q_skip - q_all)) < 1e-4
    assert len(parts_skip) == len(parts_all) > 0
    assert max(np.linalg.norm(a - b) for a, b in zip(parts_skip, parts_all, strict=True)) < 1e-3


def test_gui_without_display_fails_cleanly(pm, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    iface = create_interface(
        "pybullet",
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
        gui=True,
    )
    with pytest.raises(InterfaceError, match="needs a display"):
        iface.connect()
    iface.close()


def test_quaternions_of_rotation_matrices_are_trimeshs_to_the_bit() -> None:
    # The backend's own conversion (trimesh's import costs a command 0.9 s); poses it
    # gives PyBullet must not change by a bit, or every run's physics would.
    from trimesh import transformations

    from interfaces.pybullet_state import _quat_from_mat

    rng = np.random.default_rng(7)
    for n in range(500):
        q = rng.normal(size=4)
        m = transformations.quaternion_matrix(q / np.linalg.norm(q))
        if n % 3 == 0:  # a product of poses: orthonormal only to rounding
            m[:3, :3] = np.round(m[:3, :3], 3)
        w, x, y, z = transformations.quaternion_from_matrix(m)
        assert _quat_from_mat(m[:3, :3]) == (float(x), float(y), float(z), float(w))
        back = np.reshape(pb.getMatrixFromQuaternion(_quat_from_mat(m[:3, :3])), (3, 3))
        if n % 3:
            assert np.allclose(back, m[:3, :3], atol=1e-12)
    for flip in (np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0])):
        assert abs(np.linalg.norm(_quat_from_mat(flip)) - 1.0) < 1e-12
