"""The complexity study: grid planning, trials, backends, report and CLI on tiny grids."""

from __future__ import annotations

import json
import math
import re
import sys
import time

import pytest

from learning.study import grid as G
from learning.study.analysis import (
    _censored_median,
    aggregate,
    c_dependence,
    fits,
    loglog_fit,
    optimum_fits,
    paper_comparison,
)
from learning.study.backends import LocalExecutor, SerialExecutor, make_backend
from learning.study.report import markdown, write_report
from learning.study.runner import FORMAT, run_study
from learning.study.trial import CURVE_COLUMNS, run_task
from sbc.cli import main
from sbc.kernel.errors import ConfigError

#: Measured seconds differ between runs; everything else must not.
TIMING = {
    "seconds",
    "cpu_seconds",
    "final_seconds",
    "final_cpu_seconds",
    "wall_seconds",
    "solve_seconds",
    "task_cpu_seconds",
}


def tiny(**kw) -> G.StudyGrid:
    """A grid of a few seconds: chain n = 3, 4 and the module at n = 8."""
    base = {
        "name": "tiny",
        "parts": {"chain": (3, 4), "module": (8,)},
        "tls": (1, 3),
        "seeds": (1,),
        "max_episodes": 300_000,
    }
    return G.StudyGrid(**{**base, **kw})


def strip(result: dict) -> dict:
    out = {k: v for k, v in result.items() if k not in TIMING}
    if "curve" in out:
        # every column but the measured seconds
        keep = [i for i, col in enumerate(CURVE_COLUMNS) if "seconds" not in col]
        out["curve"] = [[p[i] for i in keep] for p in out["curve"]]
    return out


@pytest.fixture(scope="module")
def serial_results() -> dict:
    with SerialExecutor() as executor:
        return run_study(tiny(), executor)


@pytest.fixture(scope="module")
def small_results() -> dict:
    """A valid results file of one small trial (for the tests that edit one)."""
    with SerialExecutor() as executor:
        return run_study(tiny(parts={"chain": (3,)}, tls=(1,), seeds=(1,)), executor)


# -- grid and plan ------------------------------------------------------------------------
def test_checkpoints_are_geometric_and_end_at_the_budget():
    cps = G.checkpoints(10, 2**0.25, 1000)
    assert cps[0] == 10 and cps[-1] == 1000
    assert all(b > a for a, b in zip(cps, cps[1:], strict=False))
    assert all(b / a < 1.3 for a, b in zip(cps[2:], cps[3:], strict=False))
    assert G.checkpoints(10, 2.0, 10) == [10]


def test_budget_grows_with_the_state_space_within_bounds():
    grid = tiny(episodes_per_state=100, min_episodes=1000, max_episodes=50_000)
    assert G.budget(grid, "single", 4, 3, 1) == 1600  # 100 * 4 * 4 states
    assert G.budget(grid, "single", 2, 1, 1) == 1000  # floor
    assert G.budget(grid, "single", 16, 8, 3) == 50_000  # cap (11664 states)
    # c agents learn c tables of F (n+1) rows; shared, one table whatever c is
    assert G.budget(grid, "multi", 16, 8, 3) == 3 * 14_400
    assert G.budget(grid, "multi-shared", 16, 8, 3) == G.budget(grid, "multi", 16, 8, 1)
    # SBC's c agents see [a, tl_i, U_i, W_i, N_i]: sets of parts below and above (not
    # TL c), and the part that comes next
    assert G.deferral_states("module", 8, 2) == (144, 693)
    assert G.deferral_states("module", 8, 3) == (693, 693, 3456)
    assert G.table_states("sbc-multi", 16, 8, 3) == 3456
    assert G.budget(grid, "sbc-multi", 16, 8, 3) == 50_000  # capped


def test_plan_skips_cells_with_reasons():
    grid = tiny(parts={"module": (8,)}, tls=(1, 4, 5), max_solver_states=200_000)
    p = G.plan(grid)
    reasons = {(s["tls"], s["learner"]): s["reason"] for s in p.skipped}
    # c = 4 (104,976 states) is solved, but one agent is capped at c = 3
    assert "c = 4 > cap 3" in reasons[(4, "single")]
    assert "c = 4 > cap 3" in reasons[(4, "sbc-single")]
    assert (4, "multi") not in reasons and (4, "sbc-multi") not in reasons
    # c = 5 (944,784 states): no exact optimum, so no learner runs in the cell
    for learner in G.LEARNERS:
        assert "exact optimum infeasible" in reasons[(5, learner)]
        assert "944,784 states > cap 200,000" in reasons[(5, learner)]
    assert {s["kind"] for s in p.solves} == {"solve"}
    assert [s["tls"] for s in p.solves] == [1, 4]  # cheapest first
    assert len(p.cells) == 3  # state counts of every cell, run or not
    # c = 1: all five learners; c = 4: the three multi-agent ones
    assert p.n_tasks == 2 + (5 + 3) * len(grid.seeds)


