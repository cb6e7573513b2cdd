"""The complexity study: grid planning, trials, backends, report and CLI on tiny grids."""

from __future__ import annotations

import json
import math
import sys
import time

import pytest

from learning.study import grid as G
from learning.study.backends import LocalExecutor, SerialExecutor, make_backend
from learning.study.report import (
    _censored_median,
    aggregate,
    c_dependence,
    fits,
    loglog_fit,
    markdown,
    write_report,
)
from learning.study.runner import FORMAT, run_study
from learning.study.trial import CURVE_COLUMNS, run_task
from sbc.cli import main
from sbc.errors import ConfigError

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
        "seeds": (1, 2),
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


def test_plan_skips_cells_with_reasons():
    grid = tiny(parts={"module": (8,)}, tls=(1, 4, 5), max_solver_states=200_000)
    p = G.plan(grid)
    reasons = {(s["tls"], s["learner"]): s["reason"] for s in p.skipped}
    # c = 4 (104,976 states) is solved, but one agent is capped at c = 3
    assert "c = 4 > cap 3" in reasons[(4, "single")]
    assert (4, "multi") not in reasons
    # c = 5 (944,784 states): no exact optimum, so no learner runs in the cell
    for learner in G.LEARNERS:
        assert "exact optimum infeasible" in reasons[(5, learner)]
        assert "944,784 states > cap 200,000" in reasons[(5, learner)]
    assert {s["kind"] for s in p.solves} == {"solve"}
    assert [s["tls"] for s in p.solves] == [1, 4]  # cheapest first
    assert len(p.cells) == 3  # state counts of every cell, run or not
    assert p.n_tasks == 2 + (3 + 2) * len(grid.seeds)


def test_single_agent_state_cap():
    p = G.plan(tiny(parts={"module": (8,)}, tls=(3,), max_single_states=10_000))
    assert [s["learner"] for s in p.skipped] == ["single"]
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
def test_serial_study_runs_every_task(serial_results):
    r = serial_results
    assert r["format"] == FORMAT
    assert len(r["solves"]) == 6 and all(s["status"] == "ok" for s in r["solves"])
    assert len(r["trials"]) == 6 * 3 * 2
    assert all(t["status"] == "ok" and t["reached"] for t in r["trials"])
    json.dumps(r, allow_nan=False)
    # c = 1: one agent with its own Q-matrix is one agent sharing it; same draws
    by = {(t["family"], t["n"], t["tls"], t["learner"], t["seed"]): t for t in r["trials"]}
    for (fam, n, c, learner, seed), t in by.items():
        if c == 1 and learner == "multi-shared":
            assert t["steps"] == by[(fam, n, c, "multi", seed)]["steps"]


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
    t0 = time.perf_counter()
    with pytest.raises(RuntimeError), LocalExecutor(workers=1) as executor:
        executor.submit(run_task, endless)
        time.sleep(1.0)
        raise RuntimeError("stop")
    assert time.perf_counter() - t0 < 20


def test_aggregate_fits_and_markdown(serial_results):
    rows = aggregate(serial_results)
    assert len(rows) == 6 * 3
    row = next(r for r in rows if (r["family"], r["n"], r["tls"]) == ("module", 8, 3))
    assert row["env_states"] == 11664 and row["agent_states"] == 144
    assert row["reached"] == row["seeds"] == 2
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


def test_write_report_writes_table_plots_and_json(serial_results, tmp_path):
    files = write_report(serial_results, tmp_path)
    for key in (
        "results",
        "table",
        "summary_plot",
        "states_plot",
        "time_plot_module",
        "c_plot_chain",
    ):
        assert (tmp_path / files[key].split("/")[-1]).stat().st_size > 0
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["summary"]["ours"]["states_c3"] == 11664
    assert (tmp_path / "time_vs_n_chain.png").read_bytes()[:4] == b"\x89PNG"
    assert not list(tmp_path.glob(".*tmp"))  # atomic writes leave no temporaries


def test_loglog_fit_and_censored_median():
    slope, intercept, r2 = loglog_fit([2, 4, 8, 16], [3 * n**2 for n in (2, 4, 8, 16)])
    assert slope == pytest.approx(2) and math.exp(intercept) == pytest.approx(3)
    assert r2 == pytest.approx(1)
    assert _censored_median([1, None, 3]) == 3
    assert _censored_median([1, None, None]) is None
    assert _censored_median([1, 2, None, None]) is None


# -- CLI ----------------------------------------------------------------------------------
def test_cli_quick_on_a_tiny_grid(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(G, "quick_grid", lambda: tiny(parts={"chain": (3, 4, 5)}, tls=(1, 2)))
    out = tmp_path / "study"
    code = main(["study", "complexity", "--quick", "--backend", "serial", "--out", str(out)])
    lines = dict(x.split(": ", 1) for x in capsys.readouterr().out.splitlines())
    assert code == 0
    assert lines["grid"] == "tiny" and lines["errors"] == "0"
    assert int(lines["trials"]) == 3 * 2 * 3 * 2
    assert (out / "table.md").exists() and (out / "time_vs_n_chain.png").exists()
    # rebuild the report from the JSON alone
    code = main(["study", "complexity", "--replot", str(out / "results.json"), "--out", str(out)])
    assert code == 0 and "trials: 36" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--address", "auto"], "--address: only valid with --backend ray"),
        (["--workers", "0"], "--workers"),
        (["--seeds", "0"], "--seeds"),
        (["--families", "gearbox"], "unknown family"),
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


def test_cli_out_must_be_a_folder(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["study", "complexity", "--quick", "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err


def test_unknown_backend():
    with pytest.raises(ConfigError):
        make_backend("slurm")


def test_ray_missing_is_a_clear_config_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` fail
    with pytest.raises(ConfigError, match=r"Ray is not installed \(pip install 'sbc\[ray\]'\)"):
        make_backend("ray")


# -- Ray ----------------------------------------------------------------------------------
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
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=f"cannot reach a Ray cluster at ray://{address}"):
        make_backend("ray", address=f"ray://{address}")
    code = main(["study", "complexity", "--quick", "--backend", "ray", "--address", address])
    err = capsys.readouterr().err
    assert code == 2 and address in err and len(err.strip().splitlines()) == 1
    assert time.perf_counter() - t0 < 10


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
    import types

    hung = types.SimpleNamespace(is_initialized=lambda: False, init=lambda **kw: time.sleep(30))
    monkeypatch.setitem(sys.modules, "ray", hung)
    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)
        address = f"127.0.0.1:{srv.getsockname()[1]}"
        t0 = time.perf_counter()
        with pytest.raises(ConfigError, match=f"Ray did not connect to {address} within 0.5 s"):
            make_backend("ray", address=address, connect_timeout=0.5)
        assert time.perf_counter() - t0 < 5
    with pytest.raises(ConfigError, match="--connect-timeout: expected a positive number"):
        make_backend("ray", address=address, connect_timeout=0)
