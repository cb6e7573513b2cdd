"""The discrete-event line: line files, arrival processes, buffer, belt clock, long run."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from control_models.baseline import GreedyStrategy
from learning.time_exact import long_run
from learning.time_solver import solve_time
from line_models import Line, LineConfig, LineError, load_line, report
from line_models.config import Arrivals
from sbc.kernel.mdp import dense_actions, state_space
from sbc.kernel.timing import BeltClock, CellTiming, TaskTimes
from tests.conftest import make_product

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "line"
PRODUCT = make_product(3, ["2 after 1", "3 after 1"])


def timing(mode="indexed", c=3, cycle=1.0):
    pp = np.stack([np.full((c, 3), 3.3), np.full((c, 3), 3.5)])
    pp[0] += np.arange(c)[:, None] * 0.2
    return CellTiming(BeltClock(mode, cycle), TaskTimes(pp, np.full(3, 0.7)), "test")


def greedy(c=3):
    return GreedyStrategy(PRODUCT, c).action_for


def run(config=None, mode="indexed", hours=2.0, seed=1, policy=None, record=False):
    line = Line(PRODUCT, 3, timing(mode), config or LineConfig(), seed, record=record)
    line.run(policy or greedy(), hours)
    return line, report(line, hours)


def write(tmp_path, text, name="line.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# -- the line file -----------------------------------------------------------------------
def test_the_documented_examples_load():
    cfg = load_line(EXAMPLES / "line.toml", 8)
    assert cfg.arrivals.process == "poisson" and cfg.buffer_capacity == 6
    trace = load_line(EXAMPLES / "trace.toml", 8)
    assert trace.arrivals.process == "trace" and len(trace.arrivals.trace) > 1000
    assert LineConfig().exact_model_applies and not cfg.exact_model_applies


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[buffer]\ncapasity = 3\n", r"unknown key 'capasity'; did you mean 'capacity'"),
        ("[bufer]\ncapacity = 3\n", r"did you mean 'buffer'"),
        ("[buffer]\ncapacity = -1\n", r"field 'buffer\.capacity': expected an integer"),
        ("[buffer]\ncapacity = 2\ninitial = 3\n", r"buffer\.initial': 3 parts do not fit"),
        ('[arrivals]\nprocess = "gauss"\n', r"arrivals\.process': expected one of"),
        ('[arrivals]\nprocess = "poisson"\n', r"arrivals\.rate_per_s': process 'poisson' needs"),
        ('[arrivals]\nprocess = "uniform"\nrate_per_s = 1.0\n', r"not used by process 'uniform'"),
        ('[arrivals]\nprocess = "mix"\nweights = [1, 2]\n', r"arrivals\.weights': expected 4"),
        ('[robot]\ndurations = "fast"\n', r"robot\.durations'"),
        ('[arrivals]\nprocess = "trace"\nfile = "missing.csv"\n', r"missing\.csv: cannot read"),
        ("[belt]\nmode = 1\n", r"this is a layout file, not a line file"),
    ],
)
def test_a_bad_line_file_is_refused_in_one_line(tmp_path, text, match):
    path = write(tmp_path, text)
    with pytest.raises(LineError, match=match) as err:
        load_line(path, 3)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("csv", "match"),
    [
        ("t,part\n1,1\n", r":1: expected the header"),
        ("time_s,part\n2,1\n1,2\n", r":3: time 1"),
        ("time_s,part\n1,4\n", r":2: part 4 is not"),
        ("time_s,part\n1;2\n", r":2: expected"),
        ("time_s,part\n", "holds no arrivals"),
    ],  # fmt: skip
)
def test_a_bad_trace_is_refused_naming_its_line(tmp_path, csv, match):
    write(tmp_path, csv, "a.csv")
    path = write(tmp_path, '[arrivals]\nprocess = "trace"\nfile = "a.csv"\n')
    with pytest.raises(LineError, match=match):
        load_line(path, 3)


# -- arrivals ----------------------------------------------------------------------------
def test_the_paper_feed_is_uniform_per_cycle_and_common_to_strategies():
    line, rep = run(hours=6.0)
    advances = line.count.advances
    assert rep.buffer_max_level == 0 and rep.upstream_blocked_fraction == 0
    # every advance one draw uniform in 0..3: a quarter of them gaps, the rest parts
    assert abs(rep.tl1_empty_fraction - 0.25) < 4 * np.sqrt(0.25 * 0.75 / advances)

    # another strategy on the same seed sees the same part in the same belt cycle
    def drawn(policy):  # the part each belt cycle delivers, in order, under a strategy
        one = Line(PRODUCT, 3, timing(), LineConfig(), 1)
        seen, draw = [], one._cycle.next
        one._cycle.next = lambda: seen.append(draw()) or seen[-1]
        one.run(policy, 6.0)
        return seen

    waits_often = drawn(lambda s: 0 if s[3:] == (0, 0, 0) or s[4] == 0 else greedy()(s))
    eager = drawn(greedy())
    k = min(len(waits_often), len(eager))
    assert k > 1000 and len(waits_often) != len(eager)  # two different runs ...
    assert waits_often[:k] == eager[:k]  # ... seeing the same parts in the same cycles


def test_a_weighted_mix_per_cycle():
    cfg = LineConfig(arrivals=Arrivals("mix", (0.0, 6.0, 3.0, 1.0)))
    line, rep = run(cfg, hours=4.0)
    counts = np.array(rep.arrivals_by_part) / rep.parts_arrived
    assert rep.tl1_empty_fraction == 0  # no gaps
    assert np.allclose(counts, [0.6, 0.3, 0.1], atol=4 * np.sqrt(0.25 / rep.parts_arrived))


def test_poisson_arrivals_in_time():
    cfg = LineConfig(arrivals=Arrivals("poisson", (), 0.2), buffer_capacity=1000)
    line, rep = run(cfg, hours=2.0)
    expected = 0.2 * 7200
    assert abs(rep.parts_arrived - expected) < 4 * np.sqrt(expected)
    assert rep.upstream_blocked_fraction == 0 and rep.modules > 0


def test_a_replayed_trace_reproduces_its_own_arrivals_exactly():
    cfg = load_line(EXAMPLES / "trace.toml", 8)
    cfg = LineConfig(arrivals=cfg.arrivals, buffer_capacity=10_000)
    product = make_product(8, [])
    c = 3
    pp = np.full((2, c, 8), 3.3)
    t = CellTiming(BeltClock("continuous", 1.0), TaskTimes(pp, np.full(8, 0.7)))
    line = Line(product, c, t, cfg, 5, record=True)
    line.run(GreedyStrategy(product, c).action_for, 1800 / 3600 + 0.01)
    rep = report(line, 0.51)
    trace = cfg.arrivals.trace
    assert rep.parts_arrived == len(trace)
    assert list(rep.arrivals_by_part) == [sum(p == k for _, p in trace) for k in range(1, 9)]
    assert line.arrival_times == pytest.approx([time for time, _ in trace])


# -- the buffer --------------------------------------------------------------------------
def test_a_buffer_of_capacity_zero_blocks_upstream_and_runs_on():
    cfg = LineConfig(arrivals=Arrivals("poisson", (), 2.0), buffer_capacity=0)
    line, rep = run(cfg, mode="continuous", hours=1.0)
    assert rep.buffer_max_level == 0 and rep.buffer_mean_level == 0
    assert rep.upstream_blocked_fraction > 0.3  # a part every 0.5 s, the belt takes one a second
    # Blocking after service: the next part is started at the handover, so at the next
    # tick it is ready with probability 1 - exp(-2 * 1 s): TL 1 stays empty exp(-2) of
    # the ticks (a production that went on while blocked would leave it never empty).
    assert rep.modules > 0 and abs(rep.tl1_empty_fraction - math.exp(-2.0)) < 0.02
    assert "note" in rep.as_dict()  # reported as blocked


def test_arrivals_below_consumption_are_reported_not_fatal():
    slow = LineConfig(arrivals=Arrivals("poisson", (), 0.01), buffer_capacity=5)
    _, rep = run(slow, hours=1.0)
    figures = rep.as_dict()
    assert rep.tl1_empty_fraction > 0.9 and "starved" in figures["note"]
    none = LineConfig(arrivals=Arrivals("poisson", (), 1e-6))
    _, rep = run(none, hours=0.5)
    assert rep.modules == 0 and rep.as_dict()["seconds_per_module"] == "n/a"
    assert "no module" in rep.as_dict()["note"]


def test_a_finite_buffer_fills_and_its_statistics_add_up():
    cfg = LineConfig(arrivals=Arrivals("poisson", (), 1.5), buffer_capacity=4, buffer_initial=2)
    line, rep = run(cfg, hours=1.0, record=True)
    assert rep.buffer_max_level == 4 and 0 < rep.buffer_mean_level <= 4
    assert rep.upstream_blocked_fraction > 0.5  # the indexed belt takes a part per task
    levels = [lv for _, lv in line.buffer.history]
    assert max(levels) == 4 and min(levels) >= 0 and levels[0] == 2


# -- the belt clock and the long run -------------------------------------------------------
@pytest.mark.parametrize("mode", ["indexed", "continuous"])
def test_each_step_lasts_what_the_time_aware_model_says(mode):
    t = timing(mode, cycle=1.5)
    line = Line(PRODUCT, 3, t, LineConfig(), 3)
    state, policy = line.begin(), greedy()
    for _ in range(300):
        a = policy(state)
        mask = PRODUCT.mask_of(state)
        part = state[3 + a - 1] if a else 0
        done = a > 0 and (mask | 1 << (part - 1)) == PRODUCT.full_mask
        expect = t.step(mask == 0, a, part, done)
        out = line.act(a)
        assert out.seconds == pytest.approx(expect.seconds)
        assert out.shifts == expect.shifts and out.completed == done
        assert out.robot_s == pytest.approx(expect.robot_s)
        state = out.state


@pytest.mark.parametrize("mode", ["indexed", "continuous"])
def test_a_long_run_agrees_with_the_exact_long_run(mode):
    t = timing(mode)
    space = state_space(PRODUCT, 3)
    opt = solve_time(PRODUCT, 3, t)
    table = dict(zip(space.states(np.arange(space.size)), opt.actions.tolist(), strict=True))
    exact = long_run(space, opt.actions, t)
    line = Line(PRODUCT, 3, t, LineConfig(), 11)
    line.run(table.__getitem__, 40.0)
    rep = report(line, 40.0)
    assert rep.modules > 5000
    assert abs(rep.seconds_per_module - exact.mean_seconds) <= rep.seconds_per_module_ci95
    assert rep.robot_utilisation == pytest.approx(exact.robot_utilisation, rel=0.02)
    greedy_lr = long_run(space, dense_actions(space, _greedy_table()), t)
    assert exact.mean_seconds <= greedy_lr.mean_seconds + 1e-9


def _greedy_table():
    from control_models.strategy import table_from_policy

    return table_from_policy(PRODUCT, 3, greedy())


def test_one_seed_gives_one_run():
    cfg = LineConfig(arrivals=Arrivals("poisson", (), 0.5), buffer_capacity=3)
    assert run(cfg, seed=7)[1].as_dict() == run(cfg, seed=7)[1].as_dict()
    assert run(cfg, seed=7)[1].as_dict() != run(cfg, seed=8)[1].as_dict()


def test_a_forbidden_choice_stops_the_run_with_a_clear_error():
    with pytest.raises(LineError, match="forbidden action 3"):
        run(policy=lambda s: 3 if s[5] == 0 else 0)
