from __future__ import annotations

import json

import pytest

from control_models import build_control_model, load_control_model, save_control_model
from control_models.strategy import table_from_policy
from learning.config import LearnerConfig
from learning.model import CellModel
from learning.pipeline import control_model_from_learner
from learning.solver import solve
from learning.trainer import Learner
from sbc.kernel.errors import ControlModelError
from tests.oracle import bfs_closure


@pytest.fixture(scope="module")
def cm(module):
    learner = Learner.create(
        module, 2, LearnerConfig(preset="paper", agents="multi", episodes=8000, curve_points=1)
    )
    learner.train()
    return control_model_from_learner(learner, metadata={"note": "test"})


def test_strategy_covers_every_state_it_can_meet(cm):
    model = cm.model

    def policy(s):
        assert s in cm.strategy, f"reachable state {s} missing"
        return cm.strategy[s]

    reached = bfs_closure(model, policy)
    assert set(reached) == set(cm.strategy)


def test_table_from_policy_equals_the_reference_closure(module):
    sol = solve(module, 2)
    m = CellModel(module, 2)

    def policy(s):
        return sol.action(m.mask_of(s), s[8:])

    assert table_from_policy(module, 2, policy) == bfs_closure(m, policy)


def test_a_forbidden_reachable_state_is_named(module):
    with pytest.raises(ControlModelError, match=r"forbidden action 1 in reachable state .*rule 6"):
        table_from_policy(module, 1, lambda s: 1)  # Pick&Place even from an empty TL


def test_sequence_renders_the_trace(cm):
    n = cm.product.n_parts
    kinds = [t.kind for t in cm.sequence]
    assert kinds[-1] == "stop"
    picks = [t for t in cm.sequence if t.kind == "pick"]
    assert len(picks) == n  # every part mounted once
    i = kinds.index("pick")
    assert kinds[i - 1 : i + 3] == ["move", "pick", "move", "place"]
    waits = sum(1 for _, a in cm.trace if a == 0)
    assert kinds.count("wait") == waits
    assert cm.trace[-1][1] == "cancel" and cm.model.is_target(cm.trace[-1][0])


def test_round_trip(cm, tmp_path):
    path = tmp_path / "cm.json"
    save_control_model(cm, path)
    again = load_control_model(path)
    assert again.strategy == cm.strategy
    assert again.sequence == cm.sequence
    assert again.tls == cm.tls
    assert again.agent_strategies == cm.agent_strategies
    assert len(again.agent_strategies) == 2 and len(again.agent_strategies[0]) == 135
    assert again.learner["agents"] == "multi"
    doc = json.loads(path.read_text())
    assert doc["format"] == "sbc.control-model/1"
    assert doc["actions"] == ["none", "pick_place:1", "pick_place:2"]


def test_optimal_strategy_as_control_model(module):
    sol = solve(module, 1)
    m = CellModel(module, 1)
    cm = build_control_model(module, 1, lambda s: sol.action(m.mask_of(s), s[8:]), seed=3)
    assert len(cm.strategy) == 15 * 9


def _corrupt(cm, tmp_path, mutate):
    from control_models.io import to_json_dict

    doc = to_json_dict(cm)
    mutate(doc)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    return path


def _drop_reachable(doc):
    doc["strategy"].pop(0)


@pytest.mark.parametrize(
    ("mutate", "needle"),
    [
        (lambda d: d.update(format="sbc.control-model/9"), "format"),
        (lambda d: d["strategy"][0].update(state=[1, 2]), "state"),
        (lambda d: d["strategy"][0].update(action=7), "action"),
        (lambda d: d["strategy"][0]["state"].__setitem__(0, 5), "state[0]"),
        (lambda d: d["strategy"][0]["state"].__setitem__(9, 11), "state[9]"),
        (lambda d: d.update(tls=0), "tls"),
        (lambda d: d.pop("sequence"), "sequence"),
        (lambda d: d["sequence"].append({"task": "dance"}), "unknown task"),
        (lambda d: d.update(actions=["none"]), "actions"),
        (_drop_reachable, "misses state"),
        (lambda d: d["strategy"].append(d["strategy"][0]), "duplicate"),
        (lambda d: d["product"]["precedence"].append([1, 1]), "product"),
        (lambda d: d["trace"][0].update(state=["x", None]), "trace[0].state"),
        (lambda d: d["trace"][-1].update(action=0), "must end with 'cancel'"),
        (
            lambda d: d["trace"][1]["state"].__setitem__(8, 0 if d["trace"][1]["state"][8] else 1),
            "trace",
        ),
        (lambda d: d.update(sequence=[{"task": "stop"}]), "not the task sequence"),
        (lambda d: d["sequence"].insert(0, {"task": "wait", "cycles": 1}), "not the task sequence"),
    ],
)
def test_bad_files_are_refused(cm, tmp_path, mutate, needle):
    path = _corrupt(cm, tmp_path, mutate)
    with pytest.raises(ControlModelError) as err:
        load_control_model(path)
    assert needle in str(err.value)
    assert str(path) in str(err.value)


def test_forbidden_action_in_file_is_refused(cm, tmp_path):
    def mutate(doc):
        for e in doc["strategy"]:
            if e["state"][8] == 0 and e["state"][9] == 0:  # both TLs empty
                e["action"] = 1
                return

    with pytest.raises(ControlModelError, match="forbidden"):
        load_control_model(_corrupt(cm, tmp_path, mutate))


def test_a_part_mounted_too_early_names_its_rule(cm, tmp_path):
    def mutate(doc):
        for e in doc["strategy"]:
            if not any(e["state"][:8]) and e["state"][8] not in (0, 1):  # nothing mounted
                e["action"] = 1  # mount the part on TL 1 first: not the base plate
                return

    with pytest.raises(ControlModelError, match=r"forbidden here \(part \d needs parts \[1\]"):
        load_control_model(_corrupt(cm, tmp_path, mutate))


def test_an_entry_for_the_finished_module_is_refused(cm, tmp_path):
    def mutate(doc):
        doc["strategy"].append({"state": [1, 2, 3, 4, 5, 6, 7, 8, 0, 0], "action": 0})

    with pytest.raises(ControlModelError, match="the target state needs no entry"):
        load_control_model(_corrupt(cm, tmp_path, mutate))


@pytest.mark.parametrize("text", ["not json", '{"format": NaN}', "[1, 2]", '{"a": Infinity}'])
def test_not_json_or_non_finite(tmp_path, text):
    path = tmp_path / "x.json"
    path.write_text(text)
    with pytest.raises(ControlModelError):
        load_control_model(path)


def test_missing_file(tmp_path):
    with pytest.raises(ControlModelError, match="cannot read"):
        load_control_model(tmp_path / "none.json")
