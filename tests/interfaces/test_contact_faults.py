"""Fault injection for the contact accounting (issue 24, point 1): each blind spot of the
old accounting, driven on the kinematic backend (the process model's collision world as
its meter) and on PyBullet, must now be one or more collision events naming the pair.

The cell is seed 4's first belt, ``(6, 8, 7)``: part 6 (25 mm wide, 50 mm tall) on TL 1,
part 8 (70 mm, 15 mm) on TL 2 and part 7 (30 mm, 15 mm) on TL 3; nothing is mounted.
"""

from __future__ import annotations

import contextlib
import dataclasses

import numpy as np
import pytest

from interfaces.conformance import smooth_segment
from process_models import ProcessModel
from process_models.ik import solve_ik
from sbc.kernel.contracts import Interface, ReportsCollisions
from sbc.kernel.errors import InterfaceError
from sbc.kernel.tasks import Move, Pick
from tests.interfaces.conftest import running

SEED = 4
BACKENDS = ["kinematic", "pybullet"]
#: The Panda's finger tips end this far below the TCP (its finger pads' centre lies
#: 53 mm from the TCP along the TCP's y axis, with the fingers open).
TIP_BELOW_TCP_M = 0.0095
FINGER_OFFSET_M = 0.053


def _q(iface: Interface) -> np.ndarray:
    return np.array(iface.read_joint_state().positions_rad)


def _move(iface: Interface, q1: np.ndarray, *, contact: bool, seconds: float = 1.5) -> None:
    """One straight joint-space move to ``q1``; a move the cell blocks (PyBullet) may
    end short of it, which is what the fault is about."""
    seg = smooth_segment(iface.joint_names, _q(iface), q1, seconds)
    if contact:
        seg = dataclasses.replace(seg, contact_move=True)
    with contextlib.suppress(InterfaceError):
        iface.execute_segment(seg)


def _ik(pm: ProcessModel, position: np.ndarray, rotation: np.ndarray, seed: np.ndarray):
    target = np.eye(4)
    target[:3, :3] = rotation
    target[:3, 3] = position
    return solve_ik(pm.robot, target, seed)


def _pick(iface: Interface, pm: ProcessModel, tl: int, part: int) -> None:
    """Plan and execute ``move tl:K`` and ``pick`` as a run would."""
    state = pm.state_vector(iface.observe())
    pm.context.scene = pm.scene_of(state)
    iface.execute(pm.plan_tasks([Move(f"tl:{tl}"), Pick(tl, part)], iface.read_joint_state()))
    assert iface.observe().held_part == part


def _drive_held_part(iface: Interface, pm: ProcessModel, centre: np.ndarray) -> None:
    """Carry the held part 6 (from TL 1) by transit moves until its centre is ``centre``:
    first to 10 cm above, then straight down."""
    lay = pm.layout
    offset = np.asarray(lay.tl_part_center_m(1, 6)) - lay.tl_pose(1, 6)[:3, 3]
    rot = lay.tl_pose(1, 6)[:3, :3]
    above = _ik(pm, centre - offset + [0, 0, 0.1], rot, _q(iface))
    _move(iface, above, contact=False)
    assert iface.collision_report().collisions == 0  # getting there touched nothing
    _move(iface, _ik(pm, centre - offset, rot, above), contact=False)


def _report(iface: Interface):
    assert isinstance(iface, ReportsCollisions)
    return iface.collision_report()


def _named(report, *words: str) -> bool:
    return any(
        all(any(w in side for side in (e.first, e.second)) for w in words) for e in report.events
    )


@pytest.mark.parametrize("name", BACKENDS)
def test_a_held_part_pushed_into_the_station_is_counted(name: str, pm: ProcessModel):
    with running(name, pm, SEED) as iface:
        _pick(iface, pm, 1, 6)
        assert _report(iface).collisions == 0  # the pick itself is allowed
        lay = pm.layout
        top = lay.station.center_xyz_m[2] + lay.station.size_m[2] / 2
        x, y, _ = lay.mount_part_center_m(1)  # a free spot of the station
        _drive_held_part(iface, pm, np.array([x, y, top + 0.025 - 0.015]))
        report = _report(iface)
    assert report.collisions >= 1
    assert _named(report, "part 6 (held)", "station"), report.events
    assert all(e.cycle == 1 and e.move == "transit" for e in report.events)
    assert max(e.depth_m for e in report.events) > 0.0


@pytest.mark.parametrize("name", BACKENDS)
def test_a_held_part_pushed_into_another_part_on_the_belt_is_counted(name: str, pm):
    with running(name, pm, SEED) as iface:
        _pick(iface, pm, 1, 6)
        lay = pm.layout
        below = np.asarray(lay.tl_part_center_m(2, 8))
        _drive_held_part(iface, pm, below + [0, 0, 0.015 / 2 + 0.05 / 2 - 0.010])
        report = _report(iface)
    assert report.collisions >= 1
    assert _named(report, "part 6 (held)", "part 8"), report.events


