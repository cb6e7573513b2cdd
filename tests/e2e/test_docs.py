"""The docs' outputs, produced again by running what they document (issue 26): a doc
whose figures no longer match what the code prints fails here instead of going stale."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from sbc.cli import main

ROOT = Path(__file__).resolve().parents[2]


def _blocks(text: str) -> list[tuple[str, str]]:
    """The fenced blocks of a Markdown text: ``(language, body)``."""
    return re.findall(r"```(\w*)\n(.*?)```", text, flags=re.S)


def _python(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, check=True, timeout=600)  # fmt: skip
    return done.stdout


def test_gymnasium_render_output_is_what_the_code_prints():
    text = (ROOT / "docs" / "gymnasium.md").read_text()
    blocks = _blocks(text.split("## Single agent", 1)[1])
    (lang, code), (_, shown) = blocks[0], blocks[1]
    assert lang == "python" and "env.render()" in code
    assert _python(code).rstrip("\n") == shown.rstrip("\n")


def test_readme_state_counts_and_optimum_are_what_the_commands_print(capsys):
    text = (ROOT / "README.md").read_text()
    documented = re.findall(r"^(sbc (?:states|solve)[^#\n]*?)\s+# (\w+): ([\d.]+)", text, re.M)
    documented = [d for d in documented if "--objective" not in d[0]]
    assert len(documented) >= 5
    for command, key, value in documented:
        assert main(command.split()[1:]) == 0, command
        out = dict(x.split(": ", 1) for x in capsys.readouterr().out.splitlines())
        assert out[key].startswith(value), (command, out[key], value)


def test_examples_point_to_readme_sections_that_exist():
    headings = re.findall(r"^#+ (.+)$", (ROOT / "README.md").read_text(), re.M)
    for path in ROOT.joinpath("examples").rglob("*"):
        if path.suffix not in (".toml", ".py", ".md"):
            continue
        for section in re.findall(r'README section "([^"]+)"', path.read_text()):
            assert section in headings, (path, section)


def test_readme_learning_curve_is_drawn_by_the_current_code():
    from PIL import Image

    from learning.plots import plot_box

    with Image.open(ROOT / "docs" / "images" / "learning_curve.png") as im:
        _, _, _, bottom = plot_box()
        assert im.size[1] == bottom + 80  # the current canvas: the legend row under the box


@pytest.mark.slow
def test_gym_example_prints_what_docs_gymnasium_shows():
    text = (ROOT / "docs" / "gymnasium.md").read_text()
    shown = next(b for _, b in _blocks(text) if b.startswith("$ python examples/gym_qlearning"))
    expected = [x for x in shown.splitlines()[1:] if not x.startswith("train_seconds")]
    out = subprocess.run([sys.executable, "examples/gym_qlearning.py"], capture_output=True,
                         text=True, cwd=ROOT, check=True, timeout=1200).stdout  # fmt: skip
    assert [x for x in out.splitlines() if not x.startswith("train_seconds")] == expected
