"""The management component's rules on hand-made states, and the kernel's agreement."""

from __future__ import annotations

import numpy as np
import pytest

from learning.config import LearnerConfig
from learning.management import Management, Selection
from learning.trainer import Learner
from sbc.kernel.errors import ConfigError


def test_decompose_gives_each_agent_its_tl():
    m = Management(n_parts=3, agents=3)
    state = (1, 0, 0, 2, 0, 3)
    assert m.decompose(state) == [(1, 0, 0, 2), (1, 0, 0, 0), (1, 0, 0, 3)]


def test_pick_place_wins_over_none_and_highest_index_wins():
    m = Management(n_parts=8, agents=3)
    assert m.select([0, 0, 0]) == Selection(env_action=0, agent=0)
    assert m.select([1, 0, 0]) == Selection(env_action=1, agent=1)
    assert m.select([1, 1, 0]) == Selection(env_action=2, agent=2)
    assert m.select([1, 0, 1]) == Selection(env_action=3, agent=3)
    assert m.select([0, 1, 1]) == Selection(env_action=3, agent=3)


def test_reward_goes_only_to_the_selected_agent():
    m = Management(n_parts=8, agents=3)
    assert m.route_reward(Selection(2, 2), 1.0) == [None, 1.0, None]
    assert m.route_reward(Selection(3, 3), 0.0) == [None, None, 0.0]


def test_none_case_readings():
    none = Selection(0, 0)
    assert Management(8, 4).route_reward(none, 0.0) == [None] * 4  # the default: nobody
    assert Management(8, 4, "all").route_reward(none, 0.0) == [0.0] * 4
    assert Management(8, 4, "last").route_reward(none, 0.0) == [None, None, None, 0.0]
    routed = Management(8, 4, "random").route_reward(none, 0.0, np.random.default_rng(0))
    assert routed.count(0.0) == 1 and routed.count(None) == 3
    with pytest.raises(ConfigError, match="none_step"):
        Management(8, 4, "everyone")


def test_kernel_strategy_is_management_over_agents(module):
    """The compiled derived strategy equals Management.select over the agents' actions."""
    c = 3
    learner = Learner.create(
        module, c, LearnerConfig(preset="paper", agents="multi", episodes=5000, curve_points=1)
    )
    learner.train()
    mgmt = Management(module.n_parts, c)
    rng = np.random.default_rng(0)
    from learning.counting import feasible_masks

    masks = feasible_masks(module)[:-1]
    agreed = 0
    for _ in range(3000):
        mask = int(rng.choice(masks))
        belt = [int(x) for x in rng.integers(0, 9, size=c)]
        actions = [learner.agent_action(i + 1, mask, belt[i]) for i in range(c)]
        assert learner.action(mask, belt) == mgmt.select(actions).env_action
        agreed += any(actions)
    assert agreed > 100  # the test saw Pick&Place proposals, not only None
