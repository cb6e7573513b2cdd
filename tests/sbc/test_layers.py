"""The layer order is enforced: lint-imports passes on the tree and fails on an upward
import (the CI runs the same command)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("sbc", "control_models", "process_models", "interfaces", "line_models", "learning")
LINT = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")

pytestmark = pytest.mark.skipif(not Path(LINT).exists(), reason="import-linter not installed")


def _copy_tree(dst: Path) -> None:
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, dst / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", dst / "pyproject.toml")


def _lint(where: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(where))
    return subprocess.run(
        [LINT, "--no-cache"], cwd=where, env=env, capture_output=True, text=True, timeout=120
    )


def test_the_tree_keeps_its_layers(tmp_path):
    _copy_tree(tmp_path)
    out = _lint(tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "BROKEN" not in out.stdout


def test_no_import_is_exempt_from_the_layers():
    text = (ROOT / "pyproject.toml").read_text()
    assert "ignore_imports" not in text


@pytest.mark.parametrize(
    ("module", "upward"),
    [
        ("sbc/kernel/product.py", "learning"),  # the kernel imports a layer above it
        ("interfaces/kinematic.py", "process_models"),  # IM and PM are independent
        ("control_models/model.py", "learning.trainer"),  # CM imports learning
        ("learning/solver.py", "sbc.cli"),  # nothing imports the command line
        ("learning/solver.py", "sbc.api"),  # nor the Python API
        ("line_models/sim.py", "learning"),  # the line is a model, below learning
        ("sbc/kernel/mdp.py", "interfaces"),
        ("sbc/api/cell.py", "sbc.cli"),
    ],
)
def test_an_upward_import_breaks_the_contract(tmp_path, module, upward):
    _copy_tree(tmp_path)
    path = tmp_path / module
    path.write_text(path.read_text() + f"\nimport {upward}  # noqa: E402,F401\n")
    out = _lint(tmp_path)
    assert out.returncode != 0
    dotted = module.removesuffix(".py").replace("/", ".")
    assert "BROKEN" in out.stdout and f"{dotted} -> {upward}" in out.stdout
