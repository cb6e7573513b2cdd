from __future__ import annotations

import pytest

from sbc.kernel.errors import ControlModelError
from sbc.kernel.tasks import Move, Pick, Place, Stop, Wait, action_tasks, task_from_dict


def test_pick_place_expands_to_four_tasks():
    assert action_tasks(2, (0, 5, 3)) == (Move("tl:2"), Pick(2, 5), Move("station:5"), Place(5))
    assert action_tasks(0, (0, 5, 3)) == (Wait(1),)


@pytest.mark.parametrize("task", [Move("home"), Pick(1, 3), Place(4), Wait(2), Stop()])
def test_json_round_trip(task):
    assert task_from_dict(task.to_dict()) == task


@pytest.mark.parametrize(
    "data",
    [
        {"task": "fly"},
        {"task": "pick", "tl": 0, "part": 1},
        {"task": "pick", "tl": 1},
        {"task": "move", "target": "moon"},
        {"task": "wait", "cycles": "2"},
        "stop",
    ],
)
def test_bad_tasks_are_refused(data):
    with pytest.raises(ControlModelError):
        task_from_dict(data, "seq[0]")
