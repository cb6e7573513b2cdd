from __future__ import annotations

import pytest

from sbc.atomic import atomic_open, atomic_write_text
from sbc.errors import ConfigError


def test_failure_midway_keeps_the_old_file(tmp_path):
    path = tmp_path / "out.json"
    path.write_text("old")
    with pytest.raises(RuntimeError), atomic_open(path) as fh:
        fh.write("half of the new")
        raise RuntimeError("crash")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_write_replaces(tmp_path):
    path = tmp_path / "out.txt"
    atomic_write_text(path, "new")
    assert path.read_text() == "new"


def test_unwritable_folder_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot write here"):
        atomic_write_text(tmp_path / "missing" / "x.txt", "x")
