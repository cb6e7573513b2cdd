"""The command line of production-aware control: --objective time, sbc simulate,
sbc learn --on line."""

from __future__ import annotations

import pytest

from sbc.cli import main

PRODUCT = """
[product]
name = "three"
rules = ["2 after 1", "3 after 1"]

[[parts]]
number = 1
name = "base"

[[parts]]
number = 2
name = "a"

[[parts]]
number = 3
name = "b"
"""


def run(capsys, *argv: str) -> tuple[int, dict[str, str], str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    lines = dict(line.split(": ", 1) for line in out.strip().splitlines() if ": " in line)
    return code, lines, err


@pytest.fixture()
def product(tmp_path):
    path = tmp_path / "three.toml"
    path.write_text(PRODUCT)
    return str(path)


def test_solve_in_seconds(capsys):
    code, lines, _ = run(capsys, "solve", "--tls", "3", "--objective", "time")
    assert code == 0 and lines["belt"] == "indexed, 1 s per cycle"
    assert 80 < float(lines["optimal_mean_seconds"]) < 90


def test_learn_in_seconds_then_evaluate_either_way(capsys, tmp_path, product):
    out = tmp_path / "cm.json"
    code, lines, _ = run(
        capsys, "learn", "--product", product, "--tls", "2", "--agents", "multi",
        "--objective", "time", "--episodes", "4000", "--out", str(out),
    )  # fmt: skip
    assert code == 0 and lines["objective"] == "time" and lines["management"] == "defer"
    assert float(lines["gap_percent"]) <= 1
    code, ev, _ = run(capsys, "evaluate", str(out))  # the recorded timing
    assert code == 0 and ev["objective"] == "time"
    for key in ("mean_seconds", "optimal_mean_seconds", "gap_percent", "robot_utilisation"):
        assert ev[key] == lines[key]
    code, cyc, _ = run(capsys, "evaluate", str(out), "--objective", "cycles")
    assert code == 0 and "optimal_mean_cycles" in cyc
    code, _, err = run(capsys, "evaluate", str(out), "--sampled")
    assert code == 2 and "sbc simulate" in err


def test_time_options_need_the_time_objective(capsys, tmp_path):
    layout = tmp_path / "x.toml"
    layout.write_text("")  # there (a missing one is reported first, before anything)
    code, _, err = run(capsys, "solve", "--layout", str(layout))
    assert code == 2 and "--layout: only with --objective time" in err
    code, _, err = run(capsys, "learn", "--management", "value", "--out", str(tmp_path / "a.json"))
    assert code == 2 and "--management: only valid with --agents multi" in err


def test_simulate_compares_strategies(capsys, tmp_path, product):
    plot = tmp_path / "runs.png"
    code, lines, _ = run(
        capsys, "simulate", "--product", product, "--tls", "3", "--hours", "2",
        "--strategy", "greedy", "--strategy", "time-optimal", "--plot", str(plot),
    )  # fmt: skip
    assert code == 0 and plot.stat().st_size > 10_000
    for name in ("greedy", "time-optimal"):
        assert float(lines[f"{name}.modules_per_hour"]) > 100
        assert lines[f"{name}.parts_passed_by"].isdigit()
    assert float(lines["time-optimal.model_seconds_per_module"]) <= float(
        lines["greedy.model_seconds_per_module"]
    )
    # the same seed gives the same figures (simulated time only)
    code, again, _ = run(
        capsys, "simulate", "--product", product, "--tls", "3", "--hours", "2",
        "--strategy", "greedy", "--strategy", "time-optimal", "--plot", "none",
    )  # fmt: skip
    assert code == 0 and "plot" not in again
    same = lambda d: {k: v for k, v in d.items() if k not in ("plot", "wall_seconds")}  # noqa: E731
    assert same(again) == same(lines)


def test_simulate_a_line_file_and_its_errors(capsys, tmp_path, product):
    line = tmp_path / "line.toml"
    line.write_text('[arrivals]\nprocess = "poisson"\nrate_per_s = 0.05\n[buffer]\ncapacity = 0\n')
    code, lines, _ = run(
        capsys, "simulate", "--product", product, "--tls", "2", "--hours", "1",
        "--strategy", "greedy", "--line", str(line), "--plot", "none",
    )  # fmt: skip
    assert code == 0 and lines["buffer_capacity"] == "0" and lines["arrivals"] == "poisson"
    assert lines["model_seconds_per_module"] == "n/a" and "note" in lines
    line.write_text("[buffer]\ncapasity = 3\n")
    code, _, err = run(capsys, "simulate", "--strategy", "greedy", "--line", str(line))
    assert code == 2 and "did you mean 'capacity'" in err and len(err.strip().splitlines()) == 1
    code, _, err = run(capsys, "simulate", "--strategy", "greedy", "--hours", "0")
    assert code == 2 and "--hours" in err
    code, _, err = run(capsys, "simulate")
    assert code == 2 and "nothing to simulate" in err


def test_learn_on_the_line_then_simulate_it(capsys, tmp_path, product):
    out = tmp_path / "online.json"
    code, lines, _ = run(
        capsys, "learn", "--on", "line", "--product", product, "--tls", "2", "--agents",
        "multi", "--episodes", "1500", "--out", str(out),
    )  # fmt: skip
    assert code == 0 and lines["trained_on"] == "line" and float(lines["simulated_hours"]) > 1
    code, sim, _ = run(capsys, "simulate", str(out), "--strategy", "greedy", "--hours", "1",
                       "--plot", "none")  # fmt: skip
    assert code == 0 and "online.modules_per_hour" in sim and "greedy.modules_per_hour" in sim
    code, _, err = run(capsys, "learn", "--on", "line", "--objective", "cycles")
    assert code == 2 and "seconds" in err