def test_single_agent_state_cap():
    p = G.plan(tiny(parts={"module": (8,)}, tls=(3,), max_single_states=10_000))
    assert [s["learner"] for s in p.skipped] == ["single", "sbc-single"]
    assert "11,664 states > cap 10,000" in p.skipped[0]["reason"]


def test_bad_grid_values_are_config_errors():
    with pytest.raises(ConfigError):
        tiny(learners=("double",))
    with pytest.raises(ConfigError):
        tiny(parts={"gearbox": (4,)})
    with pytest.raises(ConfigError):
        tiny(seeds=())
    with pytest.raises(ConfigError):
        tiny().with_seeds(0)


def test_quick_grid_keeps_single_agents_within_the_caps():
    p = G.plan(G.quick_grid())
    for trials in p.trials.values():
        for t in trials:
            assert t["learner"] != "single" or (t["tls"] <= 3 and t["env_states"] <= 300_000)
            assert t["env_states"] <= G.quick_grid().max_solver_states


# -- trials -------------------------------------------------------------------------------
def _trial_task(**kw) -> dict:
    p = G.plan(tiny(**kw))
    solve = run_task(p.solves[0])
    assert solve["status"] == "ok"
    return {**p.trials[(solve["family"], solve["n"], solve["tls"])][0], "optimum": solve["optimum"]}


def test_a_trial_is_a_pure_function_of_its_task():
    task = _trial_task(parts={"chain": (4,)}, tls=(2,), learners=("single",))
    a, b = run_task(task), run_task(task)
    assert a["status"] == "ok" and a["reached"]
    assert strip(a) == strip(b)
    json.dumps(a, allow_nan=False)
    other = run_task({**task, "seed": 9, "config": {**task["config"], "seed": 9, "eval_seed": 9}})
    assert strip(other)["curve"] != strip(a)["curve"]


@pytest.mark.parametrize("learner", ["sbc-single", "sbc-multi"])
def test_sbc_learners_are_trials_like_the_papers(learner):
    task = _trial_task(parts={"chain": (4,)}, tls=(2,), learners=(learner,))
    assert task["config"]["preset"] == "sbc"
    a, b = run_task(task), run_task(task)
    assert a["status"] == "ok" and a["reached"]
    assert strip(a) == strip(b)
    assert a["final_gap"] is not None and a["final_gap"] <= 0.10 + 1e-12


def test_a_trial_that_runs_out_of_budget_reports_no_number():
    task = _trial_task(
        parts={"module": (8,)}, tls=(3,), learners=("single",), min_episodes=20, max_episodes=20
    )
    r = run_task(task)
    assert r["status"] == "ok" and r["reached"] is False
    assert r["episodes"] is None and r["steps"] is None and r["seconds"] is None
    assert r["final_episodes"] == 20


def test_errors_inside_a_task_are_recorded_not_raised():
    r = run_task({"kind": "solve", "family": "gearbox", "n": 4, "tls": 1})
    assert r["status"] == "error" and "gearbox" in r["error"]


# -- runner and report --------------------------------------------------------------------
@pytest.mark.slow  # a long run (> 2.5 s): CI runs it, the quick run skips it
def test_serial_study_runs_every_task(serial_results):
    r = serial_results
    assert r["format"] == FORMAT
    assert len(r["solves"]) == 6 and all(s["status"] == "ok" for s in r["solves"])
    assert len(r["trials"]) == 6 * len(G.LEARNERS)
    assert all(t["status"] == "ok" and t["reached"] for t in r["trials"])
    json.dumps(r, allow_nan=False)
    # c = 1: one agent with its own Q-matrix is one agent sharing it; same draws
    by = {(t["family"], t["n"], t["tls"], t["learner"], t["seed"]): t for t in r["trials"]}
    for (fam, n, c, learner, seed), t in by.items():
        if c == 1 and learner == "multi-shared":
            assert t["steps"] == by[(fam, n, c, "multi", seed)]["steps"]


