"""The exact evaluator: against hand results, the solver, sampled episodes and itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

from control_models.baseline import GreedyStrategy
from control_models.strategy import table_from_policy
from learning.config import LearnerConfig
from learning.evaluation import evaluate_strategy, evaluate_strategy_exact
from learning.exact import evaluate_actions
from learning.solver import solve
from learning.trainer import Learner
from sbc.kernel.mdp import state_space
from tests.conftest import make_product


def table_of(product, tls, policy):
    return table_from_policy(product, tls, policy)


def greedy_table(product, tls):
    return table_of(product, tls, GreedyStrategy(product, tls).action_for)


def test_one_part_by_hand():
    # TL 1 holds part 1 with probability 1/2 each cycle: geometric, mean 2 cycles
    product = make_product(1, [])
    ev = evaluate_strategy_exact(product, 1, greedy_table(product, 1))
    assert ev.success_probability == pytest.approx(1.0, abs=1e-12)
    assert ev.mean_cycles == pytest.approx(2.0, abs=1e-9)


def test_the_cycle_cap_truncates_exactly():
    # one part, P(part on TL 1) = 1/2 per cycle: P(done within k cycles) = 1 - 2^-k
    product = make_product(1, [])
    table = greedy_table(product, 1)
    for cap in (1, 2, 5):
        ev = evaluate_strategy_exact(product, 1, table, max_cycles=cap)
        assert ev.success_probability == pytest.approx(1 - 0.5**cap, abs=1e-12)
        assert ev.truncated_probability == pytest.approx(0.5**cap, abs=1e-12)
        # E[T | T <= cap] of a geometric(1/2) variable
        mean = sum(k * 0.5**k for k in range(1, cap + 1)) / (1 - 0.5**cap)
        assert ev.mean_cycles == pytest.approx(mean, abs=1e-12)


@pytest.mark.parametrize("tls", [1, 2, 3])
def test_the_optimal_strategy_attains_the_optimum(module, tls):
    sol = solve(module, tls)
    space = state_space(module, tls)
    ev = evaluate_actions(space, sol.policy.ravel())
    assert ev.always_succeeds
    assert ev.mean_cycles == pytest.approx(sol.optimal_mean_cycles, abs=1e-6)
    assert ev.gap(sol.optimal_mean_cycles) >= -1e-9


def test_greedy_rule_is_almost_but_not_exactly_optimal(module):
    """ "Mount what fits, highest TL first" on the 3-TL module: 2e-5 above the optimum
    (it is strictly worse in a few states, e.g. mask {1}, belt [2, 3, 6]: mounting 6
    from TL 3 lets 3 pass before 2 is on)."""
    opt = solve(module, 3).optimal_mean_cycles
    ev = evaluate_strategy_exact(module, 3, greedy_table(module, 3))
    assert ev.always_succeeds and ev.forbidden_probability == 0
    assert 1e-5 < ev.gap(opt) < 3e-5
    assert math.isclose(ev.mean_cycles, 52.52388674, abs_tol=1e-6)


@pytest.mark.parametrize(("tls", "policy_name"), [(1, "greedy"), (2, "lazy"), (3, "greedy")])
def test_sampled_evaluation_agrees_within_its_confidence_interval(module, tls, policy_name):
    greedy = GreedyStrategy(module, tls).action_for
    if policy_name == "lazy":
        # waits whenever TL 1 holds an odd part: slower, still always succeeds
        def policy(s):
            return 0 if s[8] % 2 else greedy(s)
    else:
        policy = greedy
    table = table_of(module, tls, policy)
    exact = evaluate_strategy_exact(module, tls, table)
    sampled = evaluate_strategy(module, tls, table, episodes=20_000, seed=11)
    assert sampled.success == 1.0 and exact.always_succeeds
    assert abs(sampled.mean_cycles - exact.mean_cycles) <= sampled.mean_cycles_ci95


def test_a_strategy_that_can_fail_has_no_gap_and_exact_failure_odds(chain3):
    space = state_space(chain3, 1)
    states = space.states(np.arange(space.size))
    # Pick&Place whatever lies on the belt: forbidden unless it fits
    act = np.array([1 if s[3] else 0 for s in states])
    ev = evaluate_actions(space, act)
    assert ev.forbidden_probability > 0.5
    total = ev.success_probability + ev.forbidden_probability + ev.truncated_probability
    assert total == pytest.approx(1.0, abs=1e-12)
    assert ev.gap(solve(chain3, 1).optimal_mean_cycles) is None
    table = dict(zip(states, act.tolist(), strict=True))
    sampled = evaluate_strategy(chain3, 1, table, 20_000, 3)
    low, high = sampled.success_ci95
    assert low <= ev.success_probability <= high


def test_missing_states_count_as_failure(module):
    table = greedy_table(module, 1)
    some = next(s for s in table if module.mask_of(s) == 0b1)
    del table[some]
    ev = evaluate_strategy_exact(module, 1, table)
    assert 0 < ev.missing_probability < 1
    assert ev.success_probability == pytest.approx(1 - ev.missing_probability, abs=1e-9)


@pytest.mark.parametrize("agents", ["single", "multi"])
def test_a_learner_and_its_file_give_the_same_figures(chain3, agents):
    from learning.pipeline import control_model_from_learner

    learner = Learner.create(chain3, 2, LearnerConfig(preset="paper", agents=agents, episodes=5000))
    learner.train()
    cm = control_model_from_learner(learner)
    assert learner.evaluate_exact() == evaluate_strategy_exact(chain3, 2, cm.strategy)


@pytest.mark.parametrize("seed", range(1, 6))
def test_learned_gaps_are_never_below_zero(seed):
    """Whatever a learner ends with, its exact gap is >= 0 (up to rounding) or None."""
    product = make_product(4, ["2 after 1", "3 after 2"])
    opt = solve(product, 2).optimal_mean_cycles
    for episodes in (50, 500, 5000):
        for agents in ("single", "multi"):
            cfg = LearnerConfig(
                preset="paper", agents=agents, episodes=episodes, seed=seed, curve_points=3
            )
            learner = Learner.create(product, 2, cfg)
            learner.train()
            for point in learner.curve:
                gap = point.evaluation.gap(opt)
                assert gap is None or gap >= -1e-9