def _press_finger(iface: Interface, pm: ProcessModel, tl: int, part: int, shift: float, *,
                  contact: bool) -> np.ndarray:  # fmt: skip
    """From home, lower the open gripper at TL ``tl`` with the TCP ``shift`` along its
    y axis from ``part``'s centre, until a finger tip is 6 mm deep in the part's top."""
    lay = pm.layout
    grasp = lay.tl_pose(tl, part)
    rot, y = grasp[:3, :3], grasp[:3, 1]
    top = lay.tl_part_center_m(tl, part)[2] + lay.part_geometry(part).size_m[2] / 2
    xy = np.asarray(lay.tl_part_center_m(tl, part)) + shift * y
    press = np.array([xy[0], xy[1], top - 0.006 + TIP_BELOW_TCP_M])
    above = _ik(pm, press + [0, 0, 0.05], rot, _q(iface))
    _move(iface, above, contact=False)
    assert _report(iface).collisions == 0
    q = _ik(pm, press, rot, above)
    _move(iface, q, contact=contact, seconds=1.0)
    return q


@pytest.mark.parametrize("name", BACKENDS)
def test_a_finger_pressed_into_a_part_not_being_picked_is_counted(name: str, pm):
    with running(name, pm, SEED) as iface:
        # Part 7 on TL 3 is not the handled part: the TCP is 53 mm from its centre.
        _press_finger(iface, pm, 3, 7, FINGER_OFFSET_M, contact=True)
        report = _report(iface)
    assert report.collisions >= 1
    assert _named(report, "finger", "part 7"), report.events
    assert report.events[0].move == "grasp/place"


@pytest.mark.parametrize("name", BACKENDS)
def test_one_finger_contact_on_a_transit_move_is_one_event(name: str, pm):
    with running(name, pm, SEED) as iface:
        _press_finger(iface, pm, 3, 7, FINGER_OFFSET_M, contact=False)
        report = _report(iface)
    assert report.collisions == 1, report.events
    assert _named(report, "finger", "part 7"), report.events


@pytest.mark.parametrize("name", BACKENDS)
def test_a_grasp_allowance_ends_with_its_move(name: str, pm):
    with running(name, pm, SEED) as iface:
        # The TCP ends inside part 8's box (38 mm off its centre): part 8 is the handled
        # part, and its grasp move may touch it with a finger ...
        q = _press_finger(iface, pm, 2, 8, 0.038, contact=True)
        assert _report(iface).collisions == 0
        # ... but the next (transit) move may not: the allowance ended with the grasp move.
        q2 = _ik(pm, pm.robot.fk(q)[:3, 3] + [0.002, 0, 0], pm.robot.fk(q)[:3, :3], q)
        _move(iface, q2, contact=False, seconds=0.5)
        report = _report(iface)
    assert report.collisions >= 1
    assert _named(report, "finger", "part 8"), report.events
    assert report.events[0].move == "transit"


def test_pybullet_tracks_the_commanded_path_within_the_snap_slack(pm: ProcessModel):
    """The executed TCP stays on the commanded path (and on time) far closer than the
    0.5 mm slack every checked margin carries; before the motor fix it ran 11.6 mm
    ahead of the commanded point and 2.8 mm off the path."""
    with running("pybullet", pm, SEED) as iface:
        _pick(iface, pm, 1, 6)
        figures = iface.tracking_report()  # type: ignore[attr-defined]
    assert 0.0 < figures["max_path_deviation_mm"] <= 0.5, figures
    assert figures["max_tracking_error_mm"] <= 1.0, figures


def test_the_ur5_clearance_counts_standing_pairs_only_below_home(product):
    """The robot against itself and against the table it stands on counts in the
    clearance only below its distance at home (the shoulder, turned only about the
    vertical, never gets there); parts, belt, station and the held part always count."""
    meter = ProcessModel.create(product, 3, robot="ur5").motion_meter()
    world = meter.world
    n_robot = len(world.kin.geometry.geometryObjects)
    standing = {}
    for k in range(world.n_pairs):
        a, b = world.names[world.pair_first[k]], world.names[world.pair_second[k]]
        standing[tuple(sorted((a, b)))] = meter._standing[k]
        robot_pair = world.pair_second[k] < n_robot
        on_table = "table" in (a, b) and world.pair_first[k] < n_robot
        assert np.isfinite(meter._standing[k]) == (robot_pair or on_table), (a, b)
    assert 0.0 < standing[("shoulder_link", "table")] < 0.1
    assert standing[("panda_hand", "wrist_1_link")] > 0.0
    assert not np.isfinite(standing[("belt", "panda_leftfinger")])
