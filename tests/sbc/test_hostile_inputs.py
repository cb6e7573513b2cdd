"""A corpus of careless and malicious inputs: every one is refused with exit code 2 (or
the documented code), one line on stderr naming the file, field or value, no traceback,
and no file created, changed or left behind.

Each case is ``(name, files, argv, code, needle)``: ``files`` are written into a fresh
folder first (``{d}`` in any string is that folder), ``argv`` runs in-process through
``sbc.cli.main``, and the folder must look the same afterwards (plus ``keep`` files the
case expects to be created).
"""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest

from sbc.cli import main

PRODUCT = """
[product]
name = "tri"
rules = ["2 after 1", "3 after 1"]
[[parts]]
number = 1
[[parts]]
number = 2
[[parts]]
number = 3
"""

LAYOUT_LIKE = """
[belt]
tl1_xyz_m = [0.45, 0.40, 0.04]
[station]
center_xyz_m = [0.50, -0.20, 0.02]
[[parts]]
number = 1
"""


def _parts(n: int) -> str:
    return "".join(f"[[parts]]\nnumber = {i}\n" for i in range(1, n + 1))


CASES = [
    # 7. outputs that are inputs or other outputs
    (
        "out is the curve",
        {"p.toml": PRODUCT},
        ["learn", "--product", "{d}/p.toml", "--out", "{d}/o.png", "--episodes", "50"],
        2,
        "--curve",
    ),
    (
        "out is the product",
        {"p.toml": PRODUCT},
        ["learn", "--product", "{d}/p.toml", "--out", "{d}/p.toml", "--episodes", "50"],
        2,
        "is also the input --product",
    ),
    (
        "checkpoint is the out",
        {"p.toml": PRODUCT},
        ["learn", "--product", "{d}/p.toml", "--out", "{d}/cm.json", "--checkpoint", "{d}/cm.json"],
        2,
        "--checkpoint",
    ),
    (
        "log is the control model",
        {"cm.json": "@cm"},
        ["run", "{d}/cm.json", "--interface", "kinematic", "--log", "{d}/cm.json"],
        2,
        "is also the input FILE",
    ),
    # 8. devices, FIFOs, folders, symlinks to streams
    (
        "out is a device",
        {"p.toml": PRODUCT},
        ["learn", "--product", "{d}/p.toml", "--out", "/dev/null", "--episodes", "50"],
        2,
        "/dev/null",
    ),
    (
        "log is /dev/stdout",
        {"cm.json": "@cm"},
        ["run", "{d}/cm.json", "--interface", "kinematic", "--log", "/dev/stdout"],
        2,
        "/dev/stdout",
    ),
    (
        "out is a folder",
        {"p.toml": PRODUCT, "sub/x": "x"},
        ["learn", "--product", "{d}/p.toml", "--out", "{d}/sub", "--episodes", "50"],
        2,
        "is a folder",
    ),
    (
        "out is a FIFO",
        {"p.toml": PRODUCT, "pipe": "@fifo"},
        ["learn", "--product", "{d}/p.toml", "--out", "{d}/pipe", "--episodes", "50"],
        2,
        "FIFO",
    ),
    # 10. unbounded reads
    ("product is /dev/zero", {}, ["states", "--product", "/dev/zero"], 2, "not a regular file"),
    (
        "product is a FIFO",
        {"pipe": "@fifo"},
        ["states", "--product", "{d}/pipe"],
        2,
        "not a regular file",
    ),
    ("product is huge", {"big.toml": "@big"}, ["states", "--product", "{d}/big.toml"], 2, "MiB"),
    ("control model is /dev/zero", {}, ["evaluate", "/dev/zero"], 2, "not a regular file"),
    # 11. accepted but wrong
    (
        "rule instead of rules",
        {"p.toml": PRODUCT.replace("rules =", "rule =")},
        ["states", "--product", "{d}/p.toml"],
        2,
        "did you mean 'rules'",
    ),
    (
        "[cel] instead of [cell]",
        {"p.toml": PRODUCT + "\n[cel]\ntls = 2\n"},
        ["states", "--product", "{d}/p.toml"],
        2,
        "did you mean 'cell'",
    ),
    (
        "a layout as the product",
        {"l.toml": LAYOUT_LIKE},
        ["states", "--product", "{d}/l.toml"],
        2,
        "this is a layout file",
    ),
    (
        "a typo in a layout",
        {"cm.json": "@cm", "l.toml": "@layout:pich_m"},
        ["run", "{d}/cm.json", "--interface", "kinematic", "--layout", "{d}/l.toml"],
        2,
        "'pich_m' a typo of 'pitch_m'",
    ),
    (
        "an unknown layout table",
        {"cm.json": "@cm", "l.toml": "@layout:[stattion]"},
        ["run", "{d}/cm.json", "--interface", "kinematic", "--layout", "{d}/l.toml"],
        2,
        "did you mean 'station'",
    ),
    (
        "a product file as the layout",
        {"cm.json": "@cm", "p.toml": PRODUCT},
        ["run", "{d}/cm.json", "--interface", "kinematic", "--layout", "{d}/p.toml"],
        2,
        "this is a product file",
    ),
    (
        "a layout pinned to other rules",
        {
            "cm.json": "@cm",
            "l.toml": "@layout:pinned",
            "other.toml": PRODUCT.replace('"3 after 1"', '"3 after 2"'),
        },
        ["run", "{d}/cm.json", "--interface", "kinematic", "--layout", "{d}/l.toml"],
        2,
        "rules 2 after 1; 3 after 2",
    ),
    (
        "a typo in a robot file",
        {"cm.json": "@cm", "r.toml": "@robot:tcp_lnk"},
        ["run", "{d}/cm.json", "--interface", "kinematic", "--robot", "{d}/r.toml"],
        2,
        "'tcp_lnk' a typo of 'tcp_link'",
    ),
    # 12. tracebacks that must be one line
    (
        "TOML nested deeply",
        {"p.toml": "a = " + "[" * 100_000},
        ["states", "--product", "{d}/p.toml"],
        2,
        "p.toml",
    ),
    (
        "a rule with 5000 digits",
        {"p.toml": PRODUCT.replace('"3 after 1"', '"3 after ' + "9" * 5000 + '"')},
        ["states", "--product", "{d}/p.toml"],
        2,
        "expected a rule string",
    ),
    (
        "episodes beyond int64",
        {},
        ["learn", "--episodes", str(10**30), "--out", "{d}/cm.json"],
        2,
        "--episodes",
    ),
    (
        "max cycles beyond int64",
        {"cm.json": "@cm"},
        ["run", "{d}/cm.json", "--interface", "kinematic", "--max-cycles", str(10**30)],
        2,
        "--max-cycles",
    ),
    (
        "seed beyond int64",
        {"cm.json": "@cm"},
        ["run", "{d}/cm.json", "--interface", "kinematic", "--seed", str(10**20)],
        2,
        "--seed",
    ),
    (
        "a long product name",
        {"p.toml": PRODUCT.replace('"tri"', '"' + "x" * 5000 + '"')},
        ["states", "--product", "{d}/p.toml"],
        2,
        "product.name",
    ),
    # 13. valid input that used to hang: answered at once, or refused at once
    (
        "24 parts without rules: solve",
        {"p.toml": '[product]\nname = "free"\n' + _parts(24)},
        ["solve", "--product", "{d}/p.toml"],
        2,
        "states",
    ),
    # 15. control-model JSON
    (
        "1e999 in a control model",
        {"cm.json": "@cm:1e999"},
        ["evaluate", "{d}/cm.json"],
        2,
        "out of range",
    ),
    (
        "duplicate keys in a control model",
        {"cm.json": "@cm:dup"},
        ["evaluate", "{d}/cm.json"],
        2,
        "duplicate key",
    ),
    (
        "agents list of the wrong length",
        {"cm.json": "@cm:agents"},
        ["evaluate", "{d}/cm.json"],
        2,
        "one per TL",
    ),
    ("no trace", {"cm.json": "@cm:notrace"}, ["evaluate", "{d}/cm.json"], 2, "'trace'"),
    (
        "an unknown field",
        {"cm.json": "@cm:extra"},
        ["evaluate", "{d}/cm.json"],
        2,
        "did you mean 'strategy'",
    ),
    # 16. exit codes and leftovers
    ("demo with tls 0 makes no folder", {}, ["demo", "--tls", "0", "--out", "{d}/D"], 2, "--tls"),
    (
        "learn that fails leaves no checkpoint",
        {"p.toml": PRODUCT},
        [
            "learn",
            "--product",
            "{d}/p.toml",
            "--tls",
            "2",
            "--episodes",
            "40",
            "--checkpoint-every",
            "10",
            "--max-cycles",
            "1",
            "--out",
            "{d}/cm.json",
        ],
        2,
        "rollout",
    ),
    # 17. line files and sbc simulate
    (
        "plot is the line file",
        {"l.toml": "[buffer]\ncapacity = 1\n"},
        ["simulate", "--strategy", "greedy", "--line", "{d}/l.toml", "--plot", "{d}/l.toml"],
        2,
        "is also the input --line",
    ),
    (
        "line file is a folder",
        {"sub/x": ""},
        ["simulate", "--strategy", "greedy", "--line", "{d}/sub", "--plot", "none"],
        2,
        "a folder",
    ),
    (
        "line file is a layout",
        {"l.toml": LAYOUT_LIKE},
        ["simulate", "--strategy", "greedy", "--line", "{d}/l.toml", "--plot", "none"],
        2,
        "this is a layout file, not a line file",
    ),
    (
        "trace is not CSV",
        {"l.toml": '[arrivals]\nprocess = "trace"\nfile = "t.csv"\n', "t.csv": "\x00\xff"},
        ["simulate", "--strategy", "greedy", "--line", "{d}/l.toml", "--plot", "none"],
        2,
        "t.csv:1: expected the header",
    ),
    (
        "a weight that is not a number",
        {"l.toml": '[arrivals]\nprocess = "mix"\nweights = ["a"]\n'},
        ["simulate", "--strategy", "greedy", "--line", "{d}/l.toml", "--plot", "none"],
        2,
        "arrivals.weights",
    ),
    (
        "layout for a time objective that is missing",
        {},
        ["learn", "--objective", "time", "--layout", "{d}/none.toml", "--out", "{d}/cm.json"],
        2,
        "none.toml",
    ),
]


