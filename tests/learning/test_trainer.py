from __future__ import annotations

import numpy as np
import pytest

from learning import qtable
from learning.config import LearnerConfig
from learning.solver import solve
from learning.trainer import Learner
from sbc.kernel.errors import ConfigError
from tests.conftest import make_product


def train(product, tls, **kw) -> Learner:
    cfg = LearnerConfig(
        **{
            "preset": "paper",
            "episodes": 20_000,
            "eval_episodes": 2000,
            "curve_points": 5,
            **kw,
        }
    )
    learner = Learner.create(product, tls, cfg)
    learner.train()
    return learner


@pytest.mark.parametrize("agents", ["single", "multi"])
def test_same_seed_same_run(chain3, agents):
    a = train(chain3, 2, agents=agents, seed=5)
    b = train(chain3, 2, agents=agents, seed=5)
    assert np.array_equal(a.tables.q, b.tables.q)
    assert np.array_equal(a.stats, b.stats)
    assert [p.evaluation for p in a.curve] == [p.evaluation for p in b.curve]
    c = train(chain3, 2, agents=agents, seed=6)
    assert not np.array_equal(a.tables.q, c.tables.q)


@pytest.mark.parametrize(
    ("agents", "shared"), [("single", False), ("multi", False), ("multi", True)]
)
def test_learns_the_optimum_of_a_small_product(agents, shared):
    product = make_product(4, ["2 after 1", "3 after 1", "4 after all"])
    episodes = 100_000 if agents == "single" else 30_000  # one agent sees 25x the states
    learner = train(product, 2, agents=agents, shared_q=shared, episodes=episodes)
    gap = learner.evaluate_exact().gap(solve(product, 2).optimal_mean_cycles)
    assert gap is not None and 0 <= gap <= 0.01


def test_rows_grow_with_explored_states_only(module):
    learner = train(module, 3, episodes=2000)
    explored = learner.explored_states[0]
    assert 0 < explored < 11664
    assert learner.tables.q.shape[1] < 4 * max(explored, qtable.INITIAL_ROWS)
    # rows beyond the explored ones are untouched
    assert not learner.tables.q[0, explored:].any()


def test_growing_tables_does_not_change_the_run(chain3, monkeypatch):
    big = train(chain3, 3, seed=2)
    monkeypatch.setattr(qtable, "INITIAL_ROWS", 8)
    monkeypatch.setattr(Learner, "create", staticmethod(_create_small), raising=True)
    small = Learner.create(chain3, 3, big.config)
    small.train()
    assert small.tables.q.shape[1] > 8  # it had to grow
    n = big.explored_states[0]
    assert small.explored_states[0] == n
    assert np.array_equal(small.tables.q[0, :n], big.tables.q[0, :n])


def _create_small(product, tls, config):
    from learning.engines import PaperEngine
    from learning.seeding import TRAIN, kernel_rng

    tables = qtable.QTables(1, tls + 1, row_capacity=qtable.INITIAL_ROWS)
    return Learner(product, tls, config, PaperEngine(tables), kernel_rng(config.seed, TRAIN))


def test_one_agent_that_learns_from_every_step_is_the_single_agent(chain3):
    """At c = 1, the management with the "all" None-step reading and None on ties is
    exactly the single-agent learner (same draws, same Q-matrix)."""
    single = train(chain3, 1, seed=3)
    multi = train(chain3, 1, agents="multi", seed=3, none_step="all", tie_break="none")
    assert np.array_equal(single.tables.q, multi.tables.q)
    assert single.evaluate_exact() == multi.evaluate_exact()


def test_the_default_reading_never_learns_from_none_steps(module):
    """None forwarded: every agent gets the empty reward, so Q(None) stays 0 and is never
    counted; Pick&Place values are negative (forbidden) or not (permitted)."""
    learner = train(module, 3, agents="multi", episodes=3000)
    t = learner.tables
    used = t.visits[:, :, 1] > 0
    assert not t.q[:, :, 0].any() and not t.visits[:, :, 0].any()
    assert (t.q[:, :, 1][used] != 0).any()


