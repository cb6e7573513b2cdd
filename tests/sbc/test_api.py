"""The Python front door: ``import sbc`` and the same files and figures as the CLI."""

from __future__ import annotations

import subprocess
import sys

import pytest

import sbc
from sbc.cli import main
from sbc.kernel.errors import ConfigError, ControlModelError


def test_import_sbc_is_light_and_names_its_api():
    code = (
        "import sys, sbc; "
        "heavy = [m for m in ('numpy', 'numba', 'learning', 'sbc.api') if m in sys.modules]; "
        "print(heavy, sbc.__version__, callable(sbc.learn))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    heavy, version, learn = out.stdout.rsplit(" ", 2)
    assert heavy == "[]"  # nothing heavy until a function is used
    assert version == "0.1.0" and learn.strip() == "True"
    assert {"learn", "evaluate", "solve", "load", "save"} <= set(dir(sbc))
    with pytest.raises(AttributeError, match="no attribute 'lern'"):
        sbc.lern  # noqa: B018


@pytest.mark.parametrize(
    "argv, kwargs",
    [
        (["--agents", "multi", "--steps", "200000"], {"agents": "multi", "steps": 200_000}),
        (["--steps", "100000"], {"steps": 100_000}),
        (
            ["--agents", "multi", "--management", "paper", "--episodes", "3000"],
            {"agents": "multi", "management": "paper", "episodes": 3000},
        ),
    ],
)
def test_api_and_cli_write_the_same_bytes(tmp_path, capsys, argv, kwargs):
    out = tmp_path / "cli.json"
    assert main(["learn", "--tls", "2", "--seed", "3", "--out", str(out), *argv]) == 0
    printed = dict(x.split(": ", 1) for x in capsys.readouterr().out.splitlines())
    cm = sbc.learn(tls=2, seed=3, **kwargs)
    cm.save(tmp_path / "api.json")
    assert (tmp_path / "api.json").read_bytes() == out.read_bytes()
    ev = sbc.evaluate(cm)
    assert f"{100 * ev.gap:.4f}" == printed["gap_percent"]  # the CLI prints percent
    assert ev.gap_percent == pytest.approx(100 * ev.gap)
    assert sbc.load(out).strategy == cm.strategy


def test_evaluate_matches_sbc_evaluate(tmp_path, capsys):
    cm = sbc.learn(tls=2, agents="multi", steps=200_000, seed=1)
    sbc.save(cm, tmp_path / "cm.json")
    assert main(["--json", "evaluate", str(tmp_path / "cm.json")]) == 0
    import json

    printed = json.loads(capsys.readouterr().out)
    ev = sbc.evaluate(tmp_path / "cm.json")
    assert printed.pop("wall_seconds") > 0  # the command's own, added by the CLI
    assert printed == ev.as_dict()
    assert ev.optimum == pytest.approx(sbc.solve(tls=2))
    assert ev.success_probability == pytest.approx(1.0)
    assert ev.gap is not None and 0 <= ev.gap < 0.01


def test_one_default_c_everywhere_the_products_own(tmp_path, capsys):
    # the built-in module's file says tls = 3: Python and every command take it
    assert sbc.solve() == pytest.approx(sbc.solve(tls=3))
    assert sbc.solve(tls=3) == pytest.approx(52.5228196, abs=1e-6)
    for command in (["states"], ["solve"]):
        assert main(command) == 0
        out = dict(x.split(": ", 1) for x in capsys.readouterr().out.splitlines())
        assert out["tls"] == "3" if "tls" in out else out["states"] == "11664"
    # a product file without [cell]: the paper's three TLs, on every command too
    plain = tmp_path / "p.toml"
    plain.write_text('[product]\nname = "two"\n[[parts]]\nnumber = 1\nname = "a"\n'
                     '[[parts]]\nnumber = 2\nname = "b"\n')  # fmt: skip
    assert sbc.DEFAULT_TLS == 3
    assert sbc.solve(plain) == pytest.approx(sbc.solve(plain, tls=3))
    assert sbc.solve(plain) != pytest.approx(sbc.solve(plain, tls=1))
    for command in (["states"], ["solve"]):
        assert main([*command, "--product", str(plain)]) == 0
        out = dict(x.split(": ", 1) for x in capsys.readouterr().out.splitlines())
        assert out["tls"] == "3"


def test_bad_calls_raise_our_errors():
    with pytest.raises(ConfigError, match="objective"):
        sbc.solve(tls=2, objective="speed")
    with pytest.raises(ConfigError, match="--layout: only with --objective time"):
        sbc.solve(tls=2, layout="L.toml")
    with pytest.raises(ControlModelError, match="expected a ControlModel"):
        sbc.evaluate(42)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="agents"):
        sbc.learn(tls=2, agents="many", steps=1000)


