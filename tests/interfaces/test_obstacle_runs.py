"""One layout with obstacles (a pillar between belt and station) on the kinematic and the
PyBullet backend: the same control model and seed give the same task log, the detours
are the same paths (planned by iteration count and seeded by the query, never by the
clock), and neither run collides."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from control_models.baseline import GreedyStrategy as Greedy
from interfaces import create_interface
from process_models import ProcessModel
from process_models.collision import TRACKING_M
from sbc.kernel.contracts import GripperCommand
from sbc.kernel.runtime import run

PILLAR = Path(__file__).parents[2] / "examples" / "obstacles" / "pillar.toml"
#: Belt cycles at most (a whole assembly: most detours reuse their canonical move's, so
#: a run searches about five times).
CYCLES = 400


def _run(name: str, product, seed: int, cycles: int = CYCLES):
    pm = ProcessModel.create(product, 3, "panda", PILLAR)
    plans: list = []
    original = pm.plan_action

    def recording(*args, **kwargs):
        plan = original(*args, **kwargs)
        plans.append(plan)
        return plan

    pm.plan_action = recording  # type: ignore[method-assign]
    iface = create_interface(
        name, product=pm.product, cell=pm.cell_spec(), robot=pm.robot_spec(),
        motion=pm.motion_model(),
    )  # fmt: skip
    with iface:
        # A whole assembly (every Pick&Place around the pillar): every detour is planned
        # afresh by each process model, as on two machines.
        result = run(Greedy(pm.product, 3), pm, iface, seed=seed, max_cycles=cycles)
        report = iface.collision_report()
        tracking = getattr(iface, "tracking_report", dict)()
    return result, report, plans, pm, tracking


def _ends(plans) -> list[bytes]:
    return [
        np.asarray(s.sample(s.duration_s)[0], float).round(9).tobytes()
        for p in plans
        for s in p.steps
        if not isinstance(s, GripperCommand)
    ]


@pytest.mark.slow
def test_pillar_runs_give_the_same_task_log_on_both_backends(product):
    k_result, k_report, k_plans, k_pm, _ = _run("kinematic", product, 0)
    p_result, p_report, p_plans, _, _ = _run("pybullet", product, 0)
    assert k_pm.context.detours.searches > 0  # the pillar was planned around
    assert [r.key() for r in p_result.log] == [r.key() for r in k_result.log]
    assert p_result.cycles == k_result.cycles
    assert k_result.assembled and p_result.assembled
    assert _ends(p_plans) == _ends(k_plans)  # the same paths, waypoint by waypoint
    assert k_report.collisions == 0 and p_report.collisions == 0


@pytest.mark.slow
def test_the_executed_clearance_keeps_the_planning_margin(product):
    """PyBullet's robot, as it really moved around the pillar (its closest transit pass,
    about 10 mm, is the planner's margin there), keeps the layout's clearance, and left
    the commanded path by less than the tracking allowance the margin carries."""
    _, report, _, pm, tracking = _run("pybullet", product, 1, cycles=4)
    assert pm.context.detours.searches > 0  # the runs went round the pillar
    assert report.collisions == 0
    assert math.isfinite(report.min_clearance_m)
    assert report.min_clearance_m >= pm.cell_spec().clearance_m, report
    assert tracking["max_path_deviation_mm"] <= 1000 * TRACKING_M, tracking
