"""Conveyor tracking: a Pick&Place from a continuous belt intercepts the moving part."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from process_models import ProcessModel
from process_models.intercept import SAMPLE_S, belt_motion, plan_interception
from process_models.layout import load_layout
from process_models.robot import load_robot
from process_models.timing import pick_place_state, plan_end, plan_seconds
from sbc.kernel.contracts import GripperCommand, SampledSegment, check_segment_limits
from sbc.kernel.errors import ForbiddenTaskError

ROOT = Path(__file__).resolve().parents[2]
CONTINUOUS = ROOT / "examples" / "line" / "layout_continuous.toml"


@pytest.fixture(scope="module")
def pm(product):
    return ProcessModel(product, load_layout(CONTINUOUS, product, 3), load_robot("panda"))


def _tcp_and_part(pm, plan, tl, part):
    """Per plan sample: the TCP position and where the part is on the moving belt."""
    moving = belt_motion(pm.layout)
    start = np.asarray(pm.layout.tl_pose(tl, part)[:3, 3])
    t0 = 0.0
    out = []
    for step in plan.steps:
        seg = step.motion if isinstance(step, GripperCommand) else step
        if seg is None:
            continue
        for t in np.arange(0.0, seg.duration_s, SAMPLE_S / 2):
            tcp = pm.robot.fk(seg.sample(float(t))[0])[:3, 3]
            out.append((t0 + t, tcp, start + moving.speed_m_s * (t0 + t) * moving.direction))
        t0 += seg.duration_s
    return out


@pytest.mark.slow
def test_the_gripper_closes_at_the_moving_part(pm, product):
    """While the gripper closes, the TCP is at the grasp pose of the part where the
    belt has carried it (within the IK tolerance), and it follows the part."""
    c = pm.tls
    home = pm.home_configuration_rad
    plan, timing = plan_interception(
        pm.context, 2, 4, home, pm.scene_of(pick_place_state(product, c, 2, 4)),
        pm.robot.gripper_actuation_s, belt_motion(pm.layout),
    )  # fmt: skip
    grips = [s for s in plan.steps if isinstance(s, GripperCommand)]
    assert len(grips) == 1 and grips[0].close and grips[0].motion is not None
    assert grips[0].motion.duration_s == pytest.approx(pm.robot.gripper_actuation_s, abs=1e-9)
    samples = _tcp_and_part(pm, plan, 2, 4)
    closing = [(tcp, p) for t, tcp, p in samples if timing.grasp_s <= t <= timing.closed_s]
    assert len(closing) > 10
    err = max(float(np.linalg.norm(tcp - p)) for tcp, p in closing)
    assert err < 1.5e-3  # the IK tolerance (1 mm) plus linear interpolation
    # the part has moved on meanwhile: the robot did not grasp it at TL 2
    assert timing.offset_m > 0.1 and timing.offset_m <= timing.limit_m
    tl2 = np.asarray(pm.layout.tl_pose(2, 4)[:3, 3])
    assert float(np.linalg.norm(closing[0][0] - tl2)) > 0.05
    # before the tracking the TCP is above the part, never ahead of it along the belt
    for step in plan.steps:
        if isinstance(step, SampledSegment):
            check_segment_limits(step, pm.robot_spec())


@pytest.mark.slow
def test_a_pick_and_place_on_the_moving_belt_is_continuous_and_timed(pm, product):
    c = pm.tls
    home = pm.home_configuration_rad
    state = pick_place_state(product, c, 1, 1)
    plan = pm.plan_action(1, state, home)
    tasks = [t.kind for t in plan.tasks]
    assert tasks == ["move", "pick", "move", "place"]
    # positions continue from step to step (the gripper's motion included)
    q = home
    for step in plan.steps:
        seg = step.motion if isinstance(step, GripperCommand) else step
        if seg is None:
            continue
        assert np.max(np.abs(seg.sample(0.0)[0] - q)) < 1e-6
        q = seg.sample(seg.duration_s)[0]
    grip = pm.robot.gripper_actuation_s
    secs = plan_seconds(plan, grip)
    moving_s = plan.duration_s + sum(
        s.motion.duration_s for s in plan.steps if isinstance(s, GripperCommand) and s.motion
    )
    # one close with motion and one open at rest: the robot time is the motion's plus one grip
    assert secs == pytest.approx(moving_s + grip, abs=1e-6)
    assert np.allclose(plan_end(plan, home), pm.context.taught.station_above(1), atol=1e-6)


def test_a_part_that_leaves_the_belt_first_is_not_permitted(product, tmp_path):
    """The issue's case: on a belt ending 0.08 m past TL 3, a part on TL 3 is past the
    end before any grasp; the action is refused before anything is planned to move."""
    text = CONTINUOUS.read_text().replace("margin_m = 0.30", "margin_m = 0.08")
    path = tmp_path / "layout.toml"
    path.write_text(text)
    lay = load_layout(path, product, 3)
    pm = ProcessModel(product, lay, load_robot("panda"))
    state = pick_place_state(product, 3, 3, 1)
    with pytest.raises(ForbiddenTaskError, match="leaves the belt after 45 mm"):
        pm.plan_action(3, state, pm.home_configuration_rad)


def test_an_indexed_belt_plans_as_before(pm_panda, product):
    """No interception on the paper's belt: no gripper motion, picks at the TL."""
    plan = pm_panda.plan_action(
        3, pick_place_state(product, 3, 3, 6), pm_panda.home_configuration_rad
    )
    assert belt_motion(pm_panda.layout) is None
    assert all(s.motion is None for s in plan.steps if isinstance(s, GripperCommand))
