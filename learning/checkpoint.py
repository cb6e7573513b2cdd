"""Learner checkpoints as ``.npz`` (no pickle): Q-matrices, DS, RNG state, counters.

Resuming from a checkpoint continues with exactly the draws the uninterrupted run would
have made, so both end with the same Q-matrices and the same control model.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from learning.config import LearnerConfig
from learning.qtable import QTables
from learning.trainer import CurvePoint, Evaluation, Learner
from sbc.atomic import atomic_write_with
from sbc.errors import CheckpointError, InputError
from sbc.product import Product

FORMAT = "sbc.checkpoint/1"
_EVAL_FIELDS = ("episodes", "success", "mean_cycles", "forbidden", "truncated", "missing")


def save_checkpoint(learner: Learner, path: str | Path) -> None:
    """Write the learner's whole state to ``path`` atomically."""
    meta = {
        "format": FORMAT,
        "product": learner.product.to_dict(),
        "tls": learner.tls,
        "config": learner.config.to_dict(),
        "episode": learner.episode,
        "train_seconds": learner.train_seconds,
    }
    curve = np.array(
        [[p.episodes, p.steps, p.train_seconds] + [getattr(p.evaluation, f) for f in _EVAL_FIELDS]
         for p in learner.curve],
        dtype=np.float64,
    ).reshape(-1, 3 + len(_EVAL_FIELDS))  # fmt: skip
    t = learner.tables
    arrays = {
        "meta": np.array(json.dumps(meta, allow_nan=False)),
        "keys": t.keys,
        "rows": t.rows,
        "n_rows": t.n_rows,
        "q": t.q,
        "rng": learner.rng,
        "stats": learner.stats,
        "curve": curve,
    }
    atomic_write_with(path, lambda fh: np.savez(fh, **arrays))


def load_checkpoint(path: str | Path) -> Learner:
    """Rebuild a learner from a checkpoint.

    Raises:
        CheckpointError: for a missing, corrupt or foreign file.
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise CheckpointError(f"{p}: checkpoint not found") from None
    except (OSError, ValueError, EOFError) as exc:
        raise CheckpointError(f"{p}: not a readable .npz checkpoint ({exc})") from None
    need = {"meta", "keys", "rows", "n_rows", "q", "rng", "stats", "curve"}
    if not need <= set(arrays):
        raise CheckpointError(f"{p}: missing arrays {sorted(need - set(arrays))}")
    try:
        meta: dict[str, Any] = json.loads(str(arrays["meta"]))
    except ValueError:
        raise CheckpointError(f"{p}: field 'meta' is not JSON") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{p}: field 'format': expected {FORMAT!r}")
    try:
        product = Product.from_dict(meta["product"], f"{p}: product")
        config = LearnerConfig(**meta["config"])
        tls = int(meta["tls"])
        episode = int(meta["episode"])
    except (KeyError, TypeError) as exc:
        raise CheckpointError(f"{p}: bad metadata ({exc})") from None
    except InputError as exc:
        raise CheckpointError(str(exc)) from None
    q = arrays["q"]
    tables_expected = 1 if config.agents == "single" or config.shared_q else tls
    actions_expected = tls + 1 if config.agents == "single" else 2
    if q.ndim != 3 or q.shape[0] != tables_expected or q.shape[2] != actions_expected:
        raise CheckpointError(f"{p}: Q-matrices of shape {q.shape} do not fit the recorded learner")
    if arrays["keys"].shape != (q.shape[0], 2 * q.shape[1]) or arrays["rng"].dtype != np.uint64:
        raise CheckpointError(f"{p}: DS arrays do not fit the Q-matrices")
    tables = QTables.from_arrays(
        arrays["keys"].astype(np.int64), arrays["rows"].astype(np.int64),
        arrays["n_rows"].astype(np.int64), q.astype(np.float64),
    )  # fmt: skip
    curve = [
        CurvePoint(
            int(r[0]),
            int(r[1]),
            float(r[2]),
            Evaluation(int(r[3]), float(r[4]), float(r[5]), int(r[6]), int(r[7]), int(r[8])),
        )  # fmt: skip
        for r in arrays["curve"]
    ]
    learner = Learner(
        product, tls, config, tables, arrays["rng"].copy(), episode,
        arrays["stats"].astype(np.int64), float(meta.get("train_seconds", 0.0)), curve,
    )  # fmt: skip
    return learner