def test_multi_agent_states_are_per_agent(module):
    learner = train(module, 3, agents="multi", episodes=3000)
    assert len(learner.explored_states) == 3
    assert all(0 < x <= 144 for x in learner.explored_states)
    shared = train(module, 3, agents="multi", shared_q=True, episodes=3000)
    assert len(shared.explored_states) == 1 and shared.explored_states[0] <= 144


def test_curve_is_recorded_by_exact_evaluation(chain3):
    learner = train(chain3, 1)
    # five points spaced geometrically from 1/200 of the run (100 episodes) to its end
    assert [p.episodes for p in learner.curve] == [100, 376, 1414, 5318, 20000]
    last = learner.curve[-1].evaluation
    exact = learner.evaluate_exact()
    assert (last.success_probability, last.mean_cycles) == (
        exact.success_probability,
        exact.mean_cycles,
    )


def test_curve_points_shrink_where_exact_evaluation_is_costly(module):
    small = Learner.create(module, 1, LearnerConfig(preset="paper", episodes=100, curve_points=20))
    big = Learner.create(module, 4, LearnerConfig(preset="paper", episodes=100, curve_points=20))
    assert small.curve_points == 20
    assert 2 <= big.curve_points < 20


@pytest.mark.parametrize(
    "kw",
    [
        {"agents": "many"},
        {"episodes": 0},
        {"seed": -1},
        {"alpha": 0},
        {"gamma": 1.5},
        {"shared_q": True},
        {"epsilon_end": 2.0},
        {"max_cycles": 0},
    ],
)
def test_bad_config_is_refused(kw):
    with pytest.raises(ConfigError):
        LearnerConfig(preset="paper", **kw)


@pytest.mark.parametrize("shared", [False, True])
@pytest.mark.parametrize("tls", [1, 2, 3, 4, 5, 6])
def test_multi_agent_works_for_c_up_to_6(tmp_path, tls, shared):
    """Any c from 1 to 6: learn with c agents, write and reload the control model, and
    the file's strategy is within 1 % of the optimum, exactly."""
    from control_models import load_control_model, save_control_model
    from learning.evaluation import evaluate_strategy_exact
    from learning.pipeline import control_model_from_learner

    product = make_product(3, ["2 after 1", "3 after 1"])
    learner = train(product, tls, agents="multi", shared_q=shared, episodes=4000)
    cm = control_model_from_learner(learner)
    path = tmp_path / "cm.json"
    save_control_model(cm, path)
    again = load_control_model(path)
    assert again.tls == tls and len(again.agent_strategies) == tls
    ev = evaluate_strategy_exact(product, tls, again.strategy)
    gap = ev.gap(solve(product, tls).optimal_mean_cycles)
    assert gap is not None and -1e-9 <= gap <= 0.01


def test_too_large_a_table_is_refused_clearly(monkeypatch, module):
    import control_models.strategy as S
    from learning.pipeline import control_model_from_learner
    from sbc.kernel.errors import ControlModelError

    monkeypatch.setattr(S, "MAX_STRATEGY_STATES", 1000)
    learner = train(module, 2, agents="multi", episodes=3000)
    with pytest.raises(ControlModelError, match=r"1,215 states .* holds \(1,000\)"):
        control_model_from_learner(learner)


def test_alpha_end_defaults_to_a_tenth_of_alpha():
    assert LearnerConfig(preset="paper", alpha=0.3).final_alpha == pytest.approx(0.03)
    assert LearnerConfig(preset="paper", alpha=0.3, alpha_end=0.1).final_alpha == 0.1
    with pytest.raises(ConfigError, match="alpha_end"):
        LearnerConfig(preset="paper", alpha=0.3, alpha_end=0.4)
    with pytest.raises(ConfigError, match="alpha_decay_start"):
        LearnerConfig(preset="paper", alpha_decay_start=1.5)


@pytest.mark.parametrize("kw", [{"none_step": "everyone"}, {"tie_break": "coin"}])
def test_unknown_readings_are_refused(kw):
    with pytest.raises(ConfigError, match="expected one of"):
        LearnerConfig(preset="paper", agents="multi", **kw)


@pytest.mark.parametrize("value", [float("-inf"), float("nan")])
def test_non_finite_forbidden_reward_is_refused(value):
    with pytest.raises(ConfigError, match="finite"):
        LearnerConfig(preset="paper", forbidden_reward=value)
