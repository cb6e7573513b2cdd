"""The line as a Gymnasium environment, and learning a strategy on it."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from learning.config import LearnerConfig
from learning.line_env import LINE_ENV_ID, AssemblyLineEnv
from learning.line_learning import train_on_line
from learning.time_exact import evaluate_timed
from learning.time_solver import solve_time
from line_models import LineConfig
from line_models.config import Arrivals
from sbc.kernel.errors import InputError
from sbc.kernel.mdp import state_space
from sbc.kernel.timing import BeltClock, CellTiming, TaskTimes
from tests.conftest import make_product

PRODUCT = make_product(3, ["2 after 1", "3 after 1"])


def timing(mode="indexed", c=3):
    pp = np.stack([np.full((c, 3), 3.3), np.full((c, 3), 3.5)])
    pp[0] += np.arange(c)[:, None] * 0.2
    return CellTiming(BeltClock(mode, 1.0), TaskTimes(pp, np.full(3, 0.7)), "test")


@pytest.mark.parametrize("observe_buffer", [False, True])
def test_check_env(observe_buffer):
    line = LineConfig(arrivals=Arrivals("poisson", (), 0.4), buffer_capacity=3)
    env = gym.make(LINE_ENV_ID, tls=3, product=PRODUCT, timing=timing("continuous"), line=line,
                   observe_buffer=observe_buffer, render_mode="ansi").unwrapped  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (6 + observe_buffer,)


def test_make_with_the_default_cell():
    env = gym.make(LINE_ENV_ID, tls=3).unwrapped
    obs, info = env.reset(seed=3)
    assert obs.shape == (11,) and info["action_mask"][0] == 1
    assert env.timing.belt.mode == "indexed" and env.timing.tasks.pick_place_s.shape == (2, 3, 8)


def test_episodes_are_modules_and_the_line_runs_on():
    env = AssemblyLineEnv(3, PRODUCT, timing())
    obs, _ = env.reset(seed=2)
    total, steps = 0.0, 0
    while True:
        mask = env.action_masks()
        a = int(np.flatnonzero(mask)[-1])  # the highest permitted TL: greedy
        obs, reward, terminated, truncated, info = env.step(a)
        assert reward == -info["seconds"] < 0
        total += info["seconds"]
        steps += 1
        if terminated or truncated:
            break
    assert terminated and list(obs[:3]) == [1, 2, 3]
    assert env.line.env.now == pytest.approx(total)
    obs2, _ = env.reset()  # the next module on the same line, at the same time
    assert list(obs2[:3]) == [0, 0, 0] and env.line.env.now == pytest.approx(total)
    with pytest.raises(InputError, match="expected an action"):
        env.step(7)


def test_a_forbidden_action_ends_the_episode_and_restarts_the_line():
    env = AssemblyLineEnv(3, PRODUCT, timing())
    env.reset(seed=4)
    bad = int(np.flatnonzero(env.action_masks() == 0)[0])
    _, reward, terminated, _, info = env.step(bad)
    assert terminated and info["forbidden"] and reward == env.forbidden_reward
    with pytest.raises(InputError, match="episode is over"):
        env.step(0)
    env.reset()
    assert env.line.env.now == 0.0  # a fresh line


@pytest.mark.parametrize("mode", ["indexed", "continuous"])
def test_a_strategy_learned_on_the_line_is_near_the_time_optimum(mode):
    t = timing(mode, c=2)
    env = AssemblyLineEnv(2, PRODUCT, t)
    learned = train_on_line(
        env, LearnerConfig(preset="paper", agents="multi", objective="time", episodes=2500, seed=1)
    )
    space = state_space(PRODUCT, 2)
    ev = evaluate_timed(space, learned.actions, t)
    opt = solve_time(PRODUCT, 2, t).optimal_mean_seconds
    assert ev.gap(opt) is not None and ev.gap(opt) <= 0.01
    assert learned.steps > 10_000 and learned.simulated_hours > 5
