"""The UR5's fingers in PyBullet (issue 24, point 5): a grasp takes the part only when
every finger touches it, every grasp of seeds 0-4 does, and the clearance figure is the
task's, not a distance the robot's standing pose decides (its shoulder over the table).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from control_models.baseline import GreedyStrategy as Greedy
from interfaces import create_interface
from interfaces.conformance import smooth_segment
from interfaces.pybullet_state import FINGER_TOUCH_M
from interfaces.reports import grasp_report
from sbc.kernel.runtime import run
from sbc.kernel.tasks import Move, Pick
from tests.interfaces.conftest import running

#: Seed 4's first belt is (6, 8, 7): part 6 (25 mm wide) on TL 1.
SEED = 4


def _pick(iface, pm, tl: int, part: int) -> None:
    state = pm.state_vector(iface.observe())
    pm.context.scene = pm.scene_of(state)
    iface.execute(pm.plan_tasks([Move(f"tl:{tl}"), Pick(tl, part)], iface.read_joint_state()))


def _finger_positions(iface) -> list[float]:
    from interfaces._quiet_pybullet import pb

    states = pb.getJointStates(iface._robot, iface._fingers, physicsClientId=iface._cid)
    return [float(s[0]) for s in states]


def test_the_ur5_fingers_close_on_the_part_they_grasp(ur5_pm):
    with running("pybullet", ur5_pm, SEED) as iface:
        _pick(iface, ur5_pm, 1, 6)
        assert iface.observe().held_part == 6
        report = iface.grasp_report()  # type: ignore[attr-defined]
        assert report["grasps"] == 1 and report["grasps_with_finger_contact"] == 1, report
        assert report["max_finger_gap_mm"] <= 1000 * FINGER_TOUCH_M, report
        # Both fingers stopped on the 25 mm part's faces: 12.5 mm from the TCP each.
        np.testing.assert_allclose(_finger_positions(iface), [0.0125, 0.0125], atol=2e-4)
        assert grasp_report(iface) == report
        assert iface.collision_report().collisions == 0  # type: ignore[attr-defined]
        # Opened, they go back to 40 mm each (the URDF's upper limit) and let go.
        iface.open_gripper()
        np.testing.assert_allclose(_finger_positions(iface), [0.04, 0.04], atol=2e-4)
        assert iface.observe().held_part == 0


def test_a_grasp_whose_fingers_stop_short_takes_nothing(ur5_pm, ur5_motion):
    # Fingers that cannot close (closed = open, 40 mm from the TCP each) never reach
    # the 25 mm part: the close must not take it.
    spec = ur5_pm.robot_spec()
    stuck = dataclasses.replace(spec, gripper_closed_positions=spec.gripper_open_positions)
    iface = create_interface(
        "pybullet", product=ur5_pm.product, cell=ur5_pm.cell_spec(), robot=stuck, motion=ur5_motion
    )
    with iface:
        iface.reset(SEED)
        _pick(iface, ur5_pm, 1, 6)
        assert iface.observe().held_part == 0
        assert iface.observe().tl_parts[0] == 6  # left where it was
        report = iface.grasp_report()  # type: ignore[attr-defined]
        assert report["grasps"] == 0 and report["grasps_with_finger_contact"] == 0, report
        assert report["max_finger_gap_mm"] > 20.0, report  # 40 mm - 12.5 mm


@pytest.mark.parametrize("backend", ["kinematic", "pybullet"])
def test_a_pan_move_measures_no_standing_distance(backend, ur5_pm):
    """Turning the shoulder at home changes no distance the standing pose decides (the
    shoulder and upper arm over the table, the wrist against the hand): the clearance
    finds nothing within its range, where before it was the shoulder's 23-29 mm."""
    with running(backend, ur5_pm, SEED) as iface:
        q0 = np.array(iface.read_joint_state().positions_rad)
        q1 = q0.copy()
        q1[0] += 0.5
        iface.execute_segment(smooth_segment(iface.joint_names, q0, q1, 1.0))
        report = iface.collision_report()  # type: ignore[attr-defined]
    assert report.collisions == 0
    assert report.min_clearance_m >= 0.1, report.min_clearance_m


@pytest.mark.slow  # five PyBullet assemblies of the module (about 6 s each)
@pytest.mark.parametrize("seed", range(5))
def test_the_ur5_assembles_with_finger_contact_on_every_grasp(seed, ur5_pm):
    pm = ur5_pm
    with running("pybullet", pm, seed) as iface:
        result = run(Greedy(pm.product, 3), pm, iface, seed=seed, max_cycles=400)
        grasps = iface.grasp_report()
        collisions = iface.collision_report()
        standing = dict(iface._standing)
    picks = sum(1 for r in result.log if isinstance(r.task, Pick))
    assert result.assembled and result.deviations == [], (seed, result.cycles)
    assert picks >= pm.product.n_parts
    # One grasp per Pick, and the fingers on the part on every one of them.
    assert grasps["grasps"] == picks, (seed, grasps, picks)
    assert grasps["grasps_with_finger_contact"] == picks, (seed, grasps, picks)
    assert grasps["max_finger_gap_mm"] <= 1000 * FINGER_TOUCH_M, (seed, grasps)
    assert collisions.collisions == 0, (seed, collisions.pairs)
    # The clearance is the task's: above the layout's, and no robot link's standing
    # distance from the table (the shoulder's, the upper arm's) however long it lasts.
    assert collisions.min_clearance_m >= pm.layout.clearance_m, seed
    assert all(abs(collisions.min_clearance_m - g) > 1e-4 for g in standing.values()), (
        seed,
        collisions.min_clearance_m,
        standing,
    )
