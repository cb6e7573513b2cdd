"""The Gymnasium adapter: official checker, rules, seeding, rendering, kernel equivalence,
and the Q-learning example."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import learning  # noqa: E402,F401  (registers the id)
from learning import kernel as K  # noqa: E402
from learning.envs import ENV_ID  # noqa: E402
from learning.gym_env import AssemblyCellEnv  # noqa: E402
from learning.model import DEFAULT_MAX_CYCLES, FORBIDDEN_REWARD  # noqa: E402
from sbc.kernel.errors import CellError, ConfigError, InputError, ProductError  # noqa: E402
from tests.conftest import make_product  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def small4():
    return make_product(4, ["2 after 1", "3 after 1", "4 after all"], "small4")


# -- registration and the official checker ---------------------------------------------------
def test_make_after_import_learning():
    env = gym.make(ENV_ID, tls=3)
    obs, info = env.reset(seed=0)
    assert env.spec.id == "sbc/AssemblyCell-v0"
    assert env.unwrapped.model.n_parts == 8  # the default product
    assert env.action_space == gym.spaces.Discrete(4)
    assert list(env.observation_space.nvec) == [9] * 11
    assert obs.shape == (11,) and info["action_mask"].dtype == np.int8
    assert env.unwrapped.max_cycles == DEFAULT_MAX_CYCLES
    assert env.unwrapped.forbidden_reward == FORBIDDEN_REWARD


@pytest.mark.parametrize("tls", [1, 3])
@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
def test_check_env(tls, render_mode):
    env = gym.make(ENV_ID, tls=tls, render_mode=render_mode).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker reports problems as warnings too
        check_env(env)


def run_python(code: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_import_learning_is_cheap():
    alone = "import sys, learning; print('numba' in sys.modules, 'gymnasium' in sys.modules)"
    assert run_python(alone) == "False False"
    code = (
        "import sys, gymnasium, learning;"
        "print('numba' in sys.modules, 'learning.gym_env' in sys.modules,"
        " 'sbc/AssemblyCell-v0' in gymnasium.registry)"
    )
    assert run_python(code) == "False False True"
    any_order = (
        "import learning.gym_env, gymnasium; print('sbc/AssemblyCell-v0' in gymnasium.registry)"
    )
    assert run_python(any_order) == "True"


def test_import_learning_without_gymnasium():
    code = "import sys; sys.modules['gymnasium'] = None; import learning; print('ok')"
    assert run_python(code) == "ok"


# -- constructor input ------------------------------------------------------------------------
def test_product_as_object_and_toml_path(tmp_path):
    env = AssemblyCellEnv(tls=2, product=small4())
    assert env.model.n_parts == 4 and list(env.observation_space.nvec) == [5] * 6
    toml = tmp_path / "p.toml"
    toml.write_text(
        '[product]\nname = "two"\nrules = ["2 after 1"]\n'
        "[[parts]]\nnumber = 1\n[[parts]]\nnumber = 2\n",
        encoding="utf-8",
    )
    for path in (toml, str(toml)):
        assert AssemblyCellEnv(product=path).model.n_parts == 2


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"tls": 0}, CellError),
        ({"tls": "3"}, CellError),
        ({"tls": 9}, CellError),
        ({"product": 42}, ConfigError),
        ({"product": "/nonexistent/product.toml"}, ProductError),
        ({"max_cycles": 0}, ConfigError),
        ({"max_cycles": True}, ConfigError),
        ({"max_cycles": 2.5}, ConfigError),
        ({"forbidden_reward": float("-inf")}, ConfigError),
        ({"forbidden_reward": 0.0}, ConfigError),
        ({"forbidden_reward": "bad"}, ConfigError),
        ({"render_mode": "human"}, ConfigError),
    ],
)
def test_bad_constructor_input(kwargs, error):
    with pytest.raises(error) as exc:
        AssemblyCellEnv(**kwargs)
    assert "\n" not in str(exc.value)


def test_bad_step_calls():
    env = AssemblyCellEnv(tls=3)
    with pytest.raises(InputError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    for bad in (4, -1, 1.5, "1"):
        with pytest.raises(InputError, match="0..3"):
            env.step(bad)
    env.step(np.int64(0))  # numpy integers from action_space.sample() are fine
    env.reset(seed=0)
    while True:
        *_, term, trunc, _ = env.step(1)  # an empty or unmountable TL ends it soon
        if term or trunc:
            break
    with pytest.raises(InputError, match="reset"):
        env.step(0)


# -- rules: forbidden, completion, truncation -------------------------------------------------
def test_forbidden_action_terminates_with_configured_penalty():
    env = AssemblyCellEnv(tls=3, forbidden_reward=-5.0)
    obs, info = env.reset(seed=1)
    forbidden = [a for a in range(1, 4) if not info["action_mask"][a]]
    assert forbidden  # the empty assembly accepts only part 1
    obs2, reward, term, trunc, info2 = env.step(forbidden[0])
    assert (reward, term, trunc) == (-5.0, True, False)
    assert np.array_equal(obs, obs2)  # the state stays unchanged
    assert info2["forbidden"] and "rule" in info2["reason"]


def test_completion_rewards_one_and_terminates():
    env = AssemblyCellEnv(tls=2, product=small4())
    obs, info = env.reset(seed=3)
    total, steps = 0.0, 0
    while True:
        # pick whenever some TL is permitted (the highest TL first), else wait
        permitted = np.flatnonzero(info["action_mask"][1:])
        action = int(permitted[-1]) + 1 if permitted.size else 0
        obs, reward, term, trunc, info = env.step(action)
        total += float(reward)
        steps += 1
        assert not info["forbidden"] and not trunc
        if term:
            break
        assert reward == 0.0
    assert total == 1.0 and list(obs[:4]) == [1, 2, 3, 4] and info["cycles"] == steps


def test_truncation_at_the_cycle_cap():
    env = AssemblyCellEnv(tls=1, max_cycles=3)
    env.reset(seed=0)
    flags = [env.step(0)[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]


# -- seeding ---------------------------------------------------------------------------------
def rollout(env, seed, steps=50):
    obs, _ = env.reset(seed=seed)
    trace = [obs.tolist()]
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(0)
        trace.append(obs.tolist())
    return trace


def test_same_seed_same_episode_other_seed_other_episode():
    a, b = AssemblyCellEnv(tls=3), AssemblyCellEnv(tls=3)
    assert rollout(a, 7) == rollout(b, 7)
    assert rollout(a, 7) != rollout(a, 8)


def test_draws_go_through_np_random():
    env = AssemblyCellEnv(tls=3)
    obs, _ = env.reset(seed=11)
    mirror = np.random.default_rng(11)  # what gymnasium seeds np_random with
    assert obs[8:].tolist() == mirror.integers(0, 9, size=3).tolist()
    for _ in range(20):
        obs, *_ = env.step(0)
        assert obs[8] == mirror.integers(0, 9)


# -- rendering ------------------------------------------------------------------------------
def test_render_ansi_and_rgb_array():
    env = AssemblyCellEnv(tls=3, render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert text.startswith("station") and "belt" in text and "cycle 0/1000" in text
    env = AssemblyCellEnv(tls=3, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    env.step(1)  # forbidden or not, the picture changes (belt or status strip)
    assert not np.array_equal(img, env.render())
    quiet = AssemblyCellEnv(tls=1)
    quiet.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert quiet.render() is None


# -- the adapter and the compiled kernel agree step by step ----------------------------------
def kernel_state(mask: int, tls: np.ndarray, n: int) -> list[int]:
    return [p + 1 if mask >> p & 1 else 0 for p in range(n)] + [int(x) for x in tls]


@pytest.mark.parametrize(
    ("product_fn", "tls", "max_cycles"),
    [(None, 3, DEFAULT_MAX_CYCLES), (small4, 2, 12), (small4, 1, 8)],
)
def test_adapter_matches_kernel_for_1000_random_steps(product_fn, tls, max_cycles):
    product = product_fn() if product_fn else None
    env = AssemblyCellEnv(tls=tls, product=product, max_cycles=max_cycles, forbidden_reward=-2.0)
    n = env.model.n_parts
    prereq = np.array(env.model.product.prerequisite_masks, dtype=np.int64)
    full = (1 << n) - 1
    seed = 2024
    mirror = np.random.default_rng(seed)  # predicts the adapter's draws independently
    actions = np.random.default_rng(99)
    obs, info = env.reset(seed=seed)
    ends = {"complete": 0, "forbidden": 0, "truncated": 0}

    def start():
        tls_k = mirror.integers(0, n + 1, size=tls).astype(np.int64)
        assert obs.tolist() == kernel_state(0, tls_k, n)
        return 0, tls_k, 0

    mask, belt, cycles = start()
    for _ in range(1000):
        expected_mask = [1] + [int(K.permitted(int(belt[k]), mask, prereq)) for k in range(tls)]
        assert info["action_mask"].tolist() == expected_mask
        if actions.random() < 0.8:  # mostly permitted actions, so episodes get somewhere
            a = int(actions.choice(np.flatnonzero(info["action_mask"])))
        else:
            a = int(actions.integers(0, tls + 1))
        obs, reward, term, trunc, info = env.step(a)
        new_part = int(mirror.integers(0, n + 1))
        mask, k_reward, status = K.env_step(mask, belt, a, new_part, prereq, full)
        cycles += 1
        assert obs.tolist() == kernel_state(mask, belt, n)
        assert reward == {0: k_reward, 1: k_reward, 2: -2.0}[status]
        assert term == (status != 0)
        assert trunc == (status == 0 and cycles >= max_cycles)
        if term or trunc:
            ends["forbidden" if status == 2 else "complete" if status == 1 else "truncated"] += 1
            obs, info = env.reset()
            mask, belt, cycles = start()
    if product_fn is not None:  # the small product reaches every kind of episode end
        assert all(ends.values()), ends


# -- the documented example -------------------------------------------------------------------
def load_example():
    path = ROOT / "examples" / "gym_qlearning.py"
    spec = importlib.util.spec_from_file_location("gym_qlearning", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while executing it
    spec.loader.exec_module(module)
    return module


def test_example_learns_a_valid_strategy():
    example = load_example()
    product = example.small_product()
    result = example.main(episodes=1500, verbose=False)
    assert result.success == pytest.approx(1.0, abs=1e-9)  # exact success probability
    assert result.states == len(result.strategy) > 0
    env = AssemblyCellEnv(tls=2, product=product)
    for state, action in result.strategy.items():
        assert env.model.forbidden_reason(state, action) is None
    assert result.gap < 0.05  # close to the exact optimum already


def test_vector_env_autoresets():
    envs = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="sync", tls=2)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (3, 10) and info["action_mask"].shape == (3, 3)
    ended = 0
    for _ in range(300):  # the highest permitted action: episodes complete and restart
        obs, reward, term, trunc, info = envs.step(info["action_mask"].cumsum(1).argmax(1))
        ended += int(term.sum())
        assert set(reward.tolist()) <= {0.0, 1.0}
    envs.close()
    assert ended > 0


# -- the fast path: chunked draws, cached arrays ---------------------------------------------
@pytest.mark.parametrize("high", [2, 9, 17])
def test_chunked_draws_equal_one_draw_per_step(high):
    from learning.cell_tables import DRAW_CHUNK, DrawBuffer

    buf, rng, mirror = DrawBuffer(high), np.random.default_rng(5), np.random.default_rng(5)
    got = [buf.next(rng) for _ in range(3 * DRAW_CHUNK + 7)]
    assert got == [int(mirror.integers(0, high)) for _ in got]


def test_replacing_np_random_drops_the_values_drawn_ahead():
    env = AssemblyCellEnv(tls=3)
    env.reset(seed=0)
    env.step(0)
    env.np_random = np.random.default_rng(42)
    obs, *_ = env.step(0)
    assert obs[8] == np.random.default_rng(42).integers(0, 9)
    env.reset(seed=3)  # a seeded reset starts the documented stream again
    assert env.reset(seed=3)[0][8:].tolist() == np.random.default_rng(3).integers(0, 9, 3).tolist()


def test_returned_arrays_are_fresh_and_writable():
    env = AssemblyCellEnv(tls=2, product=small4())
    obs, info = env.reset(seed=1)
    kept = obs.copy()
    obs[:] = 99
    info["action_mask"][:] = 0
    again, info2 = env.reset(seed=1)  # the same state: the cached arrays are untouched
    assert again.tolist() == kept.tolist() and info2["action_mask"][0] == 1
    assert env.action_masks() is not info2["action_mask"]


def test_forbidden_reasons_are_the_models():
    env = AssemblyCellEnv(tls=3)
    chooser = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    seen = set()
    for _ in range(400):
        a = int(chooser.integers(0, 4))
        before = tuple(obs.tolist())
        obs, _, term, trunc, info = env.step(a)
        if info["forbidden"]:
            assert info["reason"] == env.model.forbidden_reason(before, a)
            seen.add(info["reason"].split("(")[-1])
        if term or trunc:
            obs, _ = env.reset()
    assert {"rule 6)", "precedence, rules 1-4)"} <= seen, seen


def test_products_too_large_to_enumerate_step_like_the_model():
    """24 loosely ruled parts: more feasible assemblies than can be enumerated; the
    environment builds nothing per assembly up front and steps as CellModel does."""
    from learning.families import make_family
    from learning.vector_env import AssemblyCellVectorEnv

    product = make_family("loose", 24)
    env = AssemblyCellEnv(tls=4, product=product)
    model, mirror, chooser = env.model, np.random.default_rng(8), np.random.default_rng(1)
    obs, info = env.reset(seed=8)
    state = model.make_state(0, mirror.integers(0, 25, size=4))
    for _ in range(300):
        assert tuple(obs.tolist()) == state
        assert info["action_mask"].tolist() == model.permitted_actions(state).tolist()
        a = int(chooser.choice(np.flatnonzero(info["action_mask"])))
        obs, reward, term, trunc, info = env.step(a)
        result = model.step(state, a, int(mirror.integers(0, 25)))
        state = result.state
        assert (reward, term) == (1.0 if result.completed else 0.0, result.terminated)
        if term or trunc:
            obs, info = env.reset()
            state = model.make_state(0, mirror.integers(0, 25, size=4))
    vec = AssemblyCellVectorEnv(num_envs=2, tls=4, product=product)
    first, vinfo = vec.reset(seed=[8, 8])
    env.reset(seed=8)
    assert first[1].tolist() == env.reset(seed=8)[0].tolist()
    assert vinfo["action_mask"][0].tolist() == env.action_masks().tolist()
