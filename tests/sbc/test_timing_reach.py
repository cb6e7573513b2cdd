"""Picks the robot cannot intercept on a continuous belt are not permitted in the models."""

from __future__ import annotations

import json

import numpy as np
import pytest

from learning.time_solver import solve_time
from sbc.kernel.errors import CellError
from sbc.kernel.mdp import FORBIDDEN, NORMAL, state_space
from sbc.kernel.smdp import TimedCellModel, timed_transitions
from sbc.kernel.timing import BeltClock, CellTiming, TaskTimes


def _timing(n: int, c: int, lost_tl: int | None) -> CellTiming:
    pp = np.full((2, c, n), 2.5)
    ok = np.ones((2, c, n), dtype=bool)
    if lost_tl is not None:
        ok[:, lost_tl - 1, :] = False
        pp[:, lost_tl - 1, :] = 0.0
    return CellTiming(BeltClock("continuous", 1.0), TaskTimes(pp, np.zeros(n), ok))


def test_an_unreachable_pick_is_forbidden_in_the_one_state_model(chain3):
    model = TimedCellModel(chain3, 3, _timing(3, 3, lost_tl=3))
    state = (0, 0, 0, 1, 0, 1)  # part 1 on TL 1 and on TL 3
    assert model.forbidden_reason(state, 1) is None
    assert "leaves the belt" in model.forbidden_reason(state, 3)
    assert model.permitted_actions(state).tolist() == [True, True, False, False]  # TL 2 empty
    assert model.timed_step(state, 3, [0]).forbidden


def test_the_dense_view_and_the_solver_leave_it_out(chain3):
    space = state_space(chain3, 2)
    timing = _timing(3, 2, lost_tl=2)
    actions = np.full(space.size, 2, dtype=np.int64)  # always TL 2
    tt = timed_transitions(space, actions, timing)
    kinds = set(np.unique(tt.kind).tolist())
    assert FORBIDDEN in kinds and NORMAL not in kinds  # every TL 2 pick is refused now
    free = solve_time(chain3, 2, _timing(3, 2, None)).optimal_mean_seconds
    only_tl1 = solve_time(chain3, 2, timing)
    assert only_tl1.optimal_mean_seconds > free  # the lost TL costs time
    assert not np.any(only_tl1.actions == 2)  # and the optimum never picks from it


def test_the_recorded_timing_keeps_the_reach(chain3):
    lost = _timing(3, 3, lost_tl=3)
    again = CellTiming.from_dict(json.loads(json.dumps(lost.to_dict())))
    assert np.array_equal(again.tasks.reachable, lost.tasks.reachable)
    assert "reachable" not in _timing(3, 3, None).to_dict()  # indexed files stay the same
    bad = {**lost.to_dict(), "reachable": [[[1] * 3] * 3] * 2}
    with pytest.raises(CellError, match="reachable"):
        CellTiming.from_dict(bad, "cm.json")


def test_the_greedy_rule_chooses_among_the_picks_the_robot_can_make(chain3):
    from control_models.baseline import greedy_actions
    from learning.time_exact import evaluate_timed

    space = state_space(chain3, 3)
    lost = _timing(3, 3, lost_tl=3)
    plain, reaching = greedy_actions(chain3, space), greedy_actions(chain3, space, lost)
    assert np.any(plain == 3) and not np.any(reaching == 3)  # TL 3 is never a choice
    assert np.array_equal(greedy_actions(chain3, space, _timing(3, 3, None)), plain)
    # Where TL 3 would have been the rule's pick the next fitting TL below is (or None).
    moved = plain == 3
    assert np.all(reaching[moved] < 3)
    assert np.array_equal(reaching[~moved], plain[~moved])
    # The plain rule picks a part it cannot reach; among the reachable picks it succeeds.
    assert evaluate_timed(space, plain, lost).forbidden_probability > 0
    ev = evaluate_timed(space, reaching, lost)
    assert ev.forbidden_probability == 0 and ev.always_succeeds
