"""The CLI's contract: results as key: value lines last, one-line errors with exit 2."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from sbc.cli import main

ROOT = Path(__file__).resolve().parents[2]


def run(capsys, *argv: str) -> tuple[int, dict[str, str], str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    lines = dict(line.split(": ", 1) for line in out.strip().splitlines() if ": " in line)
    return code, lines, err


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["states", "--tls", "1"], "144"),
        (["states", "--tls", "3"], "11664"),
        (["states", "--tls", "1", "--no-rules"], "2296"),
        (["states", "--tls", "3", "--per-agent"], "144"),
        (["states", "--tls", "6", "--per-agent"], "144"),
    ],
)
def test_states(capsys, argv, expected):
    code, lines, _ = run(capsys, *argv)
    assert code == 0 and lines["states"] == expected


def test_solve(capsys):
    code, lines, _ = run(capsys, "solve", "--tls", "1")
    assert code == 0 and float(lines["optimal_mean_cycles"]) == pytest.approx(58.875)


def test_json_output(capsys):
    assert main(["--json", "states", "--tls", "1"]) == 0
    assert json.loads(capsys.readouterr().out)["states"] == 144


def test_learn_then_evaluate(capsys, tmp_path):
    out = tmp_path / "cm.json"
    code, lines, _ = run(
        capsys, "learn", "--tls", "1", "--agents", "single", "--episodes", "60000",
        "--seed", "1", "--out", str(out),
    )  # fmt: skip
    assert code == 0
    for key in ("episodes", "steps", "explored_states", "wall_seconds", "steps_per_second",
                "success_probability", "mean_cycles", "optimal_mean_cycles", "gap_percent"):  # fmt: skip
        assert key in lines
    assert (tmp_path / "cm.png").stat().st_size > 1000
    # the same file shows the same figures, whichever command prints them
    code, ev, _ = run(capsys, "evaluate", str(out))
    assert code == 0 and ev["method"] == "exact"
    for key in ("success_probability", "mean_cycles", "optimal_mean_cycles", "gap_percent"):
        assert ev[key] == lines[key]
    assert float(ev["success_probability"]) == 1.0
    # in percent, four decimals (0.0020 for 2e-5 of the optimum)
    assert re.fullmatch(r"\d+\.\d{4}", ev["gap_percent"]) and float(ev["gap_percent"]) <= 1
    code, sampled, _ = run(capsys, "evaluate", str(out), "--sampled", "--episodes", "5000")
    assert code == 0 and sampled["method"] == "sampled"
    half = float(sampled["mean_cycles_ci95"])
    assert abs(float(sampled["mean_cycles"]) - float(ev["mean_cycles"])) <= half
    code, _, err = run(capsys, "evaluate", str(out), "--episodes", "5000")
    assert code == 2 and "--sampled" in err


def test_learn_multi_prints_agent_figures(capsys, tmp_path):
    code, lines, _ = run(
        capsys, "learn", "--tls", "3", "--agents", "multi", "--shared-q", "--episodes", "3000",
        "--out", str(tmp_path / "m.json"),
    )  # fmt: skip
    assert code == 0
    assert lines["agent_states"] == "144"
    assert lines["shared_q"] == "true"
    assert 0 < int(lines["agent_explored_states"]) <= 144


@pytest.mark.parametrize(
    ("layout", "expected"),
    [(None, "693,693,3456"), ("layout_continuous.toml", "693,693,1800")],
)
def test_learn_prints_the_c_agents_states_of_its_belt(capsys, tmp_path, layout, expected):
    """The c agents see N_i where the belt moves one TL per decision (an indexed belt), not
    on a continuous belt: the printed state counts are those of the belt in use."""
    extra = [] if layout is None else ["--layout", str(ROOT / "examples" / "line" / layout)]
    code, lines, _ = run(
        capsys, "learn", "--tls", "3", "--agents", "multi", "--objective", "time", "--steps",
        "20000", "--out", str(tmp_path / "m.json"), *extra,
    )  # fmt: skip
    assert code == 0 and lines["agent_states"] == expected


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["states", "--tls", "0"], "--tls"),
        (["learn", "--episodes", "0"], "--episodes"),
        (["learn", "--seed", "-3"], "--seed"),
        (["learn", "--shared-q"], "--shared-q"),
        (["evaluate", "/nonexistent/cm.json"], "cannot read"),
        (["states", "--product", "/nonexistent.toml"], "cannot read"),
        (["learn", "--episodes", "10", "--out", "/nonexistent/dir/cm.json"], "cannot write"),
    ],
)
def test_bad_input_is_one_line_exit_2(capsys, argv, needle):
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1


def test_bad_argument_type_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["states", "--tls", "three"])
    assert e.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["learn", "--episodes", "-5"],
        ["learn", "--seed", "-1"],
        ["learn", "--tls", "0"],
        ["learn", "--agents", "single", "--shared-q"],
        ["learn", "--product", "/nonexistent.toml"],
    ],
)
def test_refused_learn_leaves_no_output(capsys, tmp_path, argv):
    code, _, _ = run(capsys, *argv, "--out", str(tmp_path / "cm.json"))
    assert code == 2
    assert list(tmp_path.iterdir()) == []


def test_debug_shows_the_traceback(capsys):
    from sbc.kernel.errors import CellError

    with pytest.raises(CellError):
        main(["--debug", "states", "--tls", "0"])
