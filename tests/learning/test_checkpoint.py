"""Checkpoints: resuming gives bit for bit the result of an uninterrupted run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from learning.checkpoint import load_checkpoint, save_checkpoint
from learning.config import LearnerConfig
from learning.trainer import Learner
from sbc.kernel.errors import CheckpointError


@pytest.mark.parametrize(
    ("agents", "shared"), [("single", False), ("multi", False), ("multi", True)]
)
def test_resume_equals_uninterrupted(module, tmp_path, agents, shared):
    cfg = LearnerConfig(
        preset="paper", agents=agents, shared_q=shared, episodes=6000, curve_points=6, seed=4
    )
    whole = Learner.create(module, 3, cfg)
    whole.train()
    part = Learner.create(module, 3, cfg)
    part.train(episodes=2500, checkpoint_every=500)  # stops mid-way (not at a curve point)
    path = tmp_path / "ck.npz"
    save_checkpoint(part, path)
    resumed = load_checkpoint(path)
    resumed.train()
    assert resumed.episode == whole.episode
    assert np.array_equal(resumed.tables.n_rows, whole.tables.n_rows)
    n = int(whole.tables.n_rows.max())
    assert np.array_equal(resumed.tables.q[:, :n], whole.tables.q[:, :n])
    assert np.array_equal(resumed.rng, whole.rng)
    assert np.array_equal(resumed.stats, whole.stats)
    assert [repr(p.evaluation) for p in resumed.curve] == [repr(p.evaluation) for p in whole.curve]


def test_bad_checkpoints_are_refused(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_checkpoint(bad)
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "missing.npz")
    np.savez(tmp_path / "foreign.npz", x=np.zeros(3))
    with pytest.raises(CheckpointError, match="missing arrays"):
        load_checkpoint(tmp_path / "foreign.npz")


def _sbc(*args: str) -> list[str]:
    return [sys.executable, "-m", "sbc.cli", *args]


@pytest.mark.slow
def test_sigint_then_resume_gives_the_same_file(tmp_path):
    common = ["learn", "--tls", "3", "--agents", "single", "--episodes", "100000", "--seed", "9"]
    ref = tmp_path / "ref.json"
    subprocess.run(_sbc(*common, "--out", str(ref)), check=True, capture_output=True)

    out = tmp_path / "cm.json"
    ckpt = tmp_path / "ck.npz"
    proc = subprocess.Popen(
        _sbc(*common, "--out", str(out), "--checkpoint", str(ckpt), "--checkpoint-every", "5000"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not ckpt.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.01)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "--resume" in err
    assert not out.exists()
    interrupted_at = load_checkpoint(ckpt).episode
    assert 0 < interrupted_at < 100000

    done = subprocess.run(
        _sbc("learn", "--resume", str(ckpt), "--out", str(out)), capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert out.read_bytes() == ref.read_bytes()


@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory, module):
    learner = Learner.create(
        module, 2, LearnerConfig(preset="paper", episodes=2000, curve_points=2)
    )
    learner.train(episodes=1000)
    path = tmp_path_factory.mktemp("ck") / "good.npz"
    save_checkpoint(learner, path)
    with np.load(path) as data:
        return path, {k: data[k] for k in data.files}


def _rewrite(tmp_path, arrays, redigest=True, **changes):
    """The checkpoint with ``changes``; with ``redigest`` its digest is recomputed, so
    that the checks behind the digest are what is tested."""
    from learning.checkpoint import _digest

    new = {**arrays, **changes}
    if redigest:
        new["digest"] = np.array(_digest(new))
    out = tmp_path / "changed.npz"
    np.savez(out, **new)
    return out


def _meta(a, old, new):
    return {"meta": np.array(str(a["meta"]).replace(old, new))}


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (lambda a: {"rng": np.zeros(3, dtype=np.uint64)}, "rng"),
        (lambda a: {"stats": a["stats"][:3]}, "stats"),
        (lambda a: {"stats": -a["stats"]}, "stats"),
        (lambda a: {"q": a["q"][:, :, :2]}, "Q-matrices"),
        (lambda a: {"q": np.full_like(a["q"], np.nan)}, "finite"),
        (lambda a: {"visits": -a["visits"]}, "update counts"),
        (lambda a: {"n_rows": a["n_rows"] + 1}, "DS"),
        (lambda a: {"state_keys": np.zeros_like(a["state_keys"])}, "duplicate"),
        (lambda a: _meta(a, '"tls": 2', '"tls": 0'), "tls"),
        (lambda a: _meta(a, '"agents": "single"', '"agents": "multi"'), "fit the recorded"),
        (lambda a: _meta(a, '"episode": 1000', '"episode": 1e30'), "episode"),
        (lambda a: _meta(a, '"episode": 1000', '"episode": ' + "[" * 5000), "not valid JSON"),
        (lambda a: {"meta": np.array("{not json")}, "not valid JSON"),
        (lambda a: {"curve": np.zeros((2, 3))}, "curve"),
        (lambda a: {"curve": np.full((2, 5), np.inf)}, "curve"),
    ],
)
def test_inconsistent_checkpoints_are_refused(tmp_path, good_checkpoint, change, needle):
    _, arrays = good_checkpoint
    path = _rewrite(tmp_path, arrays, **change(arrays))
    with pytest.raises(CheckpointError, match=needle):
        load_checkpoint(path)


def test_a_changed_checkpoint_fails_its_digest(tmp_path, good_checkpoint):
    """Plausible edits that no structural check can tell: only the digest does."""
    _, arrays = good_checkpoint
    q = arrays["q"].copy()
    q[0, 0, 0] += 0.25
    shifted = np.roll(arrays["state_keys"], 1, axis=1)  # every state gets another's row
    for change in ({"q": q}, {"state_keys": shifted}):
        path = _rewrite(tmp_path, arrays, redigest=False, **change)
        with pytest.raises(CheckpointError, match="do not match its digest"):
            load_checkpoint(path)


def test_unknown_and_huge_arrays_are_refused_before_loading(tmp_path, good_checkpoint):
    import zipfile

    path, arrays = good_checkpoint
    extra = _rewrite(tmp_path, arrays, payload=np.zeros(4))
    with pytest.raises(CheckpointError, match=r"unknown \['payload'\]"):
        load_checkpoint(extra)
    # A member whose header claims 3 GB (the data is not even there): refused from the
    # header alone, nothing is allocated.
    huge = tmp_path / "huge.npz"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(huge, "w") as dst:
        for info in src.infolist():
            if info.filename != "q.npy":
                dst.writestr(info, src.read(info))
        header = {"descr": "<f8", "fortran_order": False, "shape": (1, 10**8, 3)}
        with dst.open("q.npy", "w") as fh:
            np.lib.format.write_array_header_1_0(fh, header)
    with pytest.raises(CheckpointError, match="Q-matrices of shape"):
        load_checkpoint(huge)


def test_a_checkpoint_holds_only_what_was_explored(good_checkpoint):
    path, arrays = good_checkpoint
    rows = int(arrays["n_rows"].max())
    assert arrays["q"].shape[1] == rows  # not the table's spare capacity
    assert path.stat().st_size < 64 * 1024


def test_truncated_and_foreign_files_are_refused(tmp_path, good_checkpoint):
    path, _ = good_checkpoint
    cut = tmp_path / "cut.npz"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(CheckpointError, match="not a readable"):
        load_checkpoint(cut)
    npy = tmp_path / "plain.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(CheckpointError):
        load_checkpoint(npy)
    assert load_checkpoint(path).episode == 1000


def test_resume_refuses_run_flags_and_keeps_a_named_checkpoint(tmp_path):
    from sbc.cli import main

    ckpt = tmp_path / "mine.npz"
    out = tmp_path / "cm.json"
    args = ["learn", "--tls", "1", "--episodes", "30000", "--checkpoint", str(ckpt)]
    assert main([*args, "--checkpoint-every", "10000", "--out", str(out)]) == 0
    assert ckpt.exists()  # the user named it: it stays
    assert main(["learn", "--resume", str(ckpt), "--seed", "5", "--out", str(out)]) == 2
    assert main(["learn", "--resume", str(ckpt), "--out", str(tmp_path / "again.json")]) == 0
    assert ckpt.exists()
    assert (tmp_path / "again.json").read_bytes() == out.read_bytes()