@pytest.fixture(scope="module")
def control_model_text(tmp_path_factory) -> str:
    """A valid control model (the greedy strategy of the 3-part product, c = 2)."""
    from control_models import build_control_model, control_model_text
    from control_models.baseline import GreedyStrategy
    from sbc.kernel.product import parse_product
    from sbc.kernel.textfile import parse_toml

    product = parse_product(parse_toml(PRODUCT, "p", ValueError))[0]
    greedy = GreedyStrategy(product, 2)
    cm = build_control_model(product, 2, greedy.action_for, seed=1)
    return control_model_text(cm)


def _materialise(d: Path, files: dict[str, str], cm_text: str) -> None:
    for name, content in files.items():
        path = d / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if content == "@fifo":
            os.mkfifo(path)
        elif content == "@big":
            path.write_text("# " + "x" * (5 * 1024 * 1024))
        elif content.startswith("@layout"):
            from importlib import resources

            text = resources.files("process_models").joinpath("data/layout_default.toml")
            text = text.read_text(encoding="utf-8")
            variant = content.partition(":")[2]
            if variant == "pinned":
                text = text.replace("[robot]", '[cell]\nproduct_file = "other.toml"\n\n[robot]', 1)
            elif variant.startswith("["):
                text = text.replace("[station]", variant, 1)
            else:
                text = text.replace("pitch_m =", f"{variant} =", 1)
            path.write_text(text)
        elif content.startswith("@robot"):
            from importlib import resources

            src = resources.files("process_models").joinpath("data/robots/panda.toml")
            text = src.read_text(encoding="utf-8").replace("tcp_link", "tcp_lnk", 1)
            # the URDF reference stays valid from the copy's folder
            path.write_text(text)
        elif content.startswith("@cm"):
            doc = json.loads(cm_text)
            variant = content.partition(":")[2]
            if variant == "notrace":
                del doc["trace"]
            elif variant == "agents":
                doc["agents"] = [{"agent": 1, "strategy": []}]
            elif variant == "extra":
                doc["strategi"] = doc["strategy"]
            text = json.dumps(doc)
            if variant == "1e999":
                text = text.replace('"tls": 2', '"tls": 2, "learner": {"alpha": 1e999}', 1)
            elif variant == "dup":
                text = text.replace('"tls": 2', '"tls": 2, "tls": 2', 1)
            path.write_text(text)
        else:
            path.write_text(content)


