"""The numbered examples run as a user runs them (public API only), in a fresh folder."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[2] / "examples").glob("[0-9][0-9]_*.py"))


def test_there_are_numbered_examples_using_only_the_public_api():
    assert [p.name[:2] for p in EXAMPLES] == ["01", "02", "03", "04", "05"]
    for path in EXAMPLES:
        tree = ast.parse(path.read_text())
        imported = {
            alias.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import)
            for alias in node.names
        } | {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}  # fmt: skip
        assert imported <= {"sbc", "pathlib"}, f"{path.name} imports {imported}"


#: The examples in groups that run apart (on separate workers): within a group in order,
#: as a user runs them (02, 03 and 05 use the control model 01 saved).
GROUPS = [("01", "02", "03", "05"), ("04",)]


def test_the_groups_hold_every_example_once():
    assert sorted(n for g in GROUPS for n in g) == [p.name[:2] for p in EXAMPLES]


@pytest.mark.slow
@pytest.mark.parametrize("group", GROUPS, ids="-".join)
def test_the_examples_run_in_order(tmp_path, group):
    for path in (p for p in EXAMPLES if p.name[:2] in group):
        done = subprocess.run(
            [sys.executable, str(path)], cwd=tmp_path, capture_output=True, text=True, timeout=600
        )
        assert done.returncode == 0, f"{path.name}: {done.stderr[-2000:]}"
        assert done.stdout.strip(), path.name
    if "01" in group:
        assert (tmp_path / "sbc-examples" / "cm.json").exists()
