"""An engine's state as named arrays, and back, checked so the kernels can trust it.

Checkpoints (:mod:`learning.checkpoint`) store what :func:`engine_arrays` returns and
rebuild with :func:`engine_from_arrays`; :func:`engine_spec` says, before any data is
read, which arrays an engine has, their dtypes and their shapes (named sizes such as
``"rows"`` must agree wherever they appear). Only explored rows are stored; the hash
tables are rebuilt from the keys.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from learning.config import LearnerConfig
from learning.ds import DS, grown
from learning.dyna import SLOTS
from learning.engines import DeferralEngine, DynaEngine, Engine, PaperEngine
from learning.kernel import get_row
from learning.qtable import INITIAL_ROWS, QTables
from sbc.kernel.errors import CheckpointError

Spec = dict[str, tuple[np.dtype, tuple[int | str, ...]]]
I8, I32, I64, F64 = (np.dtype(t) for t in (np.int8, np.int32, np.int64, np.float64))


def engine_spec(config: LearnerConfig, tls: int) -> Spec:
    """The arrays of the engine ``config`` runs, with dtype and shape."""
    if config.preset == "paper":
        tables = 1 if config.agents == "single" or config.shared_q else tls
        a = tls + 1 if config.agents == "single" else 2
        return {
            "state_keys": (I64, (tables, "rows")),
            "q": (F64, (tables, "rows", a)),
            "visits": (I64, (tables, "rows", a)),
            "n_rows": (I64, (tables,)),
        }
    if config.agents == "single":
        a = tls + 1
        return {
            "state_keys": (I64, (1, "rows")),
            **{k: (F64, ("rows", a)) for k in ("q", "qp", "qm", "cost")},
            "n": (I64, ("rows", a)),
            "blk": (I64, ("rows", a)),
            "v": (F64, ("rows",)),
            "vp": (F64, ("rows",)),
            "succ": (I32, ("blocks", SLOTS)),
            "cnt": (I32, ("blocks", SLOTS)),
            "nxt": (I64, ("blocks",)),
            "rule_keys": (I64, (1, "rule_rows")),
            "rule": (I8, ("rule_rows",)),
            "n_rows": (I64, (1,)),
            "n_blocks": (I64, (1,)),
            "rule_n_rows": (I64, (1,)),
        }
    return {
        "state_keys": (I64, (tls, "rows")),
        "q": (F64, (tls, "rows", 2)),
        "s2": (F64, (tls, "rows", 2)),
        "n": (I64, (tls, "rows", 2)),
        "n_rows": (I64, (tls,)),
        "rule_keys": (I64, (tls, "rule_rows")),
        "rule": (I8, (tls, "rule_rows")),
        "rule_n_rows": (I64, (tls,)),
    }


def engine_arrays(engine: Engine) -> dict[str, np.ndarray]:
    """The engine's explored state as named arrays (:func:`engine_spec`)."""
    if isinstance(engine, PaperEngine):
        t = engine.tables
        rows = int(t.n_rows.max()) if t.n_rows.size else 0
        keys = np.full((t.tables, rows), -1, dtype=np.int64)
        for table in range(t.tables):
            used = t.keys[table] != -1
            keys[table, t.rows[table][used]] = t.keys[table][used]
        return {"state_keys": keys, "q": t.q[:, :rows], "visits": t.visits[:, :rows],
                "n_rows": t.n_rows}  # fmt: skip
    if isinstance(engine, DynaEngine):
        rows, blocks = int(engine.ds.n_rows[0]), int(engine.n_blocks[0])
        rrows = int(engine.rules.n_rows[0])
        out = {"state_keys": engine.ds.keys_in_row_order()}
        for name in ("q", "qp", "qm", "cost", "n", "blk", "v", "vp"):
            out[name] = getattr(engine, name)[:rows]
        for name in ("succ", "cnt", "nxt"):
            out[name] = getattr(engine, name)[:blocks]
        out["rule_keys"] = engine.rules.keys_in_row_order()
        out["rule"] = engine.rule[:rrows]
        out["n_rows"] = engine.ds.n_rows
        out["n_blocks"] = engine.n_blocks
        out["rule_n_rows"] = engine.rules.n_rows
        return out
    rows, rrows = int(engine.ds.n_rows.max()), int(engine.rules.n_rows.max())
    return {
        "state_keys": engine.ds.keys_in_row_order(),
        "q": engine.q[:, :rows],
        "s2": engine.s2[:, :rows],
        "n": engine.n[:, :rows],
        "n_rows": engine.ds.n_rows,
        "rule_keys": engine.rules.keys_in_row_order(),
        "rule": engine.rule[:, :rrows],
        "rule_n_rows": engine.rules.n_rows,
    }


def _keys(keys: np.ndarray, n_rows: np.ndarray, what: str, bad: Callable) -> None:
    """Each table's first ``n_rows`` keys distinct and non-negative, -1 beyond."""
    if (
        (n_rows < 0).any()
        or (n_rows > keys.shape[1]).any()
        or (keys.shape[1] and n_rows.max() != keys.shape[1])
    ):
        raise bad(f"the DS ({what}) and the explored-state counts disagree")
    for t in range(keys.shape[0]):
        n = int(n_rows[t])
        used = keys[t, :n]
        if (used < 0).any() or (keys[t, n:] != -1).any() or len(np.unique(used)) != n:
            raise bad(f"the DS of table {t} holds invalid or duplicate state keys ({what})")