@pytest.mark.slow
def test_local_backend_gives_the_serial_results(serial_results):
    grid = tiny(parts={"chain": (3, 4)})
    with LocalExecutor(workers=2) as executor:
        local = run_study(grid, executor)
    assert local["workers"] == 2
    serial = [t for t in serial_results["trials"] if t["family"] == "chain"]
    assert [strip(t) for t in local["trials"]] == [strip(t) for t in serial]


def test_local_backend_stops_running_tasks_on_an_error():
    task = _trial_task(parts={"module": (8,)}, tls=(1,), learners=("single",))
    # an optimum no strategy reaches and a budget of hours: only terminate() ends it
    endless = {**task, "optimum": 1.0, "checkpoints": [10**9]}
    with pytest.raises(RuntimeError), LocalExecutor(workers=1) as executor:
        future = executor.submit(run_task, endless)
        while not future.running():  # the endless trial has started in its worker
            time.sleep(0.05)
        procs = list(executor._processes.values())
        raise RuntimeError("stop")
    # the error ended the running trial: its worker is gone (shutdown would wait forever)
    assert procs and not any(p.is_alive() for p in procs)


@pytest.mark.slow  # a long run (> 2.5 s): CI runs it, the quick run skips it
def test_aggregate_fits_and_markdown(serial_results):
    rows = aggregate(serial_results)
    assert len(rows) == 6 * len(G.LEARNERS)
    row = next(r for r in rows if (r["family"], r["n"], r["tls"]) == ("module", 8, 3))
    assert row["env_states"] == 11664 and row["agent_states"] == 144
    assert row["reached"] == row["seeds"] == 1
    assert row["steps_min"] <= row["steps_median"] <= row["steps_max"]
    text = markdown(serial_results)
    assert "| states, c = 1 | 144 | 144 |" in text
    assert "| states, c = 3 | 11644 (144 · 81 = 11664) | 11,664 |" in text
    assert "| states without rules, c = 1 | 2^n (n+1) − n = 2296 | 2,296 |" in text
    assert "not run" not in text.split("## Growth")[0]
    assert "c = 4 > cap" not in text  # nothing was skipped in this grid
    deps = c_dependence(rows)
    assert any(d["steps_ratio"].get("3") for d in deps if d["learner"] == "multi")
    assert {f["tls"] for f in fits(rows, min_points=2)} == {1, 3}


def _only(results: dict, family: str) -> dict:
    """The results of one family (fewer plots to draw)."""
    keep = ("cells", "solves", "trials", "skipped")
    return {
        k: [r for r in v if r["family"] == family] if k in keep else v for k, v in results.items()
    }


