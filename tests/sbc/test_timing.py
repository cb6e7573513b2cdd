"""The belt clock, step durations, and the time-aware model against its dense view."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sbc.kernel.errors import CellError
from sbc.kernel.mdp import COMPLETES, NORMAL, state_space
from sbc.kernel.smdp import TimedCellModel, timed_transitions
from sbc.kernel.timing import BeltClock, CellTiming, TaskTimes, uniform_timing
from tests.conftest import make_product


def timing_of(n, c, mode="indexed", cycle=1.0, later=2.5, first=3.0, stop=0.5):
    pp = np.stack([np.full((c, n), later), np.full((c, n), first)])
    pp[0, :, :] += np.arange(c)[:, None] * 0.4  # farther TLs take longer
    return CellTiming(BeltClock(mode, cycle), TaskTimes(pp, np.full(n, stop)), "test")


@pytest.mark.parametrize(
    ("mode", "cycle"),
    [
        ("sideways", 1.0),
        ("indexed", 0.0),
        ("continuous", -1.0),
        ("indexed", float("nan")),
        ("indexed", True),
    ],  # fmt: skip
)
def test_a_bad_belt_clock_is_refused_naming_the_field(mode, cycle):
    with pytest.raises(CellError, match=r"belt\.(mode|cycle_s)"):
        BeltClock(mode, cycle)


def test_task_times_refuse_bad_tables():
    with pytest.raises(CellError, match="pick_place_s"):
        TaskTimes(np.zeros((3, 2, 2)), np.zeros(2))
    with pytest.raises(CellError, match="stop_s"):
        TaskTimes(np.zeros((2, 2, 2)), np.full(2, -1.0))


def test_indexed_belt_waits_for_the_robot():
    t = timing_of(3, 2, "indexed", 1.0)
    assert t.step(False, 0, 0, False).seconds == 1.0  # None: one index
    st = t.step(False, 2, 1, False)  # later Pick&Place from TL 2: 2.5 + 0.4 s, then index
    assert (st.seconds, st.robot_s, st.shifts) == (pytest.approx(3.9), pytest.approx(2.9), 1)
    assert t.step(True, 2, 1, False).robot_s == 3.0  # the first starts at home
    assert t.step(False, 1, 3, True).robot_s == pytest.approx(3.0)  # the stop is added


def test_continuous_belt_runs_on_its_own_clock():
    t = timing_of(3, 3, "continuous", 1.0)
    assert t.step(False, 0, 0, False).shifts == 1
    assert t.step(False, 1, 2, False).shifts == 3  # 2.5 s: three cycles, three parts
    st = t.step(False, 2, 2, False)  # 2.9 s
    assert (st.shifts, st.seconds) == (3, 3.0)
    assert t.step(False, 1, 2, True).shifts == 3  # 2.5 + 0.5 stop = 3.0 exactly: 3
    slow = timing_of(3, 3, "continuous", 0.5)
    assert slow.step(False, 3, 1, False).shifts == 7  # 3.3 s / 0.5 s


def test_tables_hold_every_step():
    t = timing_of(3, 2, "continuous", 0.7)
    seconds, shifts = t.tables()
    for f, d, a, p in itertools.product((0, 1), (0, 1), range(3), range(1, 4)):
        st = t.step(bool(f), a, p, bool(d))
        assert seconds[f, d, a, p] == st.seconds and shifts[f, d, a, p] == st.shifts


def test_timing_round_trips_through_its_dict():
    t = timing_of(3, 2, "continuous", 0.7)
    back = CellTiming.from_dict(t.to_dict())
    assert back.belt == t.belt and np.array_equal(back.tasks.pick_place_s, t.tasks.pick_place_s)
    with pytest.raises(CellError, match="where"):
        CellTiming.from_dict({"belt": {"mode": "x"}}, "where")


def test_several_shifts_bring_parts_in_arrival_order(chain3):
    model = TimedCellModel(chain3, 3, timing_of(3, 3, "continuous", 1.0))
    state = (0, 0, 0, 2, 1, 3)
    out = model.timed_step(state, 2, [3, 2, 1])  # part 1 from TL 2: 3 shifts
    assert out.state == (1, 0, 0, 1, 2, 3)  # first arrival furthest along
    with pytest.raises(CellError, match="expected 3 new parts"):
        model.timed_step(state, 2, [1])
    assert model.timed_step(state, 1, []).forbidden  # part 2 before 1


def test_a_timing_for_another_cell_is_refused(chain3):
    with pytest.raises(CellError, match="c = 2"):
        TimedCellModel(chain3, 3, uniform_timing(3, 2, 1.0))


@pytest.mark.parametrize(("mode", "cycle"), [("indexed", 1.0), ("continuous", 1.0),
                                             pytest.param("continuous", 0.6,
                                                          marks=pytest.mark.slow),
                                             ("continuous", 3.0)])  # fmt: skip
def test_dense_successor_blocks_match_the_one_state_model(mode, cycle):
    """Every state, a random permitted action: the dense block is exactly the multiset
    of successors over every tuple of new parts (a block of (n+1)^min(s, c) states)."""
    product = make_product(3, ["2 after 1"])
    c = 3
    timing = timing_of(3, c, mode, cycle)
    space = state_space(product, c)
    model = TimedCellModel(product, c, timing)
    rng = np.random.default_rng(5)
    states = space.states(np.arange(space.size))
    actions = np.array(
        [int(rng.choice(np.flatnonzero(model.permitted_actions(s)))) for s in states]
    )
    tt = timed_transitions(space, actions, timing)
    m = product.n_parts + 1
    for idx in rng.choice(space.size, 300, replace=False):
        s, a = states[idx], int(actions[idx])
        if tt.kind[idx] not in (NORMAL, COMPLETES):
            continue
        st = model.step_time(s, a)
        assert tt.seconds[idx] == pytest.approx(st.seconds)
        assert tt.robot_s[idx] == pytest.approx(st.robot_s)
        if tt.kind[idx] == COMPLETES:
            continue
        succ = [
            model.timed_step(s, a, new).state
            for new in itertools.product(range(m), repeat=st.shifts)
        ]
        got = np.sort(space.index(succ))
        width = m ** int(tt.level[idx])
        block = np.arange(tt.block[idx] * width, (tt.block[idx] + 1) * width)
        assert np.array_equal(got, np.sort(np.repeat(block, len(succ) // width)))