@pytest.mark.slow  # a long run (> 2.5 s): CI runs it, the quick run skips it
def test_run_from_python_logs_what_sbc_run_logs(tmp_path, capsys):
    cm = sbc.learn(tls=2, agents="multi", steps=200_000, seed=1)
    cm.save(tmp_path / "cm.json")
    log = tmp_path / "cli.jsonl"
    argv = ["run", str(tmp_path / "cm.json"), "--interface", "kinematic", "--seed", "4"]
    assert main([*argv, "--log", str(log)]) == 0
    printed = dict(x.split(": ", 1) for x in capsys.readouterr().out.splitlines())
    ran = sbc.run(cm, interface="kinematic", seed=4)
    assert ran.assembled and printed["assembled"] == "true"
    assert ran.log_text() == log.read_text()
    assert str(ran.figures["cycles"]) == printed["cycles"]


@pytest.mark.slow  # a long run (> 2.5 s): CI runs it, the quick run skips it
def test_simulate_from_python_prints_what_sbc_simulate_prints(tmp_path, capsys):
    argv = ["--json", "simulate", "--strategy", "greedy", "--strategy", "cycle-optimal"]
    argv += ["--tls", "2", "--hours", "0.5", "--seed", "7", "--plot", str(tmp_path / "l.png")]
    assert main(argv) == 0
    import json

    printed = json.loads(capsys.readouterr().out)
    printed.pop("wall_seconds")  # the command's own time, not a figure of the runs
    sim = sbc.simulate(strategies=["greedy", "cycle-optimal"], tls=2, hours=0.5, seed=7,
                       record=True)  # fmt: skip
    assert [label for label, _ in sim.runs] == ["greedy", "cycle-optimal"]
    # --json prints a figure without a value (too short a run for an interval) as null
    plain = {k: None if v != v else v for k, v in sim.figures.items()}
    assert {**plain, "plot": str(tmp_path / "l.png")} == printed
    assert sim.figures["greedy.modules"] > 0
    assert sim.png() == (tmp_path / "l.png").read_bytes()  # the same picture, too
    with pytest.raises(ConfigError, match="nothing to simulate"):
        sbc.simulate()
    with pytest.raises(ConfigError, match="strategy 'fastest'"):
        sbc.simulate(strategies=["fastest"])
    with pytest.raises(ConfigError, match="hours"):
        sbc.simulate(strategies=["greedy"], hours=0)


def test_a_learning_curve_from_python_is_the_one_sbc_learn_draws(tmp_path, capsys):
    out = tmp_path / "cli.json"
    assert main(["learn", "--tls", "2", "--steps", "100000", "--out", str(out)]) == 0
    capsys.readouterr()
    sbc.learn(tls=2, steps=100_000, curve=tmp_path / "api.png")
    assert (tmp_path / "api.png").read_bytes() == out.with_suffix(".png").read_bytes()


def test_layouts_from_python_are_the_ones_sbc_layout_writes_and_checks(tmp_path, capsys):
    product = tmp_path / "p.toml"
    product.write_text('[product]\nname = "two"\n[[parts]]\nnumber = 1\nname = "a"\n'
                       '[[parts]]\nnumber = 2\nname = "b"\n')  # fmt: skip
    cli_file = tmp_path / "cli.toml"
    argv = ["layout", "init", "--product", str(product), "--tls", "2", "--out", str(cli_file)]
    assert main(argv) == 0
    capsys.readouterr()
    design = sbc.layout_init(product, 2, out=tmp_path / "api.toml")
    assert (tmp_path / "api.toml").read_bytes() == cli_file.read_bytes()
    assert design.tls == 2 and design.report is not None and design.report.ok
    assert main(["--json", "layout", "check", str(cli_file), "--product", str(product),
                 "--tls", "2"]) == 0  # fmt: skip
    import json

    printed = json.loads(capsys.readouterr().out)
    printed.pop("wall_seconds")
    report = sbc.layout_check(cli_file, product, 2)
    assert report.ok and json.loads(json.dumps(report.summary())) == printed
