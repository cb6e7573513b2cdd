"""The compiled vector environment against Gymnasium's SyncVectorEnv over the scalar one."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import learning  # noqa: E402,F401  (registers the id)
from learning.envs import ENV_ID  # noqa: E402
from learning.vector_env import AssemblyCellVectorEnv  # noqa: E402
from sbc.kernel.errors import CellError, ConfigError, InputError  # noqa: E402
from tests.conftest import make_product  # noqa: E402


def small4():
    return make_product(4, ["2 after 1", "3 after 1", "4 after all"], "small4")


def test_make_vec_uses_the_vector_entry_point():
    envs = gym.make_vec(ENV_ID, num_envs=5, tls=3)
    assert isinstance(envs.unwrapped, AssemblyCellVectorEnv)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert envs.single_action_space == gym.spaces.Discrete(4)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (5, 11) and obs.dtype == np.int64
    assert info["action_mask"].shape == (5, 4) and info["action_mask"].dtype == np.int8
    assert obs in envs.observation_space
    explicit = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", tls=1)
    assert isinstance(explicit.unwrapped, AssemblyCellVectorEnv)


@pytest.mark.parametrize(
    ("product_fn", "tls", "max_cycles", "steps"),
    [(None, 3, 1000, 700), (small4, 2, 9, 700), (small4, 1, 5, 300)],
)
def test_same_steps_as_sync_vector_env(product_fn, tls, max_cycles, steps, monkeypatch):
    """Value for value: observations, rewards, flags, info (masks and _masks), with
    actions that are mostly permitted, sometimes forbidden, over many buffer refills."""
    import learning.vector_env as V

    monkeypatch.setattr(V, "BUFFER", 16)  # refill every few steps
    kw = {"tls": tls, "product": product_fn() if product_fn else None, "max_cycles": max_cycles}
    num = 7
    fast = AssemblyCellVectorEnv(num_envs=num, forbidden_reward=-3.0, **kw)
    sync = gym.make_vec(
        ENV_ID, num_envs=num, vectorization_mode="sync", forbidden_reward=-3.0, **kw
    )
    chooser = np.random.default_rng(5)
    out_f, out_s = fast.reset(seed=123), sync.reset(seed=123)
    ends = {"term": 0, "trunc": 0, "forbidden": 0}
    for _ in range(steps):
        (obs_f, info_f), (obs_s, info_s) = (out_f[0], out_f[-1]), (out_s[0], out_s[-1])
        if len(out_f) == 5:
            obs_f, rew_f, term_f, trunc_f, info_f = out_f
            obs_s, rew_s, term_s, trunc_s, info_s = out_s
            assert np.array_equal(rew_f, rew_s) and rew_f.dtype == rew_s.dtype
            assert np.array_equal(term_f, term_s) and np.array_equal(trunc_f, trunc_s)
            ends["term"] += int(term_f.sum())
            ends["trunc"] += int(trunc_f.sum())
            if "forbidden" in info_f:
                ends["forbidden"] += int((info_f["forbidden"] & info_f["_forbidden"]).sum())
        assert np.array_equal(obs_f, obs_s)
        for key in ("action_mask", "cycles", "forbidden", "new_part"):
            assert (key in info_f) == (key in info_s), key
            if key in info_s:
                assert np.array_equal(info_f["_" + key], info_s["_" + key]), key
                assert np.array_equal(info_f[key], info_s[key]), key
        mask = info_f["action_mask"]
        acts = np.array([chooser.choice(np.flatnonzero(row)) for row in mask])
        wild = chooser.random(num) < 0.03
        acts[wild] = chooser.integers(0, tls + 1, size=int(wild.sum()))
        out_f, out_s = fast.step(acts), sync.step(acts)
    assert steps > 10 * V.BUFFER  # every sub-environment's buffer was refilled many times
    if product_fn is not None:
        assert all(ends.values()), ends


def test_seed_list_and_unseeded_reset_continue_like_sync():
    fast = AssemblyCellVectorEnv(num_envs=3, tls=2)
    sync = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="sync", tls=2)
    assert np.array_equal(fast.reset(seed=[4, 9, 4])[0], sync.reset(seed=[4, 9, 4])[0])
    for _ in range(5):
        fast.step(np.zeros(3, dtype=np.int64))
        sync.step(np.zeros(3, dtype=np.int64))
    assert np.array_equal(fast.reset()[0], sync.reset()[0])  # the generators go on
    first = fast.reset(seed=[4, 9, 4])[0]
    assert np.array_equal(first[0], first[2])


def test_bad_input_is_a_one_line_error():
    for kwargs, error in (
        ({"num_envs": 0}, ConfigError),
        ({"num_envs": True}, ConfigError),
        ({"render_mode": "ansi"}, ConfigError),
        ({"tls": 9}, CellError),
        ({"max_cycles": 0}, ConfigError),
    ):
        with pytest.raises(error) as exc:
            AssemblyCellVectorEnv(**kwargs)
        assert "\n" not in str(exc.value)
    envs = AssemblyCellVectorEnv(num_envs=2, tls=2)
    with pytest.raises(InputError, match="reset"):
        envs.step(np.zeros(2, dtype=np.int64))
    envs.reset(seed=0)
    for bad in ([0, 3], [0], [0.0, 1.0], [-1, 0]):
        with pytest.raises(InputError, match="0..2"):
            envs.step(np.array(bad))
    with pytest.raises(InputError, match="seed"):
        envs.reset(seed=[1, 2, 3])
    # a refused step changed nothing: the next one is the first step of the episode
    obs, *_ = envs.step(np.zeros(2, dtype=np.int64))
    fresh = AssemblyCellVectorEnv(num_envs=2, tls=2)
    fresh.reset(seed=0)
    assert np.array_equal(obs, fresh.step(np.zeros(2, dtype=np.int64))[0])


def test_outputs_are_fresh_arrays():
    envs = AssemblyCellVectorEnv(num_envs=2, tls=2)
    obs, _ = envs.reset(seed=1)
    kept = obs.copy()
    obs[:] = 99
    obs2, *_ = envs.step(np.zeros(2, dtype=np.int64))
    assert not np.shares_memory(obs, obs2)
    assert np.array_equal(obs2[:, 3], kept[:, 2])
