"""Learner checkpoints as ``.npz`` (no pickle): Q-matrices, DS, RNG state, counters.

Resuming from a checkpoint continues with exactly the draws the uninterrupted run would
have made, so both end with the same Q-matrices and the same control model.

A checkpoint holds only what was explored: per Q-matrix the explored states' keys in row
order and their Q-values and update counts (the hash table is rebuilt on load, so a
checkpoint does not grow with the table's spare capacity). It carries a SHA-256 digest
of its metadata and arrays; a file whose digest does not match (edited, truncated,
corrupted) is refused. Every array's header is read and checked (name, dtype, shape
against the recorded learner) before any array data is loaded, so a foreign or huge
array costs nothing.
"""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
from pathlib import Path

import numpy as np

from learning.config import LearnerConfig
from learning.exact import ExactEvaluation
from learning.kernel import N_STATS, get_row
from learning.qtable import INITIAL_ROWS, QTables
from learning.time_exact import TimedEvaluation
from learning.trainer import CurvePoint, Learner, check_timing
from sbc.atomic import atomic_write_with
from sbc.errors import CheckpointError, InputError
from sbc.product import Product, validate_tls
from sbc.textfile import parse_json
from sbc.timing import CellTiming

FORMAT = "sbc.checkpoint/2"
#: Columns of the saved learning curve (``mean_cycles`` holds the mean seconds of a
#: time-objective run, whose curve is in seconds).
_CURVE_COLUMNS = ("episodes", "steps", "train_seconds", "success_probability", "mean_cycles")
#: Arrays of a checkpoint, in digest order.
_ARRAYS = ("meta", "state_keys", "q", "visits", "n_rows", "rng", "stats", "curve")
#: Largest meta document read (it holds the product and the config: a few kB).
_MAX_META_CHARS = 1_000_000


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in _ARRAYS:
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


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
    if learner.timing is not None:
        meta["timing"] = learner.timing.to_dict()
    curve = np.array(
        [[p.episodes, p.steps, p.train_seconds, p.evaluation.success_probability,
          _curve_mean(p.evaluation)] for p in learner.curve],
        dtype=np.float64,
    ).reshape(-1, len(_CURVE_COLUMNS))  # fmt: skip
    t = learner.tables
    rows = int(t.n_rows.max()) if t.n_rows.size else 0
    state_keys = np.full((t.tables, rows), -1, dtype=np.int64)
    for table in range(t.tables):
        used = t.keys[table] != -1
        state_keys[table, t.rows[table][used]] = t.keys[table][used]
    arrays = {
        "meta": np.array(json.dumps(meta, allow_nan=False)),
        "state_keys": state_keys,
        "q": t.q[:, :rows],
        "visits": t.visits[:, :rows],
        "n_rows": t.n_rows,
        "rng": learner.rng,
        "stats": learner.stats,
        "curve": curve,
    }
    arrays["digest"] = np.array(_digest(arrays))
    atomic_write_with(path, lambda fh: np.savez_compressed(fh, **arrays))


def _bad(p: Path, what: str) -> CheckpointError:
    return CheckpointError(f"{p}: {what}")


