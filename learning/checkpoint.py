"""Learner checkpoints as ``.npz`` (no pickle): the engine's tables, RNG state, counters.

Resuming from a checkpoint continues with exactly the draws the uninterrupted run would
have made, so both end with the same tables and the same control model.

A checkpoint holds only what was explored: per table the explored states' keys in row
order and their rows (the hash tables are rebuilt on load, so a checkpoint does not
grow with the tables' spare capacity). Which arrays an engine keeps, and how they are
checked, is :mod:`learning.engine_state`. It carries a SHA-256 digest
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
from typing import Any

import numpy as np

from learning.config import LearnerConfig
from learning.engine_state import engine_arrays, engine_from_arrays, engine_spec
from learning.exact import ExactEvaluation
from learning.kernel import N_STATS
from learning.time_exact import TimedEvaluation
from learning.trainer import CurvePoint, Learner, check_timing
from sbc.kernel.atomic import atomic_write_with
from sbc.kernel.errors import CheckpointError, InputError
from sbc.kernel.product import Product, validate_tls
from sbc.kernel.textfile import parse_json
from sbc.kernel.timing import CellTiming

#: 4: the c agents' contexts carry N_i (learning.deferral); a /3 file's keys mean other contexts.
FORMAT = "sbc.checkpoint/4"
#: Columns of the saved learning curve (``mean_cycles`` holds the mean seconds of a
#: time-objective run, whose curve is in seconds).
_CURVE_COLUMNS = ("episodes", "steps", "train_seconds", "success_probability", "mean_cycles")
#: Arrays of every checkpoint besides the engine's.
_COMMON = ("meta", "rng", "stats", "curve")
#: Largest meta document read (it holds the product and the config: a few kB).
_MAX_META_CHARS = 1_000_000


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(k for k in arrays if k != "digest"):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_checkpoint(learner: Learner, path: str | Path) -> None:
    """Write the learner's whole state to ``path`` atomically."""
    config = learner.config.to_dict()
    config["preset"] = learner.config.preset
    meta = {
        "format": FORMAT,
        "product": learner.product.to_dict(),
        "tls": learner.tls,
        "config": config,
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
    # Keyword arguments of numpy.savez_compressed: the arrays by name.
    arrays: dict[str, Any] = {
        "meta": np.array(json.dumps(meta, allow_nan=False)),
        **engine_arrays(learner.engine),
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
    if "meta" not in headers:
        raise _bad(
            p, f"not an SBC checkpoint (missing arrays ['meta'], unknown {sorted(headers)[:5]})"
        )
    shape, dtype = headers["meta"]
    if shape != () or dtype.kind != "U" or dtype.itemsize // 4 > _MAX_META_CHARS:
        raise _bad(p, "array 'meta' must hold one JSON text")
    try:
        with np.load(p, allow_pickle=False) as data:
            meta_text = str(data["meta"])
            meta = _meta(p, meta_text)
            product, tls, config, episode, train_seconds, timing = meta
            spec = engine_spec(config, tls)
            need = {*_COMMON, *spec, "digest"}
            if set(headers) != need:
                missing, extra = sorted(need - set(headers)), sorted(set(headers) - need)
                raise _bad(p, f"not an SBC checkpoint (missing arrays {missing}, unknown {extra})")
            _check_headers(p, headers, spec, config)
            digest = str(data["digest"])
            arrays = {k: data[k] for k in (*_COMMON, *spec)}
    except CheckpointError:
        raise
    except Exception as exc:  # noqa: BLE001  (zip, npy and OS errors alike: a bad file)
        raise _bad(p, f"not a readable .npz checkpoint ({type(exc).__name__}: {exc})") from None
    if _digest(arrays) != digest:
        raise _bad(p, "its contents do not match its digest (the file was changed or is corrupt)")
    engine = engine_from_arrays(config, tls, {k: arrays[k] for k in spec}, lambda w: _bad(p, w))
    rng, stats, curve_raw = arrays["rng"], arrays["stats"], arrays["curve"]
    if (stats < 0).any():
        raise _bad(p, f"array 'stats' must hold {N_STATS} non-negative counters")
    curve = [_curve_point(p, r, config) for r in curve_raw]
    return Learner(
        product, tls, config, engine, rng.copy(), episode, stats.copy(), train_seconds, curve,
        timing,
    )  # fmt: skip


def _curve_mean(ev: ExactEvaluation | TimedEvaluation) -> float:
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
        config = LearnerConfig.from_dict(meta["config"])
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
        raise CheckpointError(f"{p}: {exc}") from None
    limit = config.budget(tls) if config.budget_unit == "episodes" else 1 << 62
    if type(episode) is not int or not 0 <= episode <= limit:
        raise _bad(p, f"field 'episode': {str(episode)[:30]} is not an episode of this run")
    if type(train_seconds) not in (int, float) or not math.isfinite(train_seconds):
        raise _bad(p, "field 'train_seconds' must be a finite number")
    return product, tls, config, episode, float(train_seconds), timing


def _check_headers(
    p: Path,
    headers: dict[str, tuple[tuple[int, ...], np.dtype]],
    spec: dict[str, tuple[np.dtype, tuple[int | str, ...]]],
    config: LearnerConfig,
) -> None:
    """Every array's shape and dtype fit the recorded learner (before reading data):
    fixed sizes as the engine declares them, and every named size (rows, blocks) the
    same wherever it appears, and small enough to allocate."""
    fixed = {
        "rng": (np.dtype(np.uint64), (1,)),
        "stats": (np.dtype(np.int64), (N_STATS,)),
    }
    sizes: dict[str, int] = {}
    for name, (dtype, dims) in {**spec, **fixed}.items():
        got_shape, got_dtype = headers[name]
        ok = got_dtype == dtype and len(got_shape) == len(dims)
        for want, got in zip(dims, got_shape, strict=False):
            if not ok:
                break
            if isinstance(want, str):
                ok = sizes.setdefault(want, got) == got and got < 1 << 31
            else:
                ok = want == got
        if ok and int(np.prod(got_shape, dtype=np.int64)) > 1 << 31:
            ok = False
        if not ok:
            what = "Q-matrices" if name == "q" else f"array {name!r}"
            raise _bad(p, f"{what} of shape {got_shape} do not fit the recorded learner")
    c_shape, c_dtype = headers["curve"]
    if len(c_shape) != 2 or c_shape[1] != len(_CURVE_COLUMNS) or c_dtype != np.float64:
        raise _bad(p, "array 'curve' has the wrong shape")
    if c_shape[0] > config.curve_points + 1:
        raise _bad(p, f"array 'curve' has more points than the run records ({c_shape[0]})")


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
            success, nan, nan, nan, nan, cap, -1, mean_seconds=mean
        )
    else:
        evaluation = ExactEvaluation(success, mean, nan, nan, nan, cap, -1)
    return CurvePoint(int(episodes), int(steps), seconds, evaluation)


__all__ = ["FORMAT", "load_checkpoint", "save_checkpoint"]