def _snapshot(d: Path) -> dict[str, tuple[int, float]]:
    return {
        str(p.relative_to(d)): (p.lstat().st_size, p.lstat().st_mtime_ns)
        for p in sorted(d.rglob("*"))
    }


@pytest.mark.parametrize(
    ("name", "files", "argv", "code", "needle"), CASES, ids=[c[0] for c in CASES]
)
def test_hostile_input_is_refused_cleanly(
    tmp_path, capsys, control_model_text, name, files, argv, code, needle
):
    _materialise(tmp_path, files, control_model_text)
    before = _snapshot(tmp_path)
    got = main([a.replace("{d}", str(tmp_path)) for a in argv])
    out, err = capsys.readouterr()
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("sbc: compiling")]
    assert got == code, (name, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    assert needle in lines[0], lines[0]
    assert _snapshot(tmp_path) == before  # nothing created, changed or left behind


def test_a_utf8_bom_is_accepted(tmp_path, capsys):
    path = tmp_path / "p.toml"
    path.write_bytes(b"\xef\xbb\xbf" + PRODUCT.encode())
    assert main(["states", "--product", str(path)]) == 0
    assert "states: 20" in capsys.readouterr().out  # 5 feasible assemblies x 4 belt values


def test_24_parts_without_rules_are_counted_at_once(tmp_path, capsys):
    path = tmp_path / "p.toml"
    path.write_text('[product]\nname = "free"\n' + _parts(24))
    assert main(["states", "--product", str(path)]) == 0
    assert f"states: {2**24 * 25}" in capsys.readouterr().out


def test_a_run_that_never_assembles_exits_3(tmp_path, capsys, control_model_text):
    path = tmp_path / "cm.json"
    path.write_text(control_model_text)
    assert main(["run", str(path), "--interface", "kinematic", "--max-cycles", "1"]) == 3
    assert "assembled: false" in capsys.readouterr().out


def test_json_output_never_holds_non_finite_numbers(capsys, monkeypatch):
    """A figure that is undefined (the mean cycles of a strategy that never completes)
    is null in --json output and n/a in key: value output, never NaN."""
    import argparse

    from sbc import cli

    class Fake:
        HELP = "fake"

        @staticmethod
        def add_arguments(p: argparse.ArgumentParser) -> None:
            pass

        @staticmethod
        def execute(args: argparse.Namespace) -> dict:
            return {"mean_cycles": float("nan"), "nested": [float("inf")]}

    monkeypatch.setattr(cli, "_available", lambda *only: {"fake": Fake})
    assert main(["--json", "fake"]) == 0
    assert json.loads(capsys.readouterr().out) == {"mean_cycles": None, "nested": [None]}
    assert main(["fake"]) == 0
    assert "mean_cycles: n/a" in capsys.readouterr().out


def test_writing_to_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    import sbc.kernel.atomic as atomic

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic.os, "fsync", full)
    path = tmp_path / "p.toml"
    path.write_text(PRODUCT)
    code = main(["learn", "--product", str(path), "--episodes", "200", "--out",
                 str(tmp_path / "cm.json")])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "No space left on device" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.toml"]