def _headers(p: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Shape and dtype of every array, from the .npy headers alone (no data read)."""
    out = {}
    try:
        with zipfile.ZipFile(p) as zf:
            for info in zf.infolist():
                name = info.filename.removesuffix(".npy")
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                    elif version == (2, 0):
                        shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
                    else:
                        raise ValueError(f"unsupported .npy version {version}")
                out[name] = (tuple(shape), dtype)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise _bad(p, f"not a readable .npz checkpoint ({type(exc).__name__}: {exc})") from None
    return out


def load_checkpoint(path: str | Path) -> Learner:
    """Rebuild a learner from a checkpoint, checking every array before any kernel sees it.

    Raises:
        CheckpointError: for a missing, corrupt, foreign, tampered or inconsistent file.
    """
    p = Path(path)
    if not p.is_file():
        raise _bad(p, "checkpoint not found (or not a regular file)")
    headers = _headers(p)
    need = {*_ARRAYS, "digest"}
    if set(headers) != need:
        missing, extra = sorted(need - set(headers)), sorted(set(headers) - need)
        raise _bad(p, f"not an SBC checkpoint (missing arrays {missing}, unknown {extra})")
    shape, dtype = headers["meta"]
    if shape != () or dtype.kind != "U" or dtype.itemsize // 4 > _MAX_META_CHARS:
        raise _bad(p, "array 'meta' must hold one JSON text")
    try:
        with np.load(p, allow_pickle=False) as data:
            meta_text = str(data["meta"])
            digest = str(data["digest"])
            meta = _meta(p, meta_text)
            product, tls, config, episode, train_seconds, timing = meta
            _check_headers(p, headers, config, tls)
            arrays = {k: data[k] for k in _ARRAYS}
    except CheckpointError:
        raise
    except Exception as exc:  # noqa: BLE001  (zip, npy and OS errors alike: a bad file)
        raise _bad(p, f"not a readable .npz checkpoint ({type(exc).__name__}: {exc})") from None
    if _digest(arrays) != digest:
        raise _bad(p, "its contents do not match its digest (the file was changed or is corrupt)")
    tables = _tables(p, arrays, config, tls)
    rng, stats, curve_raw = arrays["rng"], arrays["stats"], arrays["curve"]
    if (stats < 0).any():
        raise _bad(p, f"array 'stats' must hold {N_STATS} non-negative counters")
    curve = [_curve_point(p, r, config) for r in curve_raw]
    return Learner(
        product, tls, config, tables, rng.copy(), episode, stats.copy(), train_seconds, curve,
        timing,
    )  # fmt: skip


def _curve_mean(ev: object) -> float:
    return float(ev.mean_seconds if isinstance(ev, TimedEvaluation) else ev.mean_cycles)


def _meta(p: Path, text: str) -> tuple[Product, int, LearnerConfig, int, float, CellTiming | None]:
    meta = parse_json(text, f"{p}: field 'meta'", CheckpointError)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise _bad(p, f"field 'format': expected {FORMAT!r}")
    try:
        product = Product.from_dict(meta["product"], f"{p}: product")
        tls = validate_tls(meta["tls"], f"{p}: field 'tls'")
        if not isinstance(meta["config"], dict):
            raise _bad(p, "field 'config' must be an object")
        config = LearnerConfig(**meta["config"])
        episode = meta["episode"]
        train_seconds = meta.get("train_seconds", 0.0)
        timing = None
        if "timing" in meta:
            timing = CellTiming.from_dict(meta["timing"], f"{p}: field 'timing'")
        check_timing(product, tls, config, timing)
    except KeyError as exc:
        raise _bad(p, f"field {exc} is missing") from None
    except TypeError as exc:
        raise _bad(p, f"bad metadata ({exc})") from None
    except InputError as exc:
        raise CheckpointError(str(exc)) from None
    if type(episode) is not int or not 0 <= episode <= config.resolved_episodes(tls):
        raise _bad(p, f"field 'episode': {str(episode)[:30]} is not an episode of this run")
    if type(train_seconds) not in (int, float) or not math.isfinite(train_seconds):
        raise _bad(p, "field 'train_seconds' must be a finite number")
    return product, tls, config, episode, float(train_seconds), timing


def _check_headers(
    p: Path, headers: dict[str, tuple[tuple[int, ...], np.dtype]], config: LearnerConfig, tls: int
) -> None:
    """Every array's shape and dtype fit the recorded learner (before reading data)."""
    tables = 1 if config.agents == "single" or config.shared_q else tls
    actions = tls + 1 if config.agents == "single" else 2
    k_shape = headers["state_keys"][0]
    rows = k_shape[1] if len(k_shape) == 2 else -1
    expected = {
        "state_keys": ((tables, rows), np.dtype(np.int64)),
        "q": ((tables, rows, actions), np.dtype(np.float64)),
        "visits": ((tables, rows, actions), np.dtype(np.int64)),
        "n_rows": ((tables,), np.dtype(np.int64)),
        "rng": ((1,), np.dtype(np.uint64)),
        "stats": ((N_STATS,), np.dtype(np.int64)),
    }
    if rows < 0 or k_shape[0] != tables or rows * tables > 1 << 31:
        raise _bad(p, f"array 'state_keys' of shape {k_shape} does not fit the recorded learner")
    for name, (shape, dtype) in expected.items():
        got_shape, got_dtype = headers[name]
        if got_shape != shape or got_dtype != dtype:
            what = "Q-matrices" if name == "q" else f"array {name!r}"
            raise _bad(p, f"{what} of shape {got_shape} do not fit the recorded learner")
    c_shape, c_dtype = headers["curve"]
    if len(c_shape) != 2 or c_shape[1] != len(_CURVE_COLUMNS) or c_dtype != np.float64:
        raise _bad(p, "array 'curve' has the wrong shape")
    if c_shape[0] > config.curve_points + 1:
        raise _bad(p, f"array 'curve' has more points than the run records ({c_shape[0]})")


def _tables(p: Path, arrays: dict[str, np.ndarray], config: LearnerConfig, tls: int) -> QTables:
    """Rebuild the Q-matrices and their DS, checked so that the kernels can trust them."""
    keys, q, visits, n_rows = arrays["state_keys"], arrays["q"], arrays["visits"], arrays["n_rows"]
    rows = keys.shape[1]
    if not np.isfinite(q).all() or (visits < 0).any():
        raise _bad(p, "Q-matrices must have finite values and non-negative update counts")
    if (n_rows < 0).any() or (n_rows > rows).any() or (rows and n_rows.max() != rows):
        raise _bad(p, "the DS (state keys) and the explored-state counts disagree")
    cap = INITIAL_ROWS
    while cap < rows + 1:
        cap *= 2
    actions = q.shape[2]
    tables = QTables(keys.shape[0], actions, row_capacity=cap)
    for t in range(keys.shape[0]):
        n = int(n_rows[t])
        used = keys[t, :n]
        if (used < 0).any() or (keys[t, n:] != -1).any() or len(np.unique(used)) != n:
            raise _bad(p, f"the DS of Q-matrix {t} holds invalid or duplicate state keys")
        if q[t, n:].any() or visits[t, n:].any():
            raise _bad(p, f"Q-matrix {t} has values beyond its explored states")
        for key in used:
            get_row(tables.keys, tables.rows, tables.n_rows, t, np.int64(key), tables.shift)
    tables.q[:, :rows] = q
    tables.visits[:, :rows] = visits
    return tables


def _curve_point(p: Path, r: np.ndarray, config: LearnerConfig) -> CurvePoint:
    episodes, steps, seconds, success, mean = (float(x) for x in r)
    ok = (
        all(math.isfinite(x) and x >= 0 for x in (episodes, steps, seconds))
        and episodes == int(episodes)
        and steps == int(steps)
        and 0.0 <= success <= 1.0
        and (math.isnan(mean) or (math.isfinite(mean) and mean >= 0))
    )
    if not ok:
        raise _bad(p, "array 'curve' holds values that no learning curve has")
    nan, cap = math.nan, config.max_cycles
    if config.objective == "time":
        evaluation: ExactEvaluation | TimedEvaluation = TimedEvaluation(
            success, mean, nan, nan, nan, nan, nan, cap, -1
        )
    else:
        evaluation = ExactEvaluation(success, mean, nan, nan, nan, cap, -1)
    return CurvePoint(int(episodes), int(steps), seconds, evaluation)


__all__ = ["FORMAT", "load_checkpoint", "save_checkpoint"]
