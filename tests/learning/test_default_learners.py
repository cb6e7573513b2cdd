"""The default learners (preset sbc): one agent planning on its learned model, c agents
that learn when to let a part pass. Judged exactly, on a cell where the greedy rule is
0.611 % off the optimum, with budgets small enough for a test."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from control_models.baseline import greedy_actions
from learning import deferral
from learning.checkpoint import load_checkpoint, save_checkpoint
from learning.config import LearnerConfig
from learning.costs import FORBIDDEN_COST, preferred_choice
from learning.counting import deferral_agent_states
from learning.exact import evaluate_actions
from learning.solver import solve
from learning.time_solver import solve_time
from learning.trainer import Learner
from sbc.kernel.errors import ConfigError
from sbc.kernel.mdp import feasible_masks, state_space
from sbc.kernel.timing import BeltClock, CellTiming, TaskTimes
from tests.conftest import make_product


@pytest.fixture(scope="module")
def hard():
    """Three parts, 1 after 2, four TLs: greedy 0.611 % above the optimum."""
    return make_product(3, ["1 after 2"], "p3")


def greedy_gap(product, tls):
    space = state_space(product, tls)
    ev = evaluate_actions(space, greedy_actions(product, space))
    return ev.gap(solve(product, tls).optimal_mean_cycles)


def learn(product, tls, **kw) -> Learner:
    learner = Learner.create(product, tls, LearnerConfig(curve_points=1, **kw))
    learner.train()
    return learner


@pytest.mark.parametrize("agents", ["single", "multi"])
def test_beats_greedy_where_greedy_is_off(hard, agents):
    optimum = solve(hard, 4).optimal_mean_cycles
    greedy = greedy_gap(hard, 4)
    assert greedy == pytest.approx(0.00611, abs=2e-5)
    for seed in (1, 2):
        ev = learn(hard, 4, agents=agents, steps=1_000_000, seed=seed).evaluate_exact()
        assert ev.forbidden_probability == 0 and ev.missing_probability == 0
        gap = ev.gap(optimum)
        assert gap is not None and -1e-9 <= gap < 0.001 < greedy


@pytest.mark.parametrize("agents", ["single", "multi"])
def test_same_seed_same_strategy_other_seed_other_run(hard, agents):
    a = learn(hard, 4, agents=agents, steps=200_000, seed=3)
    b = learn(hard, 4, agents=agents, steps=200_000, seed=3)
    c = learn(hard, 4, agents=agents, steps=200_000, seed=4)
    assert np.array_equal(a.dense_actions(), b.dense_actions())
    assert np.array_equal(a.stats, b.stats) and np.array_equal(a.rng, b.rng)
    assert not np.array_equal(a.stats, c.stats)


@pytest.mark.parametrize("agents", ["single", "multi"])
def test_resume_equals_uninterrupted(hard, tmp_path, agents):
    cfg = LearnerConfig(agents=agents, steps=400_000, seed=5, curve_points=4)
    whole = Learner.create(hard, 4, cfg)
    whole.train()
    part = Learner.create(hard, 4, cfg)
    part.train(until=150_000, checkpoint_every=50_000)
    path = tmp_path / "ck.npz"
    save_checkpoint(part, path)
    resumed = load_checkpoint(path)
    assert type(resumed.engine) is type(whole.engine)
    resumed.train()
    assert np.array_equal(resumed.stats, whole.stats)
    assert np.array_equal(resumed.rng, whole.rng)
    assert np.array_equal(resumed.dense_actions(), whole.dense_actions())
    assert [repr(p.evaluation) for p in resumed.curve] == [repr(p.evaluation) for p in whole.curve]


def test_an_episode_budget_counts_episodes(hard):
    learner = learn(hard, 4, agents="multi", episodes=3000)
    assert learner.unit == "episodes" and learner.episode == 3000


def test_the_learned_model_checkpoint_is_checked(hard, tmp_path):
    learner = learn(hard, 4, steps=20_000)
    path = tmp_path / "ck.npz"
    save_checkpoint(learner, path)
    from learning.checkpoint import _digest

    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    for change, needle in (
        ({"succ": np.full_like(arrays["succ"], 10**6)}, "never explored"),
        ({"blk": np.full_like(arrays["blk"], 10**6)}, "blocks it does not have"),
        ({"rule": np.full_like(arrays["rule"], 7)}, "permitted"),
        ({"n": -arrays["n"]}, "non-negative"),
    ):
        new = {**arrays, **change}
        new["digest"] = np.array(_digest(new))
        bad = tmp_path / "bad.npz"
        np.savez(bad, **new)
        with pytest.raises(Exception, match=needle):
            load_checkpoint(bad)


def test_time_objective_semi_mdp(chain3):
    """Seconds per module on a continuous belt whose Pick&Place from TL 2 takes three
    belt cycles: both learners find the time optimum of this small cell."""
    pp = np.array([[[1.2, 0.8, 1.1], [2.7, 2.9, 2.6]]] * 2)
    timing = CellTiming(BeltClock("continuous", 1.0), TaskTimes(pp, np.array([0, 0, 0.5])))
    optimum = solve_time(chain3, 2, timing).optimal_mean_seconds
    for agents in ("single", "multi"):
        cfg = LearnerConfig(agents=agents, objective="time", steps=1_000_000, curve_points=1)
        learner = Learner.create(chain3, 2, cfg, timing)
        learner.train()
        gap = learner.evaluate_exact().gap(optimum)
        assert gap is not None and gap < 0.002


def test_per_agent_states_counts_what_an_agent_can_see():
    product = make_product(4, ["2 after 1", "4 after 3"])
    masks = feasible_masks(product)
    for c in (3, 4):
        for near in (True, False):
            seen: list[set] = [set() for _ in range(c)]
            for mask in masks:
                for belt in itertools.product(range(5), repeat=c):
                    tls = np.array(belt, dtype=np.int64)
                    for i in range(c):
                        seen[i].add(int(deferral.context_key(mask, tls, i, 4, 3, int(near))))
            assert deferral_agent_states(product, c, near) == [len(s) for s in seen]
    assert deferral_agent_states(product, 2)[0] == len(masks) * 5  # the paper's F (n+1)


def test_the_management_preference_holds_without_evidence():
    q = np.array([[10.0, 9.5, FORBIDDEN_COST, 9.0]])
    n = np.array([[50, 50, 1, 50]])
    se = np.array([[0.1, 0.1, 0.0, 0.1]])
    # default: the highest permitted TL (3); TL 1 is 0.5 better, beyond the margin 0.14
    assert preferred_choice(q, n, se, 0, 3, 3) == 3
    q2 = q.copy()
    q2[0, 1] = 8.0
    assert preferred_choice(q2, n, se, 0, 3, 3) == 1
    wide = se * 10  # the same difference within the margin: the default stays
    assert preferred_choice(q2, n, wide, 0, 3, 3) == 3
    assert preferred_choice(q2, n, se, -1, 3, 3) == 3  # a state never met


def test_presets_keep_their_fields():
    with pytest.raises(ConfigError, match="alpha: only for preset 'paper'"):
        LearnerConfig(alpha=0.3)
    with pytest.raises(ConfigError, match="steps: only for preset 'sbc'"):
        LearnerConfig(preset="paper", steps=10)
    with pytest.raises(ConfigError, match="management 'index'"):
        LearnerConfig(agents="multi", management="index")
    assert LearnerConfig(agents="multi").arbiter == "defer"
    assert LearnerConfig(preset="paper", agents="multi").arbiter == "index"
    paper = LearnerConfig(preset="paper").to_dict()
    assert "preset" not in paper and paper["epsilon_end"] == 0.02  # the paper's file, as before
    assert LearnerConfig.from_dict(paper).to_dict() == paper
    assert LearnerConfig.from_dict(LearnerConfig(agents="multi").to_dict()).preset == "sbc"


def test_the_belt_decides_what_the_c_agents_see_and_their_z(chain3):
    """N_i and z = 1.5 on a belt that moves one TL per decision; neither on a continuous
    belt whose Pick&Place from TL 2 lasts three belt cycles."""
    from learning.engines import DeferralEngine

    pp = np.array([[[1.2, 0.8, 1.1], [2.7, 2.9, 2.6]]] * 2)
    times = TaskTimes(pp, np.array([0, 0, 0.5]))
    cfg = LearnerConfig(agents="multi", objective="time", curve_points=1)
    for mode, near, z in (("indexed", 1, 1.5), ("continuous", 0, 0.25)):
        learner = Learner.create(chain3, 2, cfg, CellTiming(BeltClock(mode, 1.0), times))
        assert DeferralEngine.near(learner) == near and DeferralEngine.z(learner) == z
    cycles = Learner.create(chain3, 2, LearnerConfig(agents="multi", curve_points=1))
    assert DeferralEngine.near(cycles) == 1


def test_c_agents_refuse_a_product_whose_contexts_do_not_fit_a_key():
    chain = make_product(18, [f"{i + 1} after {i}" for i in range(1, 18)])
    with pytest.raises(ConfigError, match="18 parts: the c agents' contexts need 64 bits"):
        Learner.create(chain, 3, LearnerConfig(agents="multi"))
    Learner.create(chain, 3, LearnerConfig(agents="single"))  # one agent: full-state keys
