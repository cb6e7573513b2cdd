"""Files are written atomically, never over an input, a device or a folder, and a
command's outputs land all together or not at all."""

from __future__ import annotations

import errno
import os

import pytest

from sbc.kernel.atomic import Outputs, atomic_open, atomic_write_text, check_writable, same_file
from sbc.kernel.errors import OutputError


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
    with pytest.raises(OutputError, match="folder .*missing does not exist"):
        atomic_write_text(tmp_path / "missing" / "x.txt", "x")


def test_a_symlink_is_written_through(tmp_path):
    target = tmp_path / "real.txt"
    target.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    atomic_write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"


@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_devices_fifos_and_folders_are_refused(tmp_path, kind):
    if kind == "fifo":
        path = tmp_path / "pipe"
        os.mkfifo(path)
    elif kind == "device":
        path = "/dev/null"
    else:
        path = tmp_path
    with pytest.raises(OutputError, match="not a regular file|is a folder"):
        check_writable(path)
    with pytest.raises(OutputError):
        atomic_write_text(path, "x")
    if kind == "device":
        assert os.path.exists("/dev/null") and not os.path.isfile("/dev/null")


def test_an_output_that_is_an_input_or_another_output_is_refused(tmp_path):
    product = tmp_path / "p.toml"
    product.write_text("x")
    outs = Outputs([("--product", product)])
    with pytest.raises(OutputError, match=r"--out .*is also the input --product"):
        outs.add("--out", tmp_path / "." / "p.toml")
    outs.add("--out", tmp_path / "cm.json")
    with pytest.raises(OutputError, match=r"--curve .*is also the output --out"):
        outs.add("--curve", tmp_path / "cm.json")
    assert product.read_text() == "x"


def test_outputs_are_written_all_or_none(tmp_path, monkeypatch):
    a, b = tmp_path / "a.json", tmp_path / "b.png"
    a.write_text("old a")
    outs = Outputs()
    outs.add("--out", a)
    outs.add("--curve", b)

    def full_disk(fh):
        raise OSError(errno.ENOSPC, "No space left on device")

    with (
        pytest.raises(OutputError, match=r"b.png: cannot write \(No space left on device\)"),
        outs.commit() as stage,
    ):
        stage.text(a, "new a")
        stage.write(b, full_disk)
    assert a.read_text() == "old a" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]  # no temporary left
    with outs.commit() as stage:
        stage.text(a, "new a")
        stage.write(b, lambda fh: fh.write(b"png"))
    assert a.read_text() == "new a" and b.read_bytes() == b"png"


def test_stdout_dash_is_refused_where_not_supported():
    with pytest.raises(OutputError, match="standard output"):
        check_writable("-")


def test_a_symlink_loop_is_refused_and_is_only_the_same_as_itself(tmp_path):
    os.symlink("b", tmp_path / "a")
    os.symlink("a", tmp_path / "b")
    with pytest.raises(OutputError, match="symlink loop"):
        check_writable(tmp_path / "a")
    with pytest.raises(OutputError, match="symlink loop"):
        Outputs([("--in", tmp_path / "x")]).add("--out", tmp_path / "a")
    assert same_file(tmp_path / "a", tmp_path / "a")
    assert not same_file(tmp_path / "a", tmp_path / "b")


def test_inputs_found_later_are_checked_against_the_outputs(tmp_path):
    (tmp_path / "trace.csv").write_text("time_s,part\n")
    os.link(tmp_path / "trace.csv", tmp_path / "hard.csv")
    outs = Outputs([("--line", tmp_path / "line.toml")])
    outs.add("--plot", tmp_path / "hard.csv")
    with pytest.raises(OutputError, match=r"--plot .*hard.csv: is also the input arrivals.file"):
        outs.add_inputs([("arrivals.file", tmp_path / "trace.csv")])
    outs.add_inputs([("other", tmp_path / "other.csv"), ("none", None)])
    with pytest.raises(OutputError, match="is also the input other"):
        outs.add("--curve", tmp_path / "other.csv")
