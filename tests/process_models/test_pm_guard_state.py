"""Rule guard (each forbidden case) and the observation <-> state-vector mapping."""

from __future__ import annotations

import pytest

from process_models import UNKNOWN_PART, ProcessModel
from process_models.state import observation_from_state
from sbc.kernel.contracts import CellObservation
from sbc.kernel.errors import CellError, ForbiddenTaskError
from sbc.kernel.mdp import matches
from sbc.kernel.tasks import Move, Pick, Place

EMPTY = (0,) * 8


def sv(mounted: tuple[int, ...], belt: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(p if p in mounted else 0 for p in range(1, 9)) + belt


@pytest.mark.parametrize(
    "state,action,reason",
    [
        (sv((), (0, 1, 0)), 1, "empty"),  # rule 6
        (sv((1,), (1, 0, 0)), 1, "already mounted"),  # rule 5
        (sv((), (2, 0, 0)), 1, "precedence"),  # 2 after 1
        (sv((1, 2, 3, 6, 7, 4), (8, 0, 0)), 1, "precedence"),  # 8 after all
        (sv((1, 2), (0, 0, 4)), 3, "precedence"),  # pins after cover 7
        (sv((), (1, 0, 0)), 4, "no such action"),
    ],
)
def test_forbidden_actions_are_refused(pm_panda: ProcessModel, state, action, reason):
    with pytest.raises(ForbiddenTaskError, match=reason):
        pm_panda.check_action(action, state)
    # The guard runs before planning: no plan comes out.
    with pytest.raises(ForbiddenTaskError):
        pm_panda.plan_action(action, state, pm_panda.home_configuration_rad)


def test_permitted_actions(pm_panda: ProcessModel):
    pm_panda.check_action(0, sv((), (0, 0, 0)))
    pm_panda.check_action(2, sv((1,), (0, 6, 0)))
    pm_panda.check_action(3, sv((1, 2, 3, 7), (0, 0, 5)))
    assert pm_panda.plan_action(0, sv((), (0, 0, 0)), pm_panda.home_configuration_rad).steps == ()


def test_task_guard(pm_panda: ProcessModel):
    state = sv((1,), (0, 2, 1))
    pm_panda.check_task(Pick(2, 2), state)
    pm_panda.check_task(Place(6), state)
    pm_panda.check_task(Move("tl:1"), state)
    for task, reason in [
        (Pick(1, 2), "empty"),
        (Pick(3, 2), "holds part 1"),
        (Pick(3, 1), "already mounted"),
        (Place(3), "precedence"),
    ]:
        with pytest.raises(ForbiddenTaskError, match=reason):
            pm_panda.plan_task(task, pm_panda.home_configuration_rad, state)


@pytest.mark.parametrize(
    "state", [(0,) * 10, (2,) + (0,) * 10, EMPTY + (9, 0, 0), EMPTY + (-1, 0, 0)]
)
def test_malformed_state_vectors(pm_panda: ProcessModel, state):
    with pytest.raises(CellError, match="state vector"):
        pm_panda.check_action(0, state)


def test_state_vector_from_observation(pm_panda: ProcessModel):
    obs = CellObservation(tl_parts=(5, 0, 3), mounted_parts=(1, 2, 7))
    assert pm_panda.state_vector(obs) == (1, 2, 0, 0, 0, 0, 7, 0, 5, 0, 3)
    back = observation_from_state(pm_panda.product, 3, pm_panda.state_vector(obs))
    assert back == obs
    with pytest.raises(CellError, match="3 transfer locations"):
        pm_panda.state_vector(CellObservation((1, 0), ()))
    with pytest.raises(CellError, match="mounted part"):
        pm_panda.state_vector(CellObservation((1, 0, 0), (9,)))


def test_expected_state_and_observation(pm_panda: ProcessModel):
    state = sv((1,), (6, 2, 4))
    # Pick&Place of TL 2 (part 2): mounted, TL emptied, belt shifted, TL 1 unknown.
    assert pm_panda.expected_state(state, 2) == (1, 2, 0, 0, 0, 0, 0, 0, UNKNOWN_PART, 6, 0)
    # None: only the shift; the part on TL 3 leaves the cell.
    assert pm_panda.expected_state(state, 0) == sv((1,), (UNKNOWN_PART, 6, 2))
    obs = CellObservation(tl_parts=(6, 2, 4), mounted_parts=(1,))
    exp = pm_panda.expected_state(pm_panda.state_vector(obs), 1)
    assert exp == sv((1, 6), (UNKNOWN_PART, 0, 2))
    assert matches(pm_panda.state_vector(CellObservation((3, 0, 2), (1, 6))), exp)
    assert matches(pm_panda.state_vector(CellObservation((0, 0, 2), (1, 6))), exp)
    assert not matches(pm_panda.state_vector(CellObservation((3, 1, 2), (1, 6))), exp)
    assert not matches(pm_panda.state_vector(CellObservation((3, 0, 2), (1,))), exp)
    with pytest.raises(ForbiddenTaskError):
        pm_panda.expected_state(state, 3)
