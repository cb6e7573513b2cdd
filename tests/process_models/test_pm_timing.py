"""Task durations from the process model, and the belt clock of the layout."""

from __future__ import annotations

import numpy as np
import pytest

from process_models import ProcessModel
from process_models.layout import load_layout
from process_models.robot import load_robot
from process_models.timing import (
    PlannedClock,
    cell_timing,
    pick_place_state,
    plan_end,
    plan_seconds,
    task_times,
)
from sbc.kernel.contracts import GripperCommand
from sbc.kernel.errors import CellError


@pytest.fixture(scope="module")
def times(pm_panda):
    return task_times(pm_panda)


def test_every_pick_and_place_is_timed_from_its_plan(pm_panda, times, product):
    n, c = product.n_parts, pm_panda.tls
    assert times.pick_place_s.shape == (2, c, n) and times.stop_s.shape == (n,)
    grip = pm_panda.robot.gripper_actuation_s
    assert grip > 0
    home = pm_panda.home_configuration_rad
    for k, p in ((1, 1), (3, 6), (2, 8)):
        state = pick_place_state(product, c, k, p)
        assert pm_panda.check_action(k, state) is None  # a permitted Pick&Place
        plan = pm_panda.plan_action(k, state, home)
        grips = sum(isinstance(s, GripperCommand) for s in plan.steps)
        assert grips == 2  # close at the TL, open at the station
        assert times.pick_place_s[1, k - 1, p - 1] == pytest.approx(plan.duration_s + 2 * grip)
        above = plan_end(pm_panda.plan_action(1, pick_place_state(product, c, 1, p), home), home)
        later = pm_panda.plan_action(k, state, above)
        assert times.pick_place_s[0, k - 1, p - 1] == pytest.approx(plan_seconds(later, grip))
        # a later Pick&Place is a closed cycle: it ends where it started
        assert np.allclose(plan_end(later, above), above, atol=1e-6)


def test_durations_follow_the_geometry(times):
    later = times.pick_place_s[0]
    # TL 1 is nearest the station (0.60 m from the base, the station at 0.54 m on the
    # other side), each further TL adds reach: robot time grows along the belt
    assert np.all(np.diff(later, axis=0) > 0)
    assert np.all((later > 2.0) & (later < 6.0))
    assert times.stop_s[7] > 0.2 and times.stop_s[7] < 2.0  # part 8 comes last ("after all")
    assert np.all(times.stop_s[:7] == 0)  # no other part can be the last
    assert not np.allclose(times.pick_place_s[0], times.pick_place_s[1])  # home differs


def test_the_layout_gives_the_belt_clock(pm_panda):
    t = cell_timing(pm_panda)
    assert (t.belt.mode, t.belt.cycle_s) == ("indexed", 1.0)  # the default layout
    assert "layout_default.toml" in t.source and "panda" in t.source


def _layout_with(tmp_path, product, extra: str):
    from importlib import resources

    text = resources.files("process_models").joinpath("data/layout_default.toml").read_text()
    text = text.replace('mode = "indexed"\ncycle_s = 1.0', extra)
    path = tmp_path / "layout.toml"
    path.write_text(text)
    return path


def test_a_continuous_layout(tmp_path, product):
    path = _layout_with(tmp_path, product, 'mode = "continuous"\ncycle_s = 1.5')
    lay = load_layout(path, product, 3)
    assert (lay.belt_mode, lay.belt_cycle_s) == ("continuous", 1.5)
    pm = ProcessModel(product, lay, load_robot("panda"))
    t = cell_timing(pm)
    # ~4.4 s on a 1.5 s belt; the part travels 0.07 m/s meanwhile and is grasped moving
    assert t.step(False, 1, 1, False).shifts == 3
    # the default belt ends 0.08 m past TL 3: a part there leaves it before the grasp
    assert t.reachable(False, 1, 1) and not t.reachable(False, 3, 1)
    assert not t.tasks.all_reachable


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ('mode = "conveyor"\ncycle_s = 1.0', "belt.mode"),
        ('mode = "indexed"\ncycle_s = 0', "belt.cycle_s"),
        ('mode = "indexed"\ncycle_s = "1"', "belt.cycle_s"),
    ],  # fmt: skip
)
def test_a_bad_belt_clock_is_refused_naming_the_field(tmp_path, product, extra, field):
    path = _layout_with(tmp_path, product, extra)
    with pytest.raises(CellError, match=field.replace(".", r"\.")) as err:
        load_layout(path, product, 3)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_gripper_time_comes_from_the_robot_file(tmp_path):
    from importlib import resources

    text = resources.files("process_models").joinpath("data/robots/ur5.toml").read_text()
    assert load_robot("ur5").gripper_actuation_s == 0.25
    bad = tmp_path / "ur5.toml"
    bad.write_text(text.replace("actuation_s = 0.25", "actuation_s = -1"))
    with pytest.raises(CellError, match=r"gripper\.actuation_s"):
        load_robot(bad)


def test_a_planned_clock_times_the_real_start(pm_panda, times, product):
    clock = PlannedClock(pm_panda)
    c = pm_panda.tls
    first = pick_place_state(product, c, 2, 1)
    assert clock.pick_place_s(first, 2) == pytest.approx(times.pick_place_s[1, 1, 0])
    later = (1,) + (0,) * 7 + (0, 0, 2)  # from above part 1's mount pose, not part 2's
    t = clock.pick_place_s(later, 3)
    assert t == pytest.approx(times.pick_place_s[0, 2, 1], rel=0.02) and t > 0
    assert clock.stop_s(2) > 0 and np.allclose(clock.q, clock.home)  # from above part 2