@pytest.mark.slow  # a long run (> 2.5 s): CI runs it, the quick run skips it
def test_write_report_writes_table_plots_and_json(serial_results, tmp_path):
    files = write_report(_only(serial_results, "module"), tmp_path)
    assert set(files) == {
        "results",
        "table",
        "summary_plot",
        "explored_plot",
        "explored_c_plot",
        "states_plot",
        "time_plot_module",
        "c_plot_module",
    }
    for path in files.values():
        assert (tmp_path / path.split("/")[-1]).stat().st_size > 0
    for name in ("summary", "explored_vs_n", "explored_vs_c", "time_vs_n_module"):
        assert (tmp_path / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["summary"]["ours"]["states_c3"] == 11664
    assert doc["summary"]["ours"]["explored_multi_c3_largest"] <= 144
    assert doc["screens"] == [1, 50, 400] and doc["task_cpu_seconds"] > 0
    assert not list(tmp_path.glob(".*tmp"))  # atomic writes leave no temporaries


def test_loglog_fit_and_censored_median():
    slope, intercept, r2 = loglog_fit([2, 4, 8, 16], [3 * n**2 for n in (2, 4, 8, 16)])
    assert slope == pytest.approx(2) and math.exp(intercept) == pytest.approx(3)
    assert r2 == pytest.approx(1)
    assert _censored_median([1, None, 3]) == 3
    assert _censored_median([1, None, None]) is None
    assert _censored_median([1, 2, None, None]) is None


def test_loglog_fit_r2_comes_from_the_residuals():
    xs, ys = [1, 2, 4, 8], [1.0, 2.5, 3.5, 9.0]
    slope, intercept, r2 = loglog_fit(xs, ys)
    lx, ly = [math.log(x) for x in xs], [math.log(y) for y in ys]
    pred = [intercept + slope * x for x in lx]
    mean = sum(ly) / len(ly)
    ss_res = sum((y - p) ** 2 for y, p in zip(ly, pred, strict=True))
    ss_tot = sum((y - mean) ** 2 for y in ly)
    assert 0 < r2 < 1 and r2 == pytest.approx(1 - ss_res / ss_tot)
    # a constant is fitted exactly: slope 0, R² 1
    assert loglog_fit([1, 2, 3], [5, 5, 5])[0::2] == pytest.approx((0.0, 1.0))


@pytest.mark.parametrize(
    ("xs", "ys", "message"),
    [
        ([1, 2], [1, 0], "positive and finite, got 0"),
        ([1, -2], [1, 1], "positive and finite, got -2"),
        ([1, 2], [1, math.inf], "positive and finite, got inf"),
        ([2, 2], [1, 3], "two distinct x values, got [2, 2]"),
        ([1, 2, 3], [1, 2], "3 x values but 2 y values"),
    ],
)
def test_loglog_fit_refuses_bad_input_naming_it(xs, ys, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        loglog_fit(xs, ys)


# -- aggregation and fits on hand-made results whose exponents are known ------------------
F = 400  # feasible assembly states of the made-up cells, the same for every n


def _made_trial(n: int, c: int, learner: str, seed: int, explored: list[int] | None) -> dict:
    """A trial record; ``explored`` None: the criterion was never met."""
    scale = {1: 1, 2: 2, 3: 4}[seed]  # medians over the 3 seeds are seed 2's values
    reached = explored is not None
    steps = 6 * n**3 * scale  # steps to criterion grow like n^3
    return {
        "kind": "trial",
        "family": "module",
        "n": n,
        "tls": c,
        "learner": learner,
        "seed": seed,
        "status": "ok",
        "reached": reached,
        "feasible": F,
        "env_states": F * (n + 1) ** c,
        "env_states_without_rules": 1,
        "agent_states": F * (n + 1),
        "budget_episodes": 10**6,
        "steps": steps if reached else None,
        "episodes": 2 * n**2 * scale if reached else None,
        "seconds": 1e-6 * steps if reached else None,
        "cpu_seconds": 1e-6 * steps if reached else None,
        # rows at the end of the budget when not reached: must not enter any median
        "explored_states": [int(x * scale) for x in explored] if reached else [10**9] * c,
    }


@pytest.fixture(scope="module")
def made_results() -> dict:
    ns = (2, 4, 8, 16)
    trials = []
    for n in ns:
        for seed in (1, 2, 3):
            # one agent: explored rows 3 n^2; never reached at n = 16 for seeds 2 and 3
            censored = n == 16 and seed > 1
            trials.append(_made_trial(n, 1, "single", seed, None if censored else [3 * n**2]))
            # two agents: tables of 5 n and 7 n rows, largest 7 n, sum 12 n
            trials.append(_made_trial(n, 2, "multi", seed, [5 * n, 7 * n]))
    for c in (1, 2, 4):  # at n = 4: c tables of 40 rows each
        for seed in (1, 2, 3):
            if c != 2:
                trials.append(_made_trial(4, c, "multi", seed, [40] * c))
    cells = {(t["n"], t["tls"]) for t in trials}
    solves = [
        {"kind": "solve", "family": "module", "n": n, "tls": c, "status": "ok", "optimum": 2 * n**2}
        for n, c in sorted(cells)
    ]
    grid = tiny(seeds=(1, 2, 3)).to_dict()  # only the header reads it
    machine = {"cpus": 2, "processor": "x", "python": "3", "numba": "0"}
    return {
        "grid": grid,
        "machine": machine,
        "backend": "serial",
        "workers": 1,
        "started": "now",
        "wall_seconds": 1.0,
        "screens": [1, 50, 400],
        "cells": [],
        "solves": solves,
        "trials": trials,
        "skipped": [],
    }


def test_aggregate_explored_rows_largest_table_and_sum(made_results):
    rows = {(r["n"], r["tls"], r["learner"]): r for r in aggregate(made_results)}
    one = rows[(8, 1, "single")]
    assert one["explored_max_median"] == one["explored_sum_median"] == 2 * 3 * 64
    assert (one["explored_max_min"], one["explored_max_max"]) == (3 * 64, 4 * 3 * 64)
    assert one["tables"] == 1 and one["table_states"] == F * 9
    assert one["optimal_episodes_median"] == pytest.approx(2 * 6 * 8**3 / (2 * 64))
    two = rows[(8, 2, "multi")]
    assert two["explored_max_median"] == 2 * 7 * 8 and two["explored_sum_median"] == 2 * 12 * 8
    assert two["tables"] == 2 and two["table_states"] == F * 9
    assert two["learner_states"] == 2 * F * 9
    assert two["explored_fraction"] == pytest.approx(2 * 7 * 8 / (F * 9))
    # two of three seeds never met the criterion: no median, spread of the one that did
    cut = rows[(16, 1, "single")]
    assert cut["reached"] == 1 and cut["explored_max_median"] is None
    assert cut["explored_max_min"] == cut["explored_max_max"] == 3 * 256


def test_fits_recover_the_known_exponents(made_results):
    by = {(f["learner"], f["tls"]): f for f in fits(aggregate(made_results))}
    one, two = by[("single", 1)], by[("multi", 2)]
    assert one["explored_max_exponent"] == pytest.approx(2)
    assert one["explored_max_r2"] == pytest.approx(1)
    assert one["explored_max_n"] == [2, 4, 8] and one["explored_max_censored"] == [16]
    # the table size F (n+1) fitted over the same n
    assert one["explored_max_theory_exponent"] == pytest.approx(
        loglog_fit([2, 4, 8], [F * 3, F * 5, F * 9])[0]
    )
    assert two["explored_max_exponent"] == pytest.approx(1)
    assert two["explored_sum_exponent"] == pytest.approx(1)
    assert two["explored_max_n"] == [2, 4, 8, 16]
    # steps n^3 = episode length n^2 x steps per optimal episode n^1, exactly additive
    for f in (one, two):
        assert f["steps_exponent"] == pytest.approx(3)
        assert f["optimum_exponent"] == pytest.approx(2)
        assert f["optimal_episodes_exponent"] == pytest.approx(1)
        assert f["episodes_exponent"] == pytest.approx(2)
        assert f["cpu_seconds_exponent"] == pytest.approx(3)  # the time measure
    assert optimum_fits(made_results["solves"])[0]["exponent"] == pytest.approx(2)


def test_c_dependence_of_explored_rows(made_results):
    deps = c_dependence(aggregate(made_results))
    d = next(d for d in deps if (d["n"], d["learner"]) == (4, "multi"))
    assert d["explored_max_c"] == [1, 2, 4]
    # c = 1, 4: c tables of 40 rows; c = 2: tables of 20 and 28 (the n-series)
    assert d["explored_max_ratio"] == pytest.approx({"1": 1.0, "2": 56 / 80, "4": 1.0})
    assert d["explored_sum_ratio"] == pytest.approx({"1": 1.0, "2": 96 / 80, "4": 4.0})
    assert d["explored_max_theory_c_exponent"] == pytest.approx(0, abs=1e-12)
    assert d["explored_sum_theory_c_exponent"] == pytest.approx(1)


def test_paper_comparison_and_markdown_of_explored_rows(made_results):
    rows = aggregate(made_results)
    cmp_ = paper_comparison(rows, fits(rows))
    assert cmp_["explored_single_c1"] == 2 * 3 * 64
    assert cmp_["explored_multi_c3_largest"] is None  # no c = 3 in the made-up grid
    assert cmp_["explored_exponent_single_c1"] == pytest.approx(2)
    assert cmp_["time_exponent_single_c1"] == pytest.approx(3)
    text = markdown(made_results)
    assert (
        "| states explored, c = 1, one agent | all 144 (the state space) | 384 of 3,600 |" in text
    )
    assert "| module | c agents | 2 | 1.00 (R² 1.00) |" in text
    assert "| module | one agent | 1 | 2.00 (R² 1.00) | " in text
    assert "| 2, 4, 8 | 16 |" in text  # n fitted, censored n
    assert "sampled pre-screens of 1, 50, 400 episodes" in text


# -- CLI ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_cli_quick_on_a_tiny_grid(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(G, "quick_grid", lambda: tiny(parts={"chain": (3, 4, 5)}, tls=(1, 2)))
    out = tmp_path / "study"
    code = main(["study", "complexity", "--quick", "--backend", "serial", "--out", str(out)])
    lines = dict(x.split(": ", 1) for x in capsys.readouterr().out.splitlines())
    assert code == 0
    assert lines["grid"] == "tiny" and lines["errors"] == "0"
    assert int(lines["trials"]) == 3 * 2 * len(G.LEARNERS) * len(tiny().seeds)
    assert float(lines["task_cpu_seconds"]) > 0
    assert (out / "table.md").exists() and (out / "explored_vs_n.png").exists()
    # Rebuild the report from the JSON alone. The plots are the same code as above
    # (and test_write_report's); not drawing them again saves seconds.
    from learning.study import report

    table = (out / "table.md").read_text()
    (out / "table.md").unlink()
    for name in dir(report):
        if name.startswith("plot_"):
            monkeypatch.setattr(report, name, lambda *a, **k: None)
    code = main(["study", "complexity", "--replot", str(out / "results.json"), "--out", str(out)])
    assert (
        code == 0
        and f"trials: {3 * 2 * len(G.LEARNERS) * len(tiny().seeds)}" in capsys.readouterr().out
    )
    assert (out / "table.md").read_text() == table


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--address", "auto"], "--address: only valid with --backend ray"),
        (["--workers", "0"], "--workers"),
        (["--seeds", "0"], "--seeds"),
        (["--families", "gearbox"], "unknown family"),
        (["--learners", "dqn"], "--learners: unknown learner 'dqn'"),
        (["--belt-sizes", "1,9"], "--belt-sizes: expected comma-separated integers 1..8"),
        (["--max-parts", "3"], "--max-parts 3: no product of the grid is that small"),
        (["--replot", "missing.json"], "cannot read"),
        (["--connect-timeout", "2"], "--connect-timeout: only valid with --backend ray"),
        (
            ["--backend", "ray", "--address", "h:1", "--connect-timeout", "nan"],
            "--connect-timeout: expected a positive number of seconds, got nan",
        ),
    ],
)
def test_cli_errors_are_one_line(tmp_path, capsys, argv, message):
    code = main(["study", "complexity", "--quick", "--out", str(tmp_path), *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_cli_narrows_the_grid():
    from sbc.cli import build_parser
    from sbc.cli.study import _grid

    parser, _ = build_parser(None)
    args = parser.parse_args(
        ["study", "complexity", "--quick", "--families", "module", "--learners",
         "multi,sbc-multi", "--belt-sizes", "1,3", "--max-parts", "8"]
    )  # fmt: skip
    grid = _grid(args)
    assert grid.parts == {"module": (4, 6, 8)}
    assert grid.learners == ("multi", "sbc-multi") and grid.tls == (1, 3)


def test_cli_out_must_be_a_folder(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["study", "complexity", "--quick", "--out", str(f)]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err


def test_unknown_backend():
    with pytest.raises(ConfigError):
        make_backend("slurm")


def test_ray_missing_is_a_clear_config_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` fail
    with pytest.raises(ConfigError, match=r"Ray is not installed \(pip install 'sbc\[ray\]'\)"):
        make_backend("ray")


# -- Ray ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_ray_backend_on_a_local_instance(serial_results):
    pytest.importorskip("ray")
    grid = tiny(parts={"chain": (3,)})
    with make_backend("ray", workers=1) as backend:
        assert backend.name == "ray" and backend.workers == 1
        results = run_study(grid, backend)
    import ray

    assert not ray.is_initialized()  # the backend shut down the instance it started
    serial = [t for t in serial_results["trials"] if (t["family"], t["n"]) == ("chain", 3)]
    assert [strip(t) for t in results["trials"]] == [strip(t) for t in serial]
    assert results["backend"] == "ray"


def test_serial_executor_delivers_results_and_errors_through_futures():
    with SerialExecutor() as executor:
        assert executor.submit(pow, 2, 5).result() == 32
        fut = executor.submit(int, "x")
        assert isinstance(fut.exception(), ValueError)
    with pytest.raises(RuntimeError, match="after shutdown"):
        executor.submit(pow, 2, 5)


def test_a_foreign_executor_runs_the_study(serial_results):
    import concurrent.futures as cf

    grid = tiny(parts={"chain": (3,)}, tls=(1,))
    with cf.ThreadPoolExecutor(max_workers=1) as executor:
        results = run_study(grid, executor)
    assert results["backend"] == "ThreadPoolExecutor" and results["workers"] == 1
    serial = [
        t for t in serial_results["trials"] if (t["family"], t["n"], t["tls"]) == ("chain", 3, 1)
    ]
    assert [strip(t) for t in results["trials"]] == [strip(t) for t in serial]


def _closed_address() -> str:
    """host:port of a local port nothing listens on."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"127.0.0.1:{s.getsockname()[1]}"  # closed again when the block ends


def test_ray_address_that_does_not_answer_fails_fast(capsys):
    pytest.importorskip("ray")
    address = _closed_address()
    with pytest.raises(ConfigError, match=f"cannot reach a Ray cluster at ray://{address}"):
        make_backend("ray", address=f"ray://{address}")
    code = main(["study", "complexity", "--quick", "--backend", "ray", "--address", address])
    err = capsys.readouterr().err
    assert code == 2 and address in err and len(err.strip().splitlines()) == 1


def test_ray_address_probe_times_out(monkeypatch):
    """A host that drops the connection attempt: the probe gives up after its timeout."""
    import socket

    from learning.study import backends

    def hang(address, timeout):  # noqa: ANN001, ANN202
        raise TimeoutError("timed out")

    monkeypatch.setattr(socket, "create_connection", hang)
    with pytest.raises(ConfigError, match=r"at 10.255.255.1:6379 does not answer within 3 s$"):
        backends._probe("10.255.255.1:6379", 3.0)


def test_ray_that_does_not_connect_in_time_is_given_up(monkeypatch):
    """A port that accepts TCP but never lets Ray connect: ray.init gets a deadline."""
    import socket
    import threading
    import types

    # init blocks until released; without a deadline make_backend would wait for it and
    # then find Ray connected (no error): the error proves it gave up on its own
    release = threading.Event()
    hung = types.SimpleNamespace(is_initialized=lambda: False, init=lambda **kw: release.wait(60))
    monkeypatch.setitem(sys.modules, "ray", hung)
    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)
        address = f"127.0.0.1:{srv.getsockname()[1]}"
        try:
            with pytest.raises(ConfigError, match=f"Ray did not connect to {address} within 0.5 s"):
                make_backend("ray", address=address, connect_timeout=0.5)
            assert not release.is_set()
        finally:
            release.set()
    with pytest.raises(ConfigError, match="--connect-timeout: expected a positive number"):
        make_backend("ray", address=address, connect_timeout=0)


_EDITS = {
    "trials is a number": lambda d: d.__setitem__("trials", 5),
    "a trial without its family": lambda d: d["trials"][0].pop("family"),
    "n as a word": lambda d: d["trials"][0].__setitem__("n", "eight"),
    "no grid": lambda d: d.pop("grid"),
    "steps as a word": lambda d: d["trials"][0].__setitem__("steps", "x"),
    "a curve point with text": lambda d: d["trials"][0].__setitem__("curve", [[1, "a"]]),
    "an optimum as a word": lambda d: d["solves"][0].__setitem__("optimum", "a"),
    "no machine": lambda d: d.pop("machine"),
    "explored rows as words": lambda d: d["trials"][0].__setitem__("explored_states", ["a"]),
    "zero TLs": lambda d: d["trials"][0].__setitem__("tls", 0),
    "negative seconds": lambda d: d["trials"][0].__setitem__("seconds", -1.0),
    "an unknown learner": lambda d: d["trials"][0].__setitem__("learner", "x"),
    "grid parts as words": lambda d: d["grid"].__setitem__("parts", {"module": ["a"]}),
    "a root list": None,
}


@pytest.mark.parametrize("name", list(_EDITS))
def test_replot_of_an_edited_results_file_is_one_line_and_writes_nothing(
    small_results, tmp_path, capsys, name
):
    import copy

    doc = [1, 2] if _EDITS[name] is None else copy.deepcopy(small_results)
    if _EDITS[name] is not None:
        _EDITS[name](doc)
    src = tmp_path / "edited.json"
    src.write_text(json.dumps(doc))
    out = tmp_path / "out"
    code = main(["study", "complexity", "--replot", str(src), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "edited.json" in err[0] and "Traceback" not in err[0]
    assert not out.exists()


def test_the_unedited_small_results_replot(small_results, tmp_path):
    # the control of the test above: the file it edits replots as it is
    src = tmp_path / "small.json"
    src.write_text(json.dumps(small_results))
    assert main(["study", "complexity", "--replot", str(src), "--out", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out").is_dir()
