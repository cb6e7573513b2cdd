"""The PettingZoo adapter: official API and seed tests, management routing, kernel
equivalence."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test  # noqa: E402
from pettingzoo.test.state_test import test_parallel_env as check_state  # noqa: E402

from learning import kernel as K  # noqa: E402
from learning.management import Management  # noqa: E402
from learning.model import FORBIDDEN_REWARD  # noqa: E402
from learning.pettingzoo_env import AssemblyCellParallelEnv, env, parallel_env  # noqa: E402
from sbc.kernel.errors import CellError, ConfigError, InputError  # noqa: E402
from tests.conftest import make_product  # noqa: E402


def small4():
    return make_product(4, ["2 after 1", "3 after 1", "4 after all"], "small4")


# -- official tests ----------------------------------------------------------------------------
def test_parallel_api_test():
    parallel_api_test(AssemblyCellParallelEnv(tls=3), num_cycles=1000)


def test_parallel_seed_test():
    parallel_seed_test(lambda: AssemblyCellParallelEnv(tls=3), num_cycles=500)


def test_state_and_aec_form():
    check_state(AssemblyCellParallelEnv(tls=3))
    # the AEC wrapper warns that the empty start observation is all zeros: it is
    with pytest.warns(UserWarning, match="all zeros"):
        api_test(env(tls=3), num_cycles=300)


# -- construction --------------------------------------------------------------------------
def test_defaults_agents_and_spaces():
    e = AssemblyCellParallelEnv(tls=3)
    assert e.possible_agents == ["tl_1", "tl_2", "tl_3"] and e.agents == []
    assert isinstance(e.management, Management)
    assert e.max_cycles == 1000 and e.forbidden_reward == FORBIDDEN_REWARD
    for a in e.possible_agents:
        assert list(e.observation_space(a).nvec) == [9] * 9
        assert e.action_space(a).n == 2
        assert e.observation_space(a) is e.observation_space(a)
    obs, infos = e.reset(seed=0)
    assert e.agents == e.possible_agents
    full = e.state()
    for i, a in enumerate(e.agents):
        assert obs[a].tolist() == full[:8].tolist() + [full[8 + i]]
        assert infos[a]["action_mask"].dtype == np.int8
    assert isinstance(parallel_env(tls=2), AssemblyCellParallelEnv)


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"tls": 0}, CellError),
        ({"product": 3.0}, ConfigError),
        ({"max_cycles": -1}, ConfigError),
        ({"forbidden_reward": float("nan")}, ConfigError),
        ({"render_mode": "human"}, ConfigError),
    ],
)
def test_bad_constructor_input(kwargs, error):
    with pytest.raises(error):
        AssemblyCellParallelEnv(**kwargs)


def test_bad_step_calls():
    e = AssemblyCellParallelEnv(tls=2)
    with pytest.raises(InputError, match="reset"):
        e.step({})
    e.reset(seed=0)
    with pytest.raises(InputError, match="no action"):
        e.step({"tl_1": 0})
    with pytest.raises(InputError, match="unknown"):
        e.step({"tl_1": 0, "tl_2": 0, "tl_9": 0})
    with pytest.raises(InputError, match="0 or 1"):
        e.step({"tl_1": 2, "tl_2": 0})


# -- the management inside -----------------------------------------------------------------
def reset_until(e, predicate, seed=0):
    """Reset with successive seeds until the start state satisfies ``predicate``."""
    while True:
        obs, infos = e.reset(seed=seed)
        if predicate(e.state()):
            return obs, infos
        seed += 1


def test_highest_proposing_agent_wins_and_alone_learns():
    # no rules: every non-empty TL can be mounted, so two proposals are both permitted
    e = AssemblyCellParallelEnv(tls=3, product=make_product(3, []))
    reset_until(e, lambda s: s[3] and s[4] and s[5] and len({s[3], s[4]}) == 2)
    before = e.state()
    obs, rewards, terms, truncs, infos = e.step({"tl_1": 1, "tl_2": 1, "tl_3": 0})
    assert {a: i["env_action"] for a, i in infos.items()} == dict.fromkeys(e.possible_agents, 2)
    assert e.state()[before[4] - 1] == before[4]  # tl_2's part was mounted
    assert [infos[a]["learns"] for a in e.possible_agents] == [False, True, False]
    assert set(rewards.values()) == {0.0} and not any(terms.values())


def test_none_forwarded_nobody_learns_by_default_and_everyone_with_all():
    for none_step, learns in (("nobody", False), ("all", True)):
        e = AssemblyCellParallelEnv(tls=3, none_step=none_step)
        e.reset(seed=0)
        _, rewards, _, _, infos = e.step(dict.fromkeys(e.agents, 0))
        assert all(i["learns"] is learns and i["env_action"] == 0 for i in infos.values())
        assert set(rewards.values()) == {0.0}


def test_forbidden_selection_penalises_the_selected_agent_and_ends_for_all():
    e = AssemblyCellParallelEnv(tls=3, forbidden_reward=-3.0)
    _, infos = reset_until(e, lambda s: s[8 + 2] != 1)  # tl_3 holds no base plate
    assert infos["tl_3"]["action_mask"].tolist() == [1, 0]
    _, rewards, terms, truncs, infos = e.step({"tl_1": 0, "tl_2": 1, "tl_3": 1})
    assert rewards == {"tl_1": 0.0, "tl_2": 0.0, "tl_3": -3.0}
    assert [infos[a]["learns"] for a in e.possible_agents] == [False, False, True]
    assert all(terms.values()) and not any(truncs.values())
    assert e.agents == []


def test_completion_and_truncation_end_the_episode_for_all():
    e = AssemblyCellParallelEnv(tls=2, product=small4())
    obs, infos = e.reset(seed=5)
    while e.agents:
        acts = {a: int(infos[a]["action_mask"][1]) for a in e.agents}  # propose if permitted
        obs, rewards, terms, truncs, infos = e.step(acts)
    assert all(terms.values()) and e.state()[:4].tolist() == [1, 2, 3, 4]
    assert sum(rewards.values()) == 1.0 and [i["learns"] for i in infos.values()].count(True) == 1
    e = AssemblyCellParallelEnv(tls=2, max_cycles=2)
    e.reset(seed=0)
    e.step(dict.fromkeys(e.agents, 0))
    _, _, terms, truncs, _ = e.step(dict.fromkeys(e.agents, 0))
    assert all(truncs.values()) and not any(terms.values()) and e.agents == []


def test_render():
    e = AssemblyCellParallelEnv(tls=3, render_mode="ansi")
    e.reset(seed=0)
    assert e.render().startswith("station")
    e = AssemblyCellParallelEnv(tls=3, render_mode="rgb_array")
    e.reset(seed=0)
    assert e.render().dtype == np.uint8
    e = AssemblyCellParallelEnv(tls=3)
    e.reset(seed=0)
    assert e.render() is None


# -- the adapter and the compiled kernel agree step by step --------------------------------
@pytest.mark.parametrize(("product_fn", "tls", "max_cycles"), [(None, 3, 1000), (small4, 2, 12)])
def test_adapter_matches_kernel_for_1000_random_steps(product_fn, tls, max_cycles):
    product = product_fn() if product_fn else None
    e = AssemblyCellParallelEnv(tls=tls, product=product, max_cycles=max_cycles)
    n = e.model.n_parts
    prereq = np.array(e.model.product.prerequisite_masks, dtype=np.int64)
    full = (1 << n) - 1
    seed = 77
    mirror = np.random.default_rng(seed)  # predicts the adapter's draws independently
    choose = np.random.default_rng(5)
    obs, infos = e.reset(seed=seed)
    ends = {0: 0, 1: 0, 2: 0}

    def start():
        belt = mirror.integers(0, n + 1, size=tls).astype(np.int64)
        return 0, belt, 0

    mask, belt, cycles = start()
    for _ in range(1000):
        # every agent sees the assembly and its own TL
        for i, a in enumerate(e.agents):
            expect = [p + 1 if mask >> p & 1 else 0 for p in range(n)] + [int(belt[i])]
            assert obs[a].tolist() == expect
            assert infos[a]["action_mask"].tolist() == [
                1,
                int(K.permitted(int(belt[i]), mask, prereq)),
            ]
        acts = {}
        for a in e.agents:
            if choose.random() < 0.85:
                acts[a] = int(choose.random() < 0.5 and infos[a]["action_mask"][1])
            else:
                acts[a] = int(choose.integers(0, 2))
        proposing = [i + 1 for i, a in enumerate(e.possible_agents) if acts[a] == 1]
        env_action = max(proposing, default=0)  # the management rule, restated
        live = list(e.agents)
        obs, rewards, terms, truncs, infos = e.step(acts)
        mask, k_reward, status = K.env_step(
            mask, belt, env_action, int(mirror.integers(0, n + 1)), prereq, full
        )
        cycles += 1
        reward = FORBIDDEN_REWARD if status == 2 else k_reward
        for i, a in enumerate(live):
            assert infos[a]["env_action"] == env_action
            learns = env_action == i + 1  # None forwarded: nobody learns (default)
            assert infos[a]["learns"] == learns
            assert rewards[a] == (reward if learns else 0.0)
            assert terms[a] == (status != 0)
            assert truncs[a] == (status == 0 and cycles >= max_cycles)
        if not e.agents:
            ends[status] += 1
            obs, infos = e.reset()
            mask, belt, cycles = start()
    if product_fn is not None:
        assert all(ends.values()), ends
