"""Define the product, then learn, then run -- no hand-placed coordinates: ``sbc layout
init`` writes a layout that every PyBullet run assembles on without a collision, for the
module, the gearbox and the valve (a 5-part product that has no layout of its own), and
``sbc layout check`` names the taught point of a broken layout and why."""

from __future__ import annotations

from pathlib import Path

import pytest

from process_models import load_layout
from sbc.cli import main
from sbc.kernel.product import load_product
from sbc.kernel.textfile import parse_toml

ROOT = Path(__file__).resolve().parents[2]
GEARBOX = str(ROOT / "examples" / "gearbox" / "product.toml")
VALVE = str(ROOT / "examples" / "valve" / "product.toml")


def _cli(capsys, *argv: str) -> tuple[int, dict[str, str], str]:
    code = main(list(argv))
    out = capsys.readouterr()
    values = dict(
        line.split(": ", 1) for line in out.out.splitlines() if ": " in line and line[0] != " "
    )
    return code, values, out.out + out.err


@pytest.mark.slow  # 15 PyBullet assemblies
@pytest.mark.parametrize(
    ("product", "tls", "episodes"),
    [(None, 3, 3000), (GEARBOX, 3, 5000), (VALVE, 2, 5000)],
    ids=["module", "gearbox", "valve"],
)
def test_layout_init_learn_run_assembles_on_every_seed(capsys, tmp_path, product, tls, episodes):
    prod = ["--product", product] if product else []
    layout = tmp_path / "L.toml"
    code, out, text = _cli(capsys, "layout", "init", *prod, "--tls", str(tls), "--out", str(layout))
    assert code == 0, text
    # The file reads as a layout, commented, for this product only.
    written = layout.read_text()
    assert "# " in written and "sbc layout init" in written
    assert parse_toml(written, "L", ValueError)["cell"]["product"] == out["product"]
    cm = tmp_path / "cm.json"
    code, out, text = _cli(
        capsys, "learn", *prod, "--tls", str(tls), "--agents", "multi", "--seed", "1",
        "--episodes", str(episodes), "--out", str(cm), "--curve", str(tmp_path / "cm.png"),
    )  # fmt: skip
    assert code == 0 and float(out["success_probability"]) == 1.0, text
    for seed in range(5):
        code, out, text = _cli(
            capsys, "run", str(cm), "--interface", "pybullet", "--layout", str(layout),
            "--seed", str(seed),
        )  # fmt: skip
        assert code == 0, text
        assert out["assembled"] == "true", (seed, text)
        assert out["collisions"] == "0", (seed, text)


def test_layout_check_of_the_written_layout_passes(capsys, tmp_path):
    layout = tmp_path / "L.toml"
    assert _cli(capsys, "layout", "init", "--product", VALVE, "--out", str(layout))[0] == 0
    code, out, text = _cli(capsys, "layout", "check", str(layout), "--product", VALVE, "--table")
    assert code == 0, text
    assert out["ok"] == "true" and out["unreachable"] == "0"
    # One table line per taught point, then the figures.
    assert text.count(" ok") >= int(out["taught_points"])
    # The layout is for the valve only.
    code, _, text = _cli(capsys, "layout", "check", str(layout))
    assert code == 2 and "this layout is for product 'valve-5'" in text


def test_layout_check_names_an_unreachable_point_and_why(capsys, tmp_path):
    src = (ROOT / "process_models" / "data" / "layout_default.toml").read_text()
    far = tmp_path / "far.toml"
    # TL 3 lands 1.2 m from the robot: beyond the Panda's 0.855 m reach.
    far.write_text(src.replace("pitch_m = 0.10", "pitch_m = 0.60"))
    product, _ = load_product(None)
    load_layout(far, product, 3)  # a valid layout file, only out of reach
    code, out, text = _cli(capsys, "layout", "check", str(far))
    assert code == 3, text
    assert out["ok"] == "false"
    first = out["first_problem"]
    assert first.startswith("above TL 2: unreachable") or first.startswith(
        "above TL 3: unreachable"
    )
    assert "m from the robot base" in first and "best error" in first
    # The failing points are listed, each with its reason.
    assert "at TL 3 (part 1)" in text and "not solved: its approach point 'above TL 3'" in text


def test_layout_init_refuses_its_input_as_output(capsys, tmp_path):
    code, _, text = _cli(capsys, "layout", "init", "--product", VALVE, "--out", VALVE)
    assert code == 2 and "--out" in text and "is also the input --product" in text
