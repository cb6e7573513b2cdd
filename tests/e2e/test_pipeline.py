"""The whole pipeline through the CLI: define a product, learn, evaluate, run on both
backends, and compare what they did."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sbc.cli import main
from tests.cli_output import error_lines

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "gearbox"


def cli(capsys, *argv: str) -> tuple[int, dict[str, str], str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    lines = dict(line.split(": ", 1) for line in out.strip().splitlines() if ": " in line)
    return code, lines, err


@pytest.fixture(scope="module")
def learned(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("e2e") / "gearbox.json"
    assert (
        main(
            [
                "learn",
                "--product",
                str(EXAMPLE / "product.toml"),
                "--agents",
                "multi",
                "--episodes",
                "20000",
                "--seed",
                "3",
                "--out",
                str(path),
            ]  # fmt: skip
        )
        == 0
    )
    return path


def test_learned_strategy_is_near_optimal(capsys, learned):
    capsys.readouterr()
    code, ev, _ = cli(capsys, "evaluate", str(learned))
    assert code == 0
    assert float(ev["success_probability"]) == 1.0
    assert 0 <= float(ev["gap_percent"]) <= 1


def _log(path: Path) -> list[tuple]:
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    return [(r["cycle"], tuple(r["state"]), r["action"], json.dumps(r["task"])) for r in rows]


@pytest.mark.parametrize("seed", [0, pytest.param(7, marks=pytest.mark.slow)])
def test_same_task_log_on_kinematic_and_pybullet(capsys, learned, tmp_path, seed):
    logs = {}
    for backend in ("kinematic", "pybullet"):
        log = tmp_path / f"{backend}.jsonl"
        code, res, err = cli(
            capsys, "run", str(learned), "--interface", backend, "--seed", str(seed),
            "--layout", str(EXAMPLE / "layout.toml"), "--log", str(log),
        )  # fmt: skip
        assert code == 0, err
        assert res["assembled"] == "true"
        assert res["deviations"] == "0"
        logs[backend] = _log(log)
    assert logs["kinematic"] == logs["pybullet"]
    tasks = [json.loads(t[3])["task"] for t in logs["pybullet"]]
    assert tasks.count("place") == 5 and tasks[-1] == "stop"


def test_run_matches_the_files_sequence_for_the_learner_seed(capsys, learned, tmp_path):
    """The file's task sequence is the rollout with the learner's seed: a run fed by the
    same seed sends exactly those tasks."""
    doc = json.loads(learned.read_text())
    log = tmp_path / "k.jsonl"
    code, _, err = cli(
        capsys, "run", str(learned), "--interface", "kinematic", "--seed", "3",
        "--layout", str(EXAMPLE / "layout.toml"), "--log", str(log),
    )  # fmt: skip
    assert code == 0, err
    sent = [json.loads(t[3]) for t in _log(log)]
    assert sent == doc["sequence"]


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--interface", "warp-drive"], "unknown interface"),
        (["--layout", str(EXAMPLE / "layout.toml"), "--robot", "kuka"], "robot 'kuka'"),
        (["--log", "/nonexistent/dir/log.jsonl", "--interface", "kinematic"], "cannot write"),
        (["--seed", "-1"], "--seed"),
        (["--max-cycles", "0", "--interface", "kinematic"], "--max-cycles"),
    ],
)
def test_bad_run_input_is_one_line(capsys, learned, extra, needle):
    code, _, err = cli(capsys, "run", str(learned), *extra)
    assert code == 2
    assert needle in err and len(error_lines(err)) == 1


def test_layout_of_another_product_is_refused(capsys, tmp_path):
    cm = tmp_path / "module.json"
    assert main(["learn", "--tls", "1", "--episodes", "30000", "--out", str(cm)]) == 0
    capsys.readouterr()
    code, _, err = cli(
        capsys, "run", str(cm), "--interface", "kinematic", "--layout", str(EXAMPLE / "layout.toml")
    )
    assert code == 2 and "is for product 'gearbox-5'" in err


@pytest.mark.slow
def test_demo_writes_everything(capsys, tmp_path):
    """`sbc demo`: learn with three agents, evaluate, run in PyBullet, record."""
    out = tmp_path / "demo"
    # The whole demo, at a small picture size: the software renderer's frames are most
    # of its time (the default 720x540 GIF's part sizes are tested without rendering).
    code, res, err = cli(capsys, "demo", "--out", str(out), "--size", "240x180")
    assert code == 0, err
    assert res["assembled"] == "true" and float(res["success_probability"]) == 1.0
    assert 0 <= float(res["gap_percent"]) <= 1
    for name in ("control_model.json", "learning_curve.png", "assembly.gif", "task_log.jsonl"):
        assert (out / name).stat().st_size > 0, name
    # The README's picture is the demo's curve: `sbc learn --tls 3 --agents multi --seed 1`
    # (the same learner; test_api checks that the CLI and the API draw the same bytes).
    readme_curve = Path(__file__).parents[2] / "docs" / "images" / "learning_curve.png"
    assert (out / "learning_curve.png").read_bytes() == readme_curve.read_bytes()
    from PIL import Image

    with Image.open(out / "assembly.gif") as gif:
        assert gif.n_frames > 20 and gif.size == (240, 180)


def test_unwritable_log_is_refused_before_the_run(capsys, learned, monkeypatch):
    import sbc.kernel.runtime

    def no_run(*a, **k):
        raise AssertionError("the run started before the output path was checked")

    monkeypatch.setattr(sbc.kernel.runtime, "run", no_run)
    code, _, err = cli(
        capsys, "run", str(learned), "--interface", "kinematic", "--log", "/nonexistent/l.jsonl",
        "--layout", str(EXAMPLE / "layout.toml"),
    )  # fmt: skip
    assert code == 2 and "cannot write" in err
