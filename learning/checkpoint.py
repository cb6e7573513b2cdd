"""Learner checkpoints as ``.npz`` (no pickle): Q-matrices, DS, RNG state, counters.

Resuming from a checkpoint continues with exactly the draws the uninterrupted run would
have made, so both end with the same Q-matrices and the same control model.
"""

from __future__ import annotations

import json
from math import nan
from pathlib import Path
from typing import Any

import numpy as np

from learning.config import LearnerConfig
from learning.exact import ExactEvaluation
from learning.kernel import N_STATS
from learning.qtable import QTables
from learning.trainer import CurvePoint, Learner
from sbc.atomic import atomic_write_with
from sbc.errors import CheckpointError, InputError
from sbc.product import Product, validate_tls

FORMAT = "sbc.checkpoint/2"
#: Columns of the saved learning curve.
_CURVE_COLUMNS = ("episodes", "steps", "train_seconds", "success_probability", "mean_cycles")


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
        [[p.episodes, p.steps, p.train_seconds, p.evaluation.success_probability,
          p.evaluation.mean_cycles] for p in learner.curve],
        dtype=np.float64,
    ).reshape(-1, len(_CURVE_COLUMNS))  # fmt: skip
    t = learner.tables
    arrays = {
        "meta": np.array(json.dumps(meta, allow_nan=False)),
        "keys": t.keys,
        "rows": t.rows,
        "n_rows": t.n_rows,
        "q": t.q,
        "visits": t.visits,
        "rng": learner.rng,
        "stats": learner.stats,
        "curve": curve,
    }
    atomic_write_with(path, lambda fh: np.savez(fh, **arrays))


def _bad(p: Path, what: str) -> CheckpointError:
    return CheckpointError(f"{p}: {what}")


def load_checkpoint(path: str | Path) -> Learner:
    """Rebuild a learner from a checkpoint, checking every array before any kernel sees it.

    Raises:
        CheckpointError: for a missing, corrupt, foreign or inconsistent file.
    """
    p = Path(path)
    if not p.is_file():
        raise _bad(p, "checkpoint not found")
    try:
        with np.load(p, allow_pickle=False) as data:
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise _bad(p, "not a .npz checkpoint")
            arrays = {k: data[k] for k in data.files}
    except CheckpointError:
        raise
    except Exception as exc:  # noqa: BLE001  (zip, npy and OS errors alike: a bad file)
        raise _bad(p, f"not a readable .npz checkpoint ({type(exc).__name__}: {exc})") from None
    need = {"meta", "keys", "rows", "n_rows", "q", "visits", "rng", "stats", "curve"}
    if not need <= set(arrays):
        raise _bad(p, f"missing arrays {sorted(need - set(arrays))}")
    try:
        meta: dict[str, Any] = json.loads(str(arrays["meta"]))
    except ValueError:
        raise _bad(p, "field 'meta' is not JSON") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise _bad(p, f"field 'format': expected {FORMAT!r}")
    try:
        product = Product.from_dict(meta["product"], f"{p}: product")
        tls = validate_tls(meta["tls"], f"{p}: field 'tls'")
        config = LearnerConfig(**meta["config"])
        episode = meta["episode"]
        train_seconds = float(meta.get("train_seconds", 0.0))
    except KeyError as exc:
        raise _bad(p, f"field {exc} is missing") from None
    except (TypeError, ValueError) as exc:
        raise _bad(p, f"bad metadata ({exc})") from None
    except InputError as exc:
        raise CheckpointError(str(exc)) from None
    if type(episode) is not int or not 0 <= episode <= config.resolved_episodes(tls):
        raise _bad(p, f"field 'episode': {episode!r} is not an episode of this run")
    tables = _check_tables(p, arrays, config, tls)
    rng, stats, curve_raw = arrays["rng"], arrays["stats"], arrays["curve"]
    if rng.shape != (1,) or rng.dtype != np.uint64:
        raise _bad(p, "array 'rng' must hold one uint64")
    if stats.shape != (N_STATS,) or stats.dtype != np.int64 or (stats < 0).any():
        raise _bad(p, f"array 'stats' must hold {N_STATS} non-negative int64 counters")
    if curve_raw.ndim != 2 or curve_raw.shape[1] != len(_CURVE_COLUMNS):
        raise _bad(p, "array 'curve' has the wrong shape")
    curve = [
        CurvePoint(
            int(r[0]),
            int(r[1]),
            float(r[2]),
            ExactEvaluation(float(r[3]), float(r[4]), nan, nan, nan, config.max_cycles, -1),
        )  # fmt: skip
        for r in curve_raw
    ]
    return Learner(
        product, tls, config, tables, rng.copy(), episode, stats.copy(), train_seconds, curve
    )


def _check_tables(
    p: Path, arrays: dict[str, np.ndarray], config: LearnerConfig, tls: int
) -> QTables:
    """The Q-matrices and DS, checked so that the kernels can trust them."""
    q, keys, rows, n_rows = arrays["q"], arrays["keys"], arrays["rows"], arrays["n_rows"]
    visits = arrays["visits"]
    tables = 1 if config.agents == "single" or config.shared_q else tls
    actions = tls + 1 if config.agents == "single" else 2
    if q.ndim != 3 or q.shape[0] != tables or q.shape[2] != actions or q.dtype != np.float64:
        raise _bad(p, f"Q-matrices of shape {q.shape} do not fit the recorded learner")
    cap = q.shape[1]
    if cap < 1 or cap & (cap - 1) or not np.isfinite(q).all():
        raise _bad(p, "Q-matrices must have a power-of-two row count and finite values")
    for name, arr in (("keys", keys), ("rows", rows)):
        if arr.shape != (tables, 2 * cap) or arr.dtype != np.int64:
            raise _bad(p, f"array {name!r} does not fit the Q-matrices")
    if n_rows.shape != (tables,) or n_rows.dtype != np.int64:
        raise _bad(p, "array 'n_rows' does not fit the Q-matrices")
    if visits.shape != q.shape or visits.dtype != np.int64 or (visits < 0).any():
        raise _bad(p, "array 'visits' does not fit the Q-matrices")
    used = keys != -1
    if (used.sum(axis=1) != n_rows).any() or (n_rows > cap).any() or (keys < -1).any():
        raise _bad(p, "the DS (keys) and the explored-state counts disagree")
    rows_used = np.where(used, rows, 0)
    if (rows_used < 0).any() or (np.where(used, rows, -1) >= n_rows[:, None]).any():
        raise _bad(p, "the DS points at Q rows that do not exist")
    return QTables.from_arrays(keys.copy(), rows.copy(), n_rows.copy(), q.copy(), visits.copy())
