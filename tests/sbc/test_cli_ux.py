"""A newcomer's first hour (issue 26): the command line's defaults, times, progress
lines, messages and plots, one test per point a test can see."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from sbc.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]
GEARBOX = ROOT / "examples" / "gearbox"
VALVE = ROOT / "examples" / "valve" / "product.toml"


def _lines(out: str) -> dict[str, str]:
    return dict(x.split(": ", 1) for x in out.strip().splitlines() if ": " in x)


# -- 1. a layout records its product and c ---------------------------------------------
def test_a_layout_is_checked_for_the_tls_it_records(tmp_path, capsys):
    text = (GEARBOX / "layout.toml").read_text()
    assert "tls" not in text.split("[robot]")[0]  # an old file without the field ...
    layout = tmp_path / "layout.toml"
    layout.write_text(text.replace('product_file = "product.toml"', "tls = 3"))
    (tmp_path / "product.toml").write_text((GEARBOX / "product.toml").read_text())
    product = str(tmp_path / "product.toml")
    # the product file says tls = 2; the layout's own c wins without --tls
    code = main(["layout", "check", str(layout), "--product", product])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert _lines(out)["tls"] == "3"
    # another --tls: refused in one line naming the field, the values and the fix
    assert main(["layout", "check", str(layout), "--product", product, "--tls", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "field 'cell.tls': this layout is for 3 TLs, not 2" in err
    assert "sbc layout init --tls 2" in err
    # ... still loads, for the product's c
    assert main(["layout", "check", str(GEARBOX / "layout.toml"), "--product", product]) == 0
    assert _lines(capsys.readouterr().out)["tls"] == "2"


def test_layout_init_writes_the_tls_it_was_made_for():
    from process_models.layout_init import LayoutDesign, layout_toml

    fields = {f: getattr(LayoutDesign, f, None) for f in LayoutDesign.__dataclass_fields__}
    assert "tls" in fields
    source = (ROOT / "process_models" / "layout_init.py").read_text()
    assert 'f"tls = {d.tls}"' in source and layout_toml.__doc__


# -- 2. one default c -------------------------------------------------------------------
def test_every_command_defaults_tls_to_the_product_file_else_3():
    import sbc

    assert sbc.DEFAULT_TLS == 3
    parser, _ = build_parser(None)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    seen = []

    def walk(name: str, p: argparse.ArgumentParser) -> None:
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for child, q in action.choices.items():
                    walk(f"{name} {child}", q)
            elif "--tls" in action.option_strings:
                seen.append(name)
                assert action.default is None, name  # None: the product's, else 3
                assert "else 3" in (action.help or "") or name == "demo", name

    for name, p in sub.choices.items():
        walk(name, p)
    expected = {"states", "solve", "learn", "simulate", "view", "serve", "demo"}
    assert expected | {"layout init", "layout check"} <= set(seen)


# -- 3. whole-command times, progress lines, one compile notice ----------------------
def test_wall_seconds_is_the_whole_command(monkeypatch, capsys):
    from sbc.cli import _console, solve

    clock = [1000.0]
    monkeypatch.setattr(_console.time, "time", lambda: clock[0])
    import sbc.cli as cli

    monkeypatch.setattr(cli.time, "time", lambda: clock[0])

    def slow(args):
        clock[0] += 7.5  # imports, planning and the work itself
        return {"states": 1, "wall_seconds": 0.01}  # what the command measured itself

    monkeypatch.setattr(solve, "execute", slow)
    assert main(["solve"]) == 0
    assert _lines(capsys.readouterr().out)["wall_seconds"] == "7.5"
    # the program itself counts from the process's start (before this module's import)
    assert _console.process_started() <= _console._IMPORTED


def test_a_replot_does_not_print_the_studys_time_as_its_own():
    from sbc.cli.study import _summary

    results = json.loads((ROOT / "docs" / "complexity" / "results.json").read_text())
    summary = _summary(results, {})
    assert summary["study_wall_seconds"] == results["wall_seconds"]
    assert "wall_seconds" not in summary  # the command line adds this command's own


def test_long_work_says_what_it_does_when_stderr_is_not_a_terminal(capsys):
    assert main(["solve", "--tls", "2"]) == 0
    err = capsys.readouterr().err
    assert "sbc solve: [1/1] value iteration over 1,296 states" in err


def test_the_compile_notice_names_what_is_compiled_and_not_a_first_run():
    from sbc.cli._common import compilation_message

    texts = {use: compilation_message(use) for use in ("learning", "exact", "sampled")}
    assert len(set(texts.values())) == 3
    assert "--sampled" in texts["sampled"]
    assert not any("first run after installing" in t for t in texts.values())


def test_demo_and_run_announce_their_stages():
    # The stages are printed by the code paths themselves (a demo takes minutes).
    demo = (ROOT / "sbc" / "cli" / "demo.py").read_text()
    assert demo.count("stages(") == 4 and 'Stages("demo", 4)' in demo


# -- 7. output --------------------------------------------------------------------------
def test_gaps_print_in_percent_with_the_unit_in_the_key():
    from learning.report import gap_percent
    from sbc.cli import format_value

    assert gap_percent(2.03168e-05) == pytest.approx(0.00203168)
    assert format_value(gap_percent(2.03168e-05), "gap_percent") == "0.0020"
    assert format_value(-1e-12, "gap_percent") == "0.0000"
    assert gap_percent(None) == "n/a"
    for name in ("README.md", "docs/gymnasium.md"):
        text = (ROOT / name).read_text()
        assert "\ngap: " not in text, name


@pytest.mark.parametrize(
    ("argv", "hint"),
    [
        (["lern"], "did you mean 'learn'?"),
        (["learn", "--seeed", "3"], "did you mean '--seed' for '--seeed'?"),
        (["learn", "--agents", "mult"], "did you mean 'multi'?"),
        (["layout", "chek", "L.toml"], "did you mean 'check'?"),
        (["layout", "check", "L.toml", "--tabel"], "did you mean '--table'"),
    ],
)
def test_a_typo_gets_the_closest_valid_word(capsys, argv, hint):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert hint in err and err.count("\n") == 1


def test_evaluate_names_the_kind_of_file_it_got(capsys, tmp_path):
    assert main(["evaluate", str(GEARBOX / "product.toml")]) == 2
    err = capsys.readouterr().err
    assert "expected a control model JSON file, got a product TOML" in err
    png = tmp_path / "cm.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(20))
    assert main(["evaluate", str(png)]) == 2
    assert "got a PNG picture" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv",
    [
        ["solve", "--objective", "time", "--layout", "MISSING"],
        ["learn", "--objective", "time", "--layout", "MISSING", "--out", "OUT"],
        ["simulate", "--strategy", "greedy", "--layout", "MISSING"],
        ["view", "MISSING"],
    ],
)
def test_a_missing_layout_is_reported_before_any_work(capsys, tmp_path, argv):
    argv = [str(tmp_path / a) if a in ("MISSING", "OUT") else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "MISSING: cannot read the file (No such file or directory)" in err
    assert "[1/" not in err  # no stage started


def test_run_refuses_the_built_in_layout_for_a_product_it_does_not_fit(capsys, tmp_path):
    import sbc

    cm = sbc.learn(VALVE, agents="multi", steps=50_000, seed=1)
    cm.save(tmp_path / "valve.json")
    capsys.readouterr()
    code = main(["run", str(tmp_path / "valve.json"), "--interface", "kinematic"])
    err = capsys.readouterr().err
    assert code == 2
    assert "[2/2]" not in err  # refused before the run, not at cycle 16
    assert "sbc layout init --product PRODUCT.toml --tls 2" in err and "valve-5" in err


def test_pybullet_says_nothing_when_imported():
    done = subprocess.run(
        [sys.executable, "-c", "import interfaces._quiet_pybullet as q; q.connect(q.pb.DIRECT)"],
        capture_output=True, text=True, cwd=ROOT, check=True,
    )  # fmt: skip
    assert "pybullet build time" not in done.stderr + done.stdout


def test_simulate_ends_with_a_summary_best_first():
    from sbc.api.line import summary_line

    def rep(mph: float, spm: float) -> dict:
        return {"modules_per_hour": mph, "seconds_per_module": spm, "robot_utilisation": 0.4,
                "buffer_max_level": 0}  # fmt: skip

    text = summary_line([("greedy", rep(44.0, 81.8)), ("time-optimal", rep(44.5, 80.9))])
    assert text.startswith("best: time-optimal 44.50 modules/h (80.9 s per module")
    assert text.index("time-optimal") < text.index("greedy")
    assert text.endswith("the upstream buffer was never used")


# -- 6. plots ---------------------------------------------------------------------------
def test_the_learning_curves_legend_leaves_the_plot_to_the_curve():
    from PIL import Image

    from learning.plots import learning_curve_png, plot_box

    ev = [SimpleNamespace(mean_cycles=m, success_probability=1.0) for m in (70, 58, 53, 52.6)]
    curve = [SimpleNamespace(episodes=10**k, evaluation=e) for k, e in enumerate(ev, 2)]
    img = np.asarray(Image.open(__import__("io").BytesIO(learning_curve_png(curve, 52.5))))
    x0, x1, y0, y1 = plot_box()
    black = (img[:, :, :3] == 0).all(axis=2)
    inside = black[y0 + 2 : y1 - 1, x0 + 2 : x1 - 1]
    rows = np.flatnonzero(inside.any(axis=1))
    # inside the box only the optimum's dashed line is black: no legend text over it
    assert rows.size and rows.max() - rows.min() <= 1
    dark = (img[:, :, :3] < 100).all(axis=2)
    assert dark[y1 + 45 :, x0:x1].sum() > 200  # the legend: a row below the axis label


def test_the_study_summary_has_no_two_legend_entries_alike(monkeypatch):
    from matplotlib.colors import to_rgba

    from learning.study import plots
    from learning.study.analysis import aggregate

    figs = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: figs.append(fig))
    results = json.loads((ROOT / "docs" / "complexity" / "results.json").read_text())
    plots.plot_summary(aggregate(results), Path("unused.png"))
    for ax in figs[0].axes:
        handles, labels = ax.get_legend_handles_labels()
        lines = [h.lines[0] if hasattr(h, "lines") else h for h in handles]
        # colour and marker, not the dashes alone (a legend's sample hides them)
        looks = [(to_rgba(x.get_color()), x.get_marker(), str(x.get_markerfacecolor()))
                 for x in lines]  # fmt: skip
        assert len(set(looks)) == len(looks), (ax.get_title(), labels)


def test_line_plot_has_a_tl_legend_and_says_why_the_buffer_is_empty(monkeypatch, tmp_path):
    from line_models import plots

    figs = []
    real = plots.line_figure
    monkeypatch.setattr(plots, "line_png", lambda *a: figs.append(real(*a)) or b"png")
    argv = ["simulate", "--strategy", "greedy", "--hours", "0.2", "--plot", str(tmp_path / "l.png")]
    assert main(argv) == 0
    (fig,) = figs
    buffer_ax, _, tasks_ax = fig.axes[:3]
    legend = [t.get_text() for t in tasks_ax.get_legend().get_texts()]
    assert legend[:3] == ["TL 1", "TL 2", "TL 3"] and "stop" in legend
    assert any("buffer never used" in t.get_text() for t in buffer_ax.texts)


def test_a_used_buffer_is_drawn_over_its_capacity_line():
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from line_models.plots import _buffer_panel

    buffer = SimpleNamespace(capacity=2, max_level=2, history=[(0.0, 0), (60.0, 2)])
    line = SimpleNamespace(buffer=buffer, config=SimpleNamespace(arrivals=SimpleNamespace(
        process="poisson")))  # fmt: skip
    ax = Figure().subplots()
    _buffer_panel(ax, line, 1.0)  # type: ignore[arg-type]
    level = next(x for x in ax.lines if x.get_label() == "level")
    cap = next(x for x in ax.lines if x.get_label() == "capacity")
    assert level.get_zorder() > cap.get_zorder()


# -- 5. the viewer ----------------------------------------------------------------------
def _point(name: str, xyz: tuple[float, float, float], ok: bool = False):
    from interfaces.viewer.scene import TaughtPointView

    pose = np.eye(4)
    pose[:3, 3] = xyz
    return TaughtPointView(name, None, pose, ok)


def test_unusable_names_over_one_tl_share_one_label():
    from interfaces.viewer.taught import BAD_RADIUS_M, OK_RADIUS_M, groups, label_clusters

    over = [_point(f"approach waypoint {i} of TL 2 (part {i % 8 + 1})", (0.35, 0.4, 0.05 + i / 400))
            for i in range(16)]  # fmt: skip
    lone = _point("at the station (part 3)", (0.5, -0.2, 0.05))
    labels = label_clusters([*over, lone, _point("above TL 1", (0.45, 0.4, 0.15), ok=True)])
    assert len(labels) == 2
    (pos, text), (_, single) = labels
    assert text.startswith("16 not usable: TL 2\n") and "13 more" in text
    assert pos[2] > max(p.pose[2, 3] for p in over)  # above the cluster, not inside it
    assert single == "at the station (part 3)"
    assert BAD_RADIUS_M >= 2.5 * OK_RADIUS_M and BAD_RADIUS_M > 0.004
    assert list(groups([*over, lone])) == ["TL 2", "station"]


def test_the_points_above_a_tl_and_at_it_share_one_label_and_tls_stay_apart():
    from interfaces.viewer.taught import label_clusters

    # the approach points 10 cm above the grasp points (two labels there overlapped)
    above = [_point(f"above TL 2 (part {i})", (0.35, 0.4, 0.14)) for i in range(1, 9)]
    at = [_point(f"at TL 2 (part {i})", (0.35, 0.4, 0.04)) for i in range(1, 9)]
    other_tl = _point("at TL 3 (part 1)", (0.25, 0.4, 0.04))  # one pitch on: another label
    labels = label_clusters([*above, *at, other_tl])
    assert [t.splitlines()[0] for _, t in labels] == ["16 not usable: TL 2", "at TL 3 (part 1)"]


class _FakeScene:
    def __init__(self) -> None:
        self.labels: list[str] = []

    def add_label(self, name: str, text: str, **kw: object) -> None:
        self.labels.append(text)

    def __getattr__(self, name: str):  # frames, spheres: a handle that takes anything
        return lambda *a, **k: SimpleNamespace()


def test_labels_are_sent_again_to_every_page_that_connects():
    from interfaces.viewer.taught import mark_taught_points

    connected = []
    scene = _FakeScene()
    gui = SimpleNamespace(add_dropdown=lambda *a, **k: SimpleNamespace(on_update=lambda f: f))
    server = SimpleNamespace(scene=scene, gui=gui, on_client_connect=connected.append)
    points = [_point("above TL 2", (0.35, 0.4, 0.15)), _point("home", (0, 0, 0.5), ok=True)]
    mark_taught_points(server, points, lambda p: None, tuple, lambda m: (1.0, 0.0, 0.0, 0.0))
    assert scene.labels == ["above TL 2"]
    page = SimpleNamespace(scene=_FakeScene())
    for hook in connected:
        hook(page)
    assert page.scene.labels == ["above TL 2"]


def test_the_default_camera_shows_the_module_large():
    from interfaces.viewer.scene import CAMERA_FOV_RAD, camera_view
    from process_models import ProcessModel
    from sbc.kernel.product import default_product
    from tests.browser import project

    cell = ProcessModel.create(default_product(), 3).cell_spec()
    robot = ProcessModel.create(default_product(), 3).robot_spec()
    eye, target = camera_view(cell, robot)
    c, s = np.asarray(cell.station.center_xyz_m), np.asarray(cell.station.size_m)
    corners = np.array([c + s / 2 * [dx, dy, dz] for dx in (-1, 1) for dy in (-1, 1)
                        for dz in (-1, 1)])  # fmt: skip
    px = project(corners, eye, target, CAMERA_FOV_RAD)
    assert (px.max(axis=0) - px.min(axis=0)).min() >= 100  # the 12 cm station, 800x560 px


def test_the_compile_notice_looks_only_at_the_kernels_the_run_calls(module, monkeypatch, capsys):
    from learning import deferral, dyna, exact
    from learning import kernel as K
    from learning.config import LearnerConfig
    from learning.engines import compiled_kernels
    from learning.trainer import Learner
    from sbc.cli import _common

    def kernels(agents: str, preset: str = "sbc") -> tuple:
        config = LearnerConfig(preset=preset, agents=agents, episodes=10)
        return compiled_kernels(Learner.create(module, 3, config))

    assert kernels("multi") == (deferral.train_deferral, deferral.deferral_actions, exact._iterate)
    assert dyna.train_dyna in kernels("single") and deferral.train_deferral not in kernels("single")
    assert kernels("single", "paper")[0] is K.train_single
    asked: list[tuple] = []
    monkeypatch.setattr(K, "cache_is_cold", lambda *fns: asked.append(fns) or False)
    monkeypatch.setattr(_common, "_announced", False)
    _common.announce_compilation(kernels=kernels("multi"))
    assert asked == [kernels("multi")]  # a cold single-agent kernel is not this run's wait
    assert capsys.readouterr().err == ""
