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
from tests.cli_output import error_lines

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
    lines = error_lines(err)
    assert got == code, (name, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    assert needle in lines[0], lines[0]
    assert _snapshot(tmp_path) == before  # nothing created, changed or left behind


def test_a_utf8_bom_is_accepted(tmp_path, capsys):
    path = tmp_path / "p.toml"
    path.write_bytes(b"\xef\xbb\xbf" + PRODUCT.encode())
    assert main(["states", "--product", str(path), "--tls", "1"]) == 0
    assert "states: 20" in capsys.readouterr().out  # 5 feasible assemblies x 4 belt values


def test_24_parts_without_rules_are_counted_at_once(tmp_path, capsys):
    path = tmp_path / "p.toml"
    path.write_text('[product]\nname = "free"\n' + _parts(24))
    assert main(["states", "--product", str(path), "--tls", "1"]) == 0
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
    printed = json.loads(capsys.readouterr().out)
    assert printed.pop("wall_seconds") >= 0  # every command's, added by the command line
    assert printed == {"mean_cycles": None, "nested": [None]}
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
    err = error_lines(capsys.readouterr().err)
    assert code == 2 and len(err) == 1 and "No space left on device" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.toml"]


# -- issue 27: the newer surfaces (line files, traces, layouts, time models, outputs) -------
# Each case is ``(name, files, argv, needles)``: like CASES, but every needle must be in
# the one line on stderr (the key and its range), the exit code is 2, and every file
# in the folder must be byte-identical afterwards (symlinks: the same target), with no
# file added.


def _layout(replace: dict[str, str] | None = None, extra: str = "") -> str:
    from importlib import resources

    text = resources.files("process_models").joinpath("data/layout_default.toml")
    text = text.read_text(encoding="utf-8")
    for old, new in (replace or {}).items():
        assert old in text, old
        text = text.replace(old, new, 1)
    return text + extra


def _obstacle(size: str, center: str, name: str = "box") -> str:
    return f'\n[[obstacles]]\nname = "{name}"\nsize_m = {size}\ncenter_xyz_m = {center}\n'


BIG = "9" * 5000
TRI = ["--product", "{d}/p.toml"]
SIM = ["simulate", "--strategy", "greedy", *TRI, "--plot", "none", "--hours", "0.1"]
CHECK = ["layout", "check", "{d}/l.toml", *TRI, "--tls", "3"]
TRACE_LINE = '[arrivals]\nprocess = "trace"\nfile = "t.csv"\n'
TRACE = "time_s,part\n1.5,1\n2.0,3\n"

TRACEBACKS = [
    (
        "mix weights whose sum overflows",
        {"p.toml": PRODUCT, "l.toml": '[arrivals]\nprocess = "mix"\nweights = [1e300, 1e308, 1e308, 1e308]\n'},
        [*SIM, "--line", "{d}/l.toml"],
        ("arrivals.weights", "finite sum > 0"),
    ),
    (
        "poisson weights whose sum overflows",
        {"p.toml": PRODUCT, "l.toml": '[arrivals]\nprocess = "poisson"\nrate_per_s = 0.3\nweights = [1e308, 1e308, 1e308]\n'},
        [*SIM, "--line", "{d}/l.toml"],
        ("arrivals.weights", "finite sum > 0"),
    ),
    (
        "a 5000-digit integer in a layout",
        {"p.toml": PRODUCT, "l.toml": _layout({"pitch_m = 0.10": f"pitch_m = {BIG}"})},
        CHECK,
        ("belt.pitch_m", "> 0 and <= 2 m", "5000 digits"),
    ),
    (
        "a 5000-digit integer in a layout's parts",
        {"p.toml": PRODUCT, "l.toml": _layout({"number = 8 ": f"number = {BIG} "})},
        CHECK,
        ("parts[7].number", "1..24"),
    ),
    (
        "a 5000-digit integer in a product",
        {"p.toml": PRODUCT + f"[cell]\ntls = {BIG}\n"},
        ["states", *TRI],
        ("cell.tls", "1..8", "5000 digits"),
    ),
    (
        "a 5000-digit integer in a line file",
        {"p.toml": PRODUCT, "l.toml": f"[buffer]\ncapacity = {BIG}\n"},
        [*SIM, "--line", "{d}/l.toml"],
        ("buffer.capacity", "0..100,000"),
    ),
    (
        "a product name with a newline",
        {"p.toml": PRODUCT.replace('"tri"', '"tri\\nangle"')},
        ["states", *TRI],
        ("product.name", "one line of printable characters"),
    ),
    (
        "a part name with a tab",
        {"p.toml": PRODUCT.replace("number = 2\n", 'number = 2\nname = "a\\tb"\n')},
        ["states", *TRI],
        ("parts[1].name", "one line of printable characters"),
    ),
    (
        "learn --max-cycles 10**20",
        {"p.toml": PRODUCT},
        ["learn", *TRI, "--max-cycles", str(10**20), "--out", "{d}/cm.json"],
        ("--max-cycles", "1..10,000,000", str(10**20)),
    ),
    (
        "learn --out a symlink loop",
        {"p.toml": PRODUCT, "a": "@link:b", "b": "@link:a"},
        ["learn", *TRI, "--out", "{d}/a", "--episodes", "50"],
        ("{d}/a", "symlink loop"),
    ),
    (
        "layout init --out a symlink loop",
        {"p.toml": PRODUCT, "a": "@link:a"},
        ["layout", "init", *TRI, "--tls", "2", "--out", "{d}/a"],
        ("{d}/a", "symlink loop"),
    ),
    (
        "an obstacle of infinite size",
        {"p.toml": PRODUCT, "l.toml": _layout(extra=_obstacle("[inf, 0.1, 0.1]", "[0.0, 0.9, 0.5]"))},
        CHECK,
        ("obstacles[0].size_m", "> 0 and <= 20 m", "inf"),
    ),
    (
        "an obstacle at nan",
        {"p.toml": PRODUCT, "l.toml": _layout(extra=_obstacle("[0.1, 0.1, 0.1]", "[nan, 0.9, 0.5]"))},
        CHECK,
        ("obstacles[0].center_xyz_m", "-10..10 m", "nan"),
    ),
    (
        "a robot file with an infinite jerk",
        {"cm.json": "@cm", "r.toml": "@robot:jerk"},
        ["run", "{d}/cm.json", "--interface", "kinematic", "--robot", "{d}/r.toml"],
        ("limits.max_jerk_rad_s3", "> 0 and <= 1e+07"),
    ),
]  # fmt: skip

SILENTLY_WRONG = [
    (
        "a trace time written 1_0",
        {"p.toml": PRODUCT, "l.toml": TRACE_LINE, "t.csv": "time_s,part\n1_0,1\n"},
        [*SIM, "--line", "{d}/l.toml"],
        ("t.csv:2", "time_s", "plain decimal", "'1_0'"),
    ),
    (
        "a trace time written inf",
        {"p.toml": PRODUCT, "l.toml": TRACE_LINE, "t.csv": "time_s,part\n1,1\ninf,2\n"},
        [*SIM, "--line", "{d}/l.toml"],
        ("t.csv:3", "time_s", "plain decimal"),
    ),
    (
        "a trace part written 0x2",
        {"p.toml": PRODUCT, "l.toml": TRACE_LINE, "t.csv": "time_s,part\n1,0x2\n"},
        [*SIM, "--line", "{d}/l.toml"],
        ("t.csv:2", "part", "1..3"),
    ),
    (
        "trace times out of order",
        {"p.toml": PRODUCT, "l.toml": TRACE_LINE, "t.csv": "time_s,part\n5,1\n1.5,2\n"},
        [*SIM, "--line", "{d}/l.toml"],
        ("t.csv:3", "time_s", "non-decreasing"),
    ),
    (
        "a line name that forges a key: value line",
        {"p.toml": PRODUCT, "l.toml": '[line]\nname = "a\\nb: c"\n'},
        [*SIM, "--line", "{d}/l.toml"],
        ("line.name", "one line of printable characters"),
    ),
    (
        "an obstacle name with a newline",
        {"p.toml": PRODUCT, "l.toml": _layout(extra=_obstacle("[0.1, 0.1, 0.1]", "[0.0, 0.9, 0.5]", "a\\nb"))},
        CHECK,
        ("obstacles[0].name", "one line of printable characters"),
    ),
    (
        "clearance nan",
        {"p.toml": PRODUCT, "l.toml": _layout({"clearance_m = 0.005": "clearance_m = nan"})},
        CHECK,
        ("motion.clearance_m", "0..0.2 m", "nan"),
    ),
    (
        "approach height inf",
        {"p.toml": PRODUCT, "l.toml": _layout({"approach_height_m = 0.10": "approach_height_m = inf"})},
        CHECK,
        ("motion.approach_height_m", "0.01..1 m"),
    ),
    (
        "pitch 0",
        {"p.toml": PRODUCT, "l.toml": _layout({"pitch_m = 0.10": "pitch_m = 0"})},
        CHECK,
        ("belt.pitch_m", "> 0 and <= 2 m", "got 0"),
    ),
    (
        "pitch nan",
        {"p.toml": PRODUCT, "l.toml": _layout({"pitch_m = 0.10": "pitch_m = nan"})},
        CHECK,
        ("belt.pitch_m", "> 0 and <= 2 m", "nan"),
    ),
    (
        "pitch shorter than a part",
        {"p.toml": PRODUCT, "l.toml": _layout({"pitch_m = 0.10": "pitch_m = 0.03"})},
        CHECK,
        ("belt.pitch_m", "0.03 m", "longest part along the belt"),
    ),
    (
        "an obstacle enclosing the robot base",
        {"p.toml": PRODUCT, "l.toml": _layout(extra=_obstacle("[0.3, 0.3, 0.3]", "[0.0, 0.0, 0.1]", "cage"))},
        CHECK,
        ("obstacles[0]", "'cage' encloses the robot base"),
    ),
    (
        "an obstacle enclosing the station",
        {"p.toml": PRODUCT, "l.toml": _layout(extra=_obstacle("[0.2, 0.2, 0.2]", "[0.5, -0.2, 0.05]"))},
        CHECK,
        ("obstacles[0]", "encloses the station"),
    ),
    (
        "an obstacle enclosing a TL",
        {"p.toml": PRODUCT, "l.toml": _layout(extra=_obstacle("[0.05, 0.05, 0.05]", "[0.35, 0.40, 0.05]"))},
        CHECK,
        ("obstacles[0]", "encloses TL 2"),
    ),
    (
        "an indexed belt of 1e-100 s",
        {"p.toml": PRODUCT, "l.toml": _layout({"cycle_s = 1.0 ": "cycle_s = 1e-100 "})},
        ["learn", *TRI, "--tls", "2", "--objective", "time", "--layout", "{d}/l.toml", "--out", "{d}/cm.json"],
        ("belt.cycle_s", "0.001..3600 s", "1e-100"),
    ),
    (
        "learn --on line --curve",
        {"p.toml": PRODUCT},
        ["learn", "--on", "line", *TRI, "--tls", "2", "--curve", "{d}/c.png", "--out", "{d}/cm.json"],
        ("--curve", "not with --on line"),
    ),
]  # fmt: skip

HANGS = [
    (
        "a continuous belt of 1e-6 s",
        {"p.toml": PRODUCT, "l.toml": _layout({'mode = "indexed"': 'mode = "continuous"', "cycle_s = 1.0 ": "cycle_s = 1e-6 "})},
        [*SIM, "--layout", "{d}/l.toml"],
        ("belt.cycle_s", "0.001..3600 s"),
    ),
    (
        "5000 obstacles",
        {"p.toml": PRODUCT, "l.toml": _layout(extra="".join(_obstacle("[0.01, 0.01, 0.01]", f"[{-3 + i / 1000}, 2.0, 1.0]", f"o{i}") for i in range(5000)))},
        CHECK,
        ("field 'obstacles'", "at most 200 obstacles", "5000"),
    ),
    (
        "a poisson rate of a million parts per second",
        {"p.toml": PRODUCT, "l.toml": '[arrivals]\nprocess = "poisson"\nrate_per_s = 1e6\n[buffer]\non_full = "lose"\n'},
        [*SIM, "--line", "{d}/l.toml"],
        ("arrivals.rate_per_s", "1e-09..1000 parts/s"),
    ),
]  # fmt: skip

DESTROYED = [
    (
        "simulate --plot is the trace",
        {"p.toml": PRODUCT, "l.toml": TRACE_LINE, "t.csv": TRACE},
        ["simulate", "--strategy", "greedy", *TRI, "--line", "{d}/l.toml", "--plot", "{d}/t.csv"],
        ("--plot", "is also the input arrivals.file of"),
    ),
    (
        "simulate --plot is a symlink to the trace",
        {"p.toml": PRODUCT, "l.toml": TRACE_LINE, "t.csv": TRACE, "plot.png": "@link:t.csv"},
        ["simulate", "--strategy", "greedy", *TRI, "--line", "{d}/l.toml", "--plot", "{d}/plot.png"],
        ("--plot", "arrivals.file of"),
    ),
    (
        "simulate --plot is a hard link to the trace",
        {"p.toml": PRODUCT, "l.toml": TRACE_LINE, "t.csv": TRACE, "plot.png": "@hardlink:t.csv"},
        ["simulate", "--strategy", "greedy", *TRI, "--line", "{d}/l.toml", "--plot", "{d}/plot.png"],
        ("--plot", "arrivals.file of"),
    ),
    (
        "learn --on line --out is the trace",
        {"p.toml": PRODUCT, "l.toml": TRACE_LINE, "t.csv": TRACE},
        ["learn", "--on", "line", *TRI, "--tls", "2", "--line", "{d}/l.toml", "--out", "{d}/t.csv"],
        ("--out", "is also the input arrivals.file of"),
    ),
    (
        "run --log is the pinned server certificate",
        {"cm.json": "@cm", "server.der": "certificate"},
        ["run", "{d}/cm.json", "--interface", "opcua", "--server-cert", "{d}/server.der", "--log", "{d}/server.der"],
        ("--log", "is also the input --server-cert"),
    ),
    (
        "run --log is the client key of --cert-dir",
        {"cm.json": "@cm", "certs/client-key.pem": "key"},
        ["run", "{d}/cm.json", "--interface", "opcua", "--cert-dir", "{d}/certs", "--log", "{d}/certs/client-key.pem"],
        ("--log", "--cert-dir"),
    ),
    (
        "run --log is a trusted certificate",
        {"cm.json": "@cm", "trust/server.der": "certificate"},
        ["run", "{d}/cm.json", "--interface", "opcua", "--trust-dir", "{d}/trust", "--log", "{d}/trust/server.der"],
        ("--log", "--trust-dir"),
    ),
    (
        "run --log is the layout's product file",
        {"cm.json": "@cm", "l.toml": "@layout:pinned", "other.toml": PRODUCT},
        ["run", "{d}/cm.json", "--interface", "kinematic", "--layout", "{d}/l.toml", "--log", "{d}/other.toml"],
        ("--log", "cell.product_file of"),
    ),
]  # fmt: skip


def _materialise_27(d: Path, files: dict[str, str], cm_text: str) -> None:
    links = {k: v for k, v in files.items() if v.startswith(("@link:", "@hardlink:"))}
    _materialise(d, {k: v for k, v in files.items() if k not in links}, cm_text)
    for name, content in links.items():
        kind, _, target = content.partition(":")
        if kind == "@link":
            os.symlink(target, d / name)
        else:
            os.link(d / target, d / name)
    if any(v == "@robot:jerk" for v in files.values()):
        path = d / next(k for k, v in files.items() if v == "@robot:jerk")
        text = path.read_text().replace("tcp_lnk", "tcp_link")
        path.write_text(text.replace("7500.0, 3750.0", "inf, 3750.0", 1))


def _contents(d: Path) -> dict[str, object]:
    """Every entry under ``d``: a symlink's target, a file's bytes, a folder."""
    out: dict[str, object] = {}
    for p in sorted(d.rglob("*")):
        key = str(p.relative_to(d))
        if p.is_symlink():
            out[key] = ("link", os.readlink(p))
        elif p.is_dir():
            out[key] = "folder"
        else:
            out[key] = p.read_bytes()
    return out


def _refused(tmp_path, capsys, cm_text, files, argv, needles) -> None:
    _materialise_27(tmp_path, files, cm_text)
    before = _contents(tmp_path)
    got = main([a.replace("{d}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err
    lines = error_lines(err)
    assert got == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle.replace("{d}", str(tmp_path)) in lines[0], (needle, lines[0])
    assert _contents(tmp_path) == before  # inputs byte-identical, nothing added


def _ids(cases: list) -> list[str]:
    return [c[0] for c in cases]


@pytest.mark.parametrize(("name", "files", "argv", "needles"), TRACEBACKS, ids=_ids(TRACEBACKS))
def test_a_traceback_is_now_one_line(
    tmp_path, capsys, control_model_text, name, files, argv, needles
):
    _refused(tmp_path, capsys, control_model_text, files, argv, needles)


@pytest.mark.parametrize(
    ("name", "files", "argv", "needles"), SILENTLY_WRONG, ids=_ids(SILENTLY_WRONG)
)
def test_an_input_accepted_silently_and_wrong_is_refused(
    tmp_path, capsys, control_model_text, name, files, argv, needles
):
    _refused(tmp_path, capsys, control_model_text, files, argv, needles)


@pytest.mark.parametrize(("name", "files", "argv", "needles"), HANGS, ids=_ids(HANGS))
def test_an_input_that_hung_is_refused_at_once(
    tmp_path, capsys, control_model_text, name, files, argv, needles
):
    _refused(tmp_path, capsys, control_model_text, files, argv, needles)


@pytest.mark.parametrize(("name", "files", "argv", "needles"), DESTROYED, ids=_ids(DESTROYED))
def test_an_output_that_would_destroy_an_input_is_refused(
    tmp_path, capsys, control_model_text, name, files, argv, needles
):
    _refused(tmp_path, capsys, control_model_text, files, argv, needles)


class _FullDisk:
    """A staged file on a full disk: the first writes fit ``room`` bytes, then every write
    fails with ENOSPC, and so does the flush on close (what a buffered file does)."""

    def __init__(self, fh, room: int = 64) -> None:
        self._fh, self._room, self._full = fh, room, False

    def _fail(self) -> None:
        self._full = True
        raise OSError(errno.ENOSPC, "No space left on device")

    def write(self, data):
        if len(data) > self._room:
            self._fh.write(data[: self._room])
            self._room = 0
            self._fail()
        self._room -= len(data)
        return self._fh.write(data)

    def flush(self) -> None:
        if self._full:
            self._fail()
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()
        if self._full:
            self._fail()

    def fileno(self) -> int:  # Pillow would write to the descriptor itself, past us
        import io

        raise io.UnsupportedOperation("fileno")

    def __getattr__(self, name):
        return getattr(self._fh, name)


def _renderable_kinematic(**kwargs):
    """The kinematic cell with a camera that sees grey (a recording without pybullet)."""
    import numpy as np

    from interfaces.kinematic import KinematicInterface
    from sbc.kernel.contracts import NotifiesSteps, Renders

    class Rendering(KinematicInterface, Renders, NotifiesSteps):
        def render_rgb(self, width, height, view="cell"):
            return np.full((height, width, 3), 128, dtype=np.uint8)

        def add_step_listener(self, fn):
            pass

        def remove_step_listener(self, fn):
            pass

    return Rendering(**kwargs)


DISK_FULL = [
    ("run --record GIF", ["run", "{d}/cm.json", "--interface", "rendering", "--record", "{d}/r.gif", "--size", "32x24"], "r.gif"),
    ("run --record WebP", ["run", "{d}/cm.json", "--interface", "rendering", "--record", "{d}/r.webp", "--size", "32x24"], "r.webp"),
    ("run --log", ["run", "{d}/cm.json", "--interface", "kinematic", "--log", "{d}/run.log"], "run.log"),
    ("simulate --plot", [*SIM[:-4], "--hours", "0.05", "--plot", "{d}/line.png"], "line.png"),
]  # fmt: skip


@pytest.mark.parametrize(("name", "argv", "output"), DISK_FULL, ids=[c[0] for c in DISK_FULL])
def test_a_full_disk_while_writing_is_one_line_and_leaves_no_partial_file(
    tmp_path, capsys, monkeypatch, control_model_text, name, argv, output
):
    import interfaces
    import sbc.kernel.atomic as atomic

    real = atomic._temporary

    def full(target, binary):
        fh, tmp = real(target, binary)
        return _FullDisk(fh), tmp

    monkeypatch.setattr(atomic, "_temporary", full)
    monkeypatch.setitem(interfaces._REGISTRY, "rendering", _renderable_kinematic)
    _materialise(tmp_path, {"cm.json": "@cm", "p.toml": PRODUCT}, control_model_text)
    before = _contents(tmp_path)
    got = main([a.replace("{d}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err
    lines = error_lines(err)
    assert got == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert output in lines[0] and "No space left on device" in lines[0], lines[0]
    assert _contents(tmp_path) == before  # no partial output, no temporary file left


def test_a_value_or_message_with_a_newline_stays_one_line(capsys, monkeypatch):
    """Whatever a command returns or raises, each value is one ``key: value`` line and an
    error one line (line breaks escaped), so no text can forge another line."""
    import argparse

    from sbc import cli
    from sbc.kernel.errors import InputError

    class Fake:
        HELP = "fake"

        @staticmethod
        def add_arguments(p: argparse.ArgumentParser) -> None:
            p.add_argument("--fail", action="store_true")

        @staticmethod
        def execute(args: argparse.Namespace) -> dict:
            if args.fail:
                raise InputError("x.toml: bad\nforged: line")
            return {"out": "a\nb: c"}

    monkeypatch.setattr(cli, "_available", lambda *only: {"fake": Fake})
    assert main(["fake"]) == 0
    assert capsys.readouterr().out.startswith("out: a\\nb: c\nwall_seconds: ")
    assert main(["fake", "--fail"]) == 2
    assert capsys.readouterr().err == "sbc fake: error: x.toml: bad\\nforged: line\n"
