"""End to end: one control model runs on both backends and builds the module.

The strategy is a simple greedy one (Pick&Place the highest-index TL whose part the
rules permit, else wait), written as a small object with the runtime's control-model
protocol, so this test depends on no learner.
"""

from __future__ import annotations

import math

import pytest

from control_models.baseline import GreedyStrategy as Greedy
from interfaces import create_interface
from interfaces._cell import MOUNT_TOL_M, MOUNT_TOL_RAD
from process_models import ProcessModel
from sbc.kernel.runtime import STOP_ACTION, run

SEEDS = tuple(range(10))
collisions: dict = {}  # (backend, seed) -> CollisionReport of the run


@pytest.fixture(scope="module")
def pm(product):
    return ProcessModel.create(product, 3, robot="panda")


def _run(name, pm, seed):
    iface = create_interface(
        name,
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
    )
    with iface:
        result = run(Greedy(pm.product, 3), pm, iface, seed=seed, max_cycles=400)
        poses = iface.part_poses()
        obs = iface.observe()
        loose = iface.loose_parts()
        collisions[(name, seed)] = iface.collision_report()
        home_err = max(
            abs(a - b)
            for a, b in zip(
                iface.read_joint_state().positions_rad, pm.home_configuration_rad, strict=True
            )
        )
    return result, poses, obs, loose, home_err


class _KinematicRuns(dict):
    """Kinematic runs by seed, each made when a test first asks for it (the quick run
    uses 2 of the seeds, so it pays for 2)."""

    def __init__(self, pm):
        super().__init__()
        self.pm = pm

    def __missing__(self, seed):
        self[seed] = _run("kinematic", self.pm, seed)
        return self[seed]


@pytest.fixture(scope="module")
def kinematic_runs(pm):
    return _KinematicRuns(pm)


@pytest.mark.slow  # full PyBullet assemblies (6 s each); the quick run compares task logs
@pytest.mark.parametrize("seed", SEEDS)
def test_pybullet_assembles_like_kinematic(seed, pm, kinematic_runs):
    result, poses, obs, loose, home_err = _run("pybullet", pm, seed)
    n = pm.product.n_parts
    assert result.assembled, f"seed {seed}: not assembled after {result.cycles} cycles"
    assert obs.mounted_parts == tuple(range(1, n + 1))
    assert obs.held_part == 0 and loose == [], f"seed {seed}: dropped parts {loose}"
    # Every part within 5 mm and 3 degrees of its mount pose, measured in the simulation.
    geometry = pm.layout
    for part in range(1, n + 1):
        pose = poses[part]
        centre = geometry.mount_part_center_m(part)
        dist = math.dist(pose[:3, 3], centre)
        angle = math.acos(max(-1.0, min(1.0, (pose[0, 0] + pose[1, 1] + pose[2, 2] - 1) / 2)))
        assert dist <= MOUNT_TOL_M and angle <= MOUNT_TOL_RAD, (seed, part, dist, angle)
    assert result.log[-1].action == STOP_ACTION and home_err < 1e-2
    # Same control model and seed: the same task log, task by task, on both backends.
    k_result = kinematic_runs[seed][0]
    assert k_result.assembled
    assert [r.key() for r in result.log] == [r.key() for r in k_result.log]
    assert result.cycles == k_result.cycles
    assert result.deviations == [] and k_result.deviations == []
    assert kinematic_runs[seed][3] == []  # nothing dropped in the dry run either
    assert result.sim_seconds >= k_result.sim_seconds > 0
    # Robot collisions on in the simulation: no contact but the grasps, and the layout's
    # clearance kept on every transit move, measured there and in the dry run alike.
    for backend in ("pybullet", "kinematic"):
        report = collisions[(backend, seed)]
        assert report.collisions == 0, (backend, seed, report.pairs)
        assert report.min_clearance_m >= pm.layout.clearance_m, (backend, seed)
