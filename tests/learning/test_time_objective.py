"""The time-aware model's exact solver and evaluator, and learning seconds per module."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from control_models.baseline import GreedyStrategy
from control_models.strategy import table_from_policy
from learning.config import LearnerConfig
from learning.exact import evaluate_actions
from learning.solver import solve
from learning.time_exact import evaluate_timed, long_run
from learning.time_solver import solve_time
from learning.trainer import Learner
from sbc.kernel.errors import ConfigError
from sbc.kernel.mdp import dense_actions, state_space
from sbc.kernel.smdp import TimedCellModel
from sbc.kernel.timing import BeltClock, CellTiming, TaskTimes, uniform_timing
from tests.conftest import make_product


def timing_of(n, c, mode="indexed", cycle=1.0):
    """Pick&Place 2.5 s from TL 1, 0.4 s more per TL; from home 3 s; stop 0.5 s."""
    pp = np.stack([np.full((c, n), 2.5), np.full((c, n), 3.0)])
    pp[0] += np.arange(c)[:, None] * 0.4
    return CellTiming(BeltClock(mode, cycle), TaskTimes(pp, np.full(n, 0.5)), "test")


def greedy_actions(product, c):
    space = state_space(product, c)
    return dense_actions(
        space, table_from_policy(product, c, GreedyStrategy(product, c).action_for)
    )


def brute_force_values(product, c, timing, sweeps=4000):
    """Value iteration on TimedCellModel, one state vector at a time (the reference)."""
    model = TimedCellModel(product, c, timing)
    space = state_space(product, c)
    states = space.states(np.arange(space.size))
    index = {s: i for i, s in enumerate(states)}
    m = product.n_parts + 1
    succ = {}
    for s in states:
        if model.is_target(s):
            continue
        for a in np.flatnonzero(model.permitted_actions(s)):
            st = model.step_time(s, int(a))
            nxt = [
                model.timed_step(s, int(a), new)
                for new in itertools.product(range(m), repeat=st.shifts)
            ]
            succ[s, int(a)] = (st.seconds, [None if x.completed else index[x.state] for x in nxt])
    v = np.zeros(len(states))
    for _ in range(sweeps):
        new = v.copy()
        for i, s in enumerate(states):
            opts = [sec + np.mean([0.0 if j is None else v[j] for j in js])
                    for (ss, _a), (sec, js) in succ.items() if ss == s]  # fmt: skip
            if opts:
                new[i] = min(opts)
        if np.max(np.abs(new - v)) < 1e-11:
            break
        v = new
    return v[: space.belts].mean()


@pytest.mark.parametrize(("mode", "cycle"), [("indexed", 1.0), ("continuous", 1.0)])
def test_solver_matches_brute_force_value_iteration(mode, cycle):
    product = make_product(2, ["2 after 1"])
    timing = timing_of(2, 2, mode, cycle)
    assert solve_time(product, 2, timing).optimal_mean_seconds == pytest.approx(
        brute_force_values(product, 2, timing), rel=1e-9
    )


def test_unit_durations_are_the_cycle_problem(module):
    timing = uniform_timing(8, 3, 0.0, 1.0)  # every step one second, one shift
    assert solve_time(module, 3, timing).optimal_mean_seconds == pytest.approx(
        solve(module, 3).optimal_mean_cycles, rel=1e-10
    )
    space = state_space(module, 3)
    g = greedy_actions(module, 3)
    timed, plain = evaluate_timed(space, g, timing), evaluate_actions(space, g)
    assert timed.mean_seconds == pytest.approx(plain.mean_cycles, rel=1e-12)
    assert timed.mean_cycles == pytest.approx(plain.mean_cycles, rel=1e-12)
    assert timed.success_probability == pytest.approx(plain.success_probability, abs=1e-12)
    assert timed.reachable_states == plain.reachable_states


@pytest.mark.parametrize(
    ("mode", "cycle"), [("indexed", 1.0), ("continuous", 1.0), ("continuous", 0.6)]
)
def test_the_optimum_is_attained_and_never_beaten(mode, cycle):
    product = make_product(3, ["2 after 1", "3 after 1"])
    c = 3
    timing = timing_of(3, c, mode, cycle)
    space = state_space(product, c)
    opt = solve_time(product, c, timing)
    ev = evaluate_timed(space, opt.actions, timing)
    assert ev.always_succeeds
    assert ev.mean_seconds == pytest.approx(opt.optimal_mean_seconds, rel=1e-9)
    for other in (greedy_actions(product, c), solve(product, c).policy.ravel().astype(np.int64)):
        assert evaluate_timed(space, other, timing).mean_seconds >= opt.optimal_mean_seconds * (
            1 - 1e-12
        )
    assert 0 < ev.robot_utilisation < 1


def test_time_optimum_prefers_the_nearer_copy():
    # part 1 on TL 1 and TL 3: the optimum takes the faster TL 1, greedy the TL 3
    product = make_product(2, ["2 after 1"])
    timing = timing_of(2, 3, "indexed", 1.0)
    opt = solve_time(product, 3, timing)
    assert (
        opt.action(0b01, (2, 0, 2)) == 1
        and GreedyStrategy(product, 3).action_for((1, 0, 2, 0, 2)) == 3
    )


def test_long_run_carries_the_belt_over():
    product = make_product(2, ["2 after 1"])
    space = state_space(product, 3)
    g = greedy_actions(product, 3)
    # a continuous belt flushed by the last step (>= c shifts): every module starts
    # with a uniform belt, so the long run is the per-episode figure
    flush = timing_of(2, 3, "continuous", 0.5)
    assert long_run(space, g, flush).mean_seconds == pytest.approx(
        evaluate_timed(space, g, flush).mean_seconds, rel=1e-9
    )
    # an indexed belt keeps two TLs: the long run differs, and is checked against a
    # plain forward simulation of many modules
    idx = timing_of(2, 3, "indexed", 1.0)
    lr = long_run(space, g, idx)
    assert lr.mean_seconds > evaluate_timed(space, g, idx).mean_seconds  # a TL left empty
    model = TimedCellModel(product, 3, idx)
    table = dict(zip(space.states(np.arange(space.size)), g.tolist(), strict=True))
    rng = np.random.default_rng(3)
    belt = tuple(int(x) for x in rng.integers(0, 3, 3))
    times = []
    for _ in range(6000):
        s, t = (0, 0, *belt), 0.0
        while True:
            a = table[s]
            out = model.timed_step(s, a, [int(x) for x in rng.integers(0, 3, 1)])
            t += out.time.seconds
            s = out.state
            if out.completed:
                belt = s[2:]
                break
        times.append(t)
    assert abs(np.mean(times) - lr.mean_seconds) < 4 * np.std(times) / np.sqrt(len(times))


def realistic_timing(n, c, mode):
    """Close to the default cell: 3.3 s from TL 1, 0.2 s more per TL, 0.7 s stop."""
    pp = np.stack([np.full((c, n), 3.3), np.full((c, n), 3.5)])
    pp[0] += np.arange(c)[:, None] * 0.2
    return CellTiming(BeltClock(mode, 1.0), TaskTimes(pp, np.full(n, 0.7)), "test")


@pytest.mark.parametrize(
    ("agents", "mode", "episodes"),
    [("single", "indexed", 100_000), ("multi", "indexed", 40_000), ("multi", "continuous", 40_000)],
)
def test_learners_reach_the_time_optimum(agents, mode, episodes):
    product = make_product(3, ["2 after 1", "3 after 1"])
    c = 3
    timing = realistic_timing(3, c, mode)
    opt = solve_time(product, c, timing).optimal_mean_seconds
    cfg = LearnerConfig(preset="paper", agents=agents, objective="time", episodes=episodes, seed=1)
    learner = Learner.create(product, c, cfg, timing)
    learner.train()
    ev = learner.evaluate_exact()
    assert ev.gap(opt) is not None and ev.gap(opt) <= 0.01
    if agents == "multi" and mode == "continuous":
        # the index rule cannot take the nearer copy; the value rule finds the optimum
        index = Learner.create(
            product,
            c,
            LearnerConfig(**{"preset": "paper", **cfg.to_dict(), "management": "index"}),
            timing,
        )
        index.train()
        assert index.evaluate_exact().gap(opt) > 0.005 and ev.gap(opt) < 1e-9


def test_time_objective_needs_a_timing_and_cycles_refuses_one(chain3):
    with pytest.raises(ConfigError, match="needs the cell's timing"):
        Learner.create(chain3, 2, LearnerConfig(preset="paper", objective="time"))
    with pytest.raises(ConfigError, match="takes no timing"):
        Learner.create(chain3, 2, LearnerConfig(preset="paper"), uniform_timing(3, 2, 1.0))
    with pytest.raises(ConfigError, match="c = 3"):
        Learner.create(
            chain3, 2, LearnerConfig(preset="paper", objective="time"), uniform_timing(3, 3, 1.0)
        )
    with pytest.raises(ConfigError, match="management"):
        LearnerConfig(preset="paper", agents="single", management="value")


def test_defaults_keep_the_paper_reading_and_its_record():
    cfg = LearnerConfig(preset="paper", agents="multi")
    assert cfg.arbiter == "index" and "objective" not in cfg.to_dict()
    timed = LearnerConfig(preset="paper", agents="multi", objective="time")
    assert timed.arbiter == "value" and timed.to_dict()["objective"] == "time"


def test_a_time_learner_resumes_from_its_checkpoint_exactly(tmp_path):
    from learning.checkpoint import load_checkpoint, save_checkpoint

    product = make_product(3, ["2 after 1", "3 after 1"])
    timing = realistic_timing(3, 3, "continuous")
    cfg = LearnerConfig(preset="paper", agents="multi", objective="time", episodes=6000, seed=4)
    whole = Learner.create(product, 3, cfg, timing)
    whole.train()
    half = Learner.create(product, 3, cfg, timing)
    half.train(episodes=3000)
    save_checkpoint(half, tmp_path / "ck.npz")
    resumed = load_checkpoint(tmp_path / "ck.npz")
    assert resumed.timing.to_dict() == timing.to_dict()
    resumed.train()
    assert np.array_equal(resumed.tables.q, whole.tables.q)
    assert [p.evaluation.mean_seconds for p in resumed.curve] == pytest.approx(
        [p.evaluation.mean_seconds for p in whole.curve], nan_ok=True
    )


def test_a_continuous_belt_control_model_holds_every_state_it_can_meet(tmp_path):
    from control_models import load_control_model, save_control_model
    from learning.pipeline import control_model_from_learner
    from sbc.kernel.smdp import reachable_timed, timed_transitions

    product = make_product(3, ["2 after 1", "3 after 1"])
    timing = realistic_timing(3, 3, "continuous")
    learner = Learner.create(
        product,
        3,
        LearnerConfig(preset="paper", agents="multi", objective="time", episodes=5000),
        timing,
    )
    learner.train()
    cm = control_model_from_learner(learner, metadata={"timing": timing.to_dict()})
    save_control_model(cm, tmp_path / "cm.json")
    back = load_control_model(tmp_path / "cm.json")
    space = state_space(product, 3)
    tt = timed_transitions(space, learner.dense_actions(), timing)
    seen = reachable_timed(space, tt) & (tt.kind != 4)
    needed = set(space.states(np.flatnonzero(seen)))
    assert needed <= set(back.strategy)  # several shifts per step reach more states


@pytest.mark.parametrize(
    ("agents", "tls", "digest"),
    [
        ("multi", 3, "b985a6bfc8e7b2d047ad70d758c78a8f109a480fd5bbed87b440199b473083bb"),
        ("single", 2, "73779d6a1ce909a09d56b4c237cfffd4dfd13f87f405cb4c7a046d894622e58b"),
    ],
)
def test_the_paper_model_writes_the_same_bytes_as_before_time_existed(module, agents, tls, digest):
    """SHA-256 of control models written by the code before the time objective (main at
    dd43118) for the same seed: the paper's defaults must not change a byte."""
    import hashlib

    from control_models import control_model_text
    from learning.pipeline import control_model_from_learner

    cfg = LearnerConfig(preset="paper", agents=agents, episodes=3000, seed=7, curve_points=3)
    learner = Learner.create(module, tls, cfg)
    learner.train()
    text = control_model_text(control_model_from_learner(learner))
    assert hashlib.sha256(text.encode()).hexdigest() == digest