def _finite(bad: Callable, **arrays: np.ndarray) -> None:
    for name, a in arrays.items():
        if not np.isfinite(a).all():
            raise bad(f"array {name!r} must have finite values")


def _counts(bad: Callable, **arrays: np.ndarray) -> None:
    for name, a in arrays.items():
        if (a < 0).any():
            raise bad(f"array {name!r} must hold non-negative update counts")


def _rules(rule: np.ndarray, bad: Callable) -> None:
    if ((rule < 0) | (rule > 2)).any():
        raise bad("array 'rule' must hold 0 (unknown), 1 (permitted) or 2 (forbidden)")


def _beyond(bad: Callable, n_rows: np.ndarray, axis: int, **arrays: np.ndarray) -> None:
    """No values beyond a table's explored rows."""
    for name, a in arrays.items():
        for t in range(n_rows.shape[0]):
            tail = a[t, int(n_rows[t]) :] if axis == 1 else a[int(n_rows[t]) :]
            if tail.any():
                raise bad(f"array {name!r} has values beyond its explored states")


def _capacity(rows: int) -> int:
    cap = INITIAL_ROWS
    while cap < rows + 1:
        cap *= 2
    return cap


def engine_from_arrays(
    config: LearnerConfig, tls: int, a: dict[str, np.ndarray], bad: Callable[[str], Exception]
) -> Engine:
    """Rebuild an engine from :func:`engine_arrays` (shapes already checked against
    :func:`engine_spec`), refusing values no run produces.

    Raises:
        CheckpointError: through ``bad(message)``.
    """
    keys, n_rows = a["state_keys"], a["n_rows"]
    if config.preset == "paper":
        q, visits = a["q"], a["visits"]
        if not np.isfinite(q).all() or (visits < 0).any():
            raise bad("Q-matrices must have finite values and non-negative update counts")
        _keys(keys, n_rows, "state keys", bad)
        _beyond(bad, n_rows, 1, q=q, visits=visits)
        rows = keys.shape[1]
        tables = QTables(keys.shape[0], q.shape[2], row_capacity=_capacity(rows))
        for t in range(keys.shape[0]):
            for key in keys[t, : int(n_rows[t])]:
                get_row(tables.keys, tables.rows, tables.n_rows, t, np.int64(key), tables.shift)
        tables.q[:, :rows] = q
        tables.visits[:, :rows] = visits
        return PaperEngine(tables)
    rkeys, rn_rows = a["rule_keys"], a["rule_n_rows"]
    _keys(keys, n_rows, "state keys", bad)
    _keys(rkeys, rn_rows, "rule keys", bad)
    _rules(a["rule"], bad)
    if config.agents == "single":
        return _dyna(tls, a, bad)
    _finite(bad, q=a["q"], s2=a["s2"])
    _counts(bad, n=a["n"])
    _beyond(bad, n_rows, 1, q=a["q"], s2=a["s2"], n=a["n"])
    engine = DeferralEngine(tls)
    engine.ds = DS.from_keys(keys, n_rows)
    engine.rules = DS.from_keys(rkeys, rn_rows)
    size, rsize = engine.ds.capacity, engine.rules.capacity
    engine.q = grown(a["q"].copy(), 1, size)
    engine.s2 = grown(a["s2"].copy(), 1, size)
    engine.n = grown(a["n"].copy(), 1, size)
    engine.rule = grown(a["rule"].copy(), 1, rsize)
    return engine


def _dyna(tls: int, a: dict[str, np.ndarray], bad: Callable) -> DynaEngine:
    rows, blocks = int(a["n_rows"][0]), int(a["n_blocks"][0])
    if blocks != a["succ"].shape[0] or rows != a["q"].shape[0]:
        raise bad("the learned model's block count does not fit its arrays")
    _finite(bad, q=a["q"], qp=a["qp"], qm=a["qm"], cost=a["cost"], v=a["v"], vp=a["vp"])
    _counts(bad, n=a["n"], cnt=a["cnt"])
    blk, succ, nxt = a["blk"], a["succ"], a["nxt"]
    if ((blk < -1) | (blk >= blocks)).any() or ((nxt < -1) | (nxt >= blocks)).any():
        raise bad("the learned model links to blocks it does not have")
    if ((succ < -2) | (succ >= rows)).any():
        raise bad("the learned model names successor states that were never explored")
    engine = DynaEngine(tls + 1)
    engine.ds = DS.from_keys(a["state_keys"], a["n_rows"])
    engine.rules = DS.from_keys(a["rule_keys"], a["rule_n_rows"])
    size = engine.ds.capacity
    for name, fill in (("q", 0), ("qp", 0), ("qm", 0), ("n", 0), ("cost", 0), ("v", 0),
                       ("vp", 0), ("blk", -1)):  # fmt: skip
        setattr(engine, name, grown(a[name].copy(), 0, size, fill))
    bsize = max(2 * size, _capacity(blocks))
    engine.succ = grown(a["succ"].copy(), 0, bsize, -1)
    engine.cnt = grown(a["cnt"].copy(), 0, bsize, 0)
    engine.nxt = grown(a["nxt"].copy(), 0, bsize, -1)
    engine.n_blocks = a["n_blocks"].copy()
    engine.rule = grown(a["rule"].copy(), 0, engine.rules.capacity, 0)
    return engine


__all__ = ["CheckpointError", "engine_arrays", "engine_from_arrays", "engine_spec"]
