"""Evaluate strategy tables (control models) with the compiled kernel."""

from __future__ import annotations

import numpy as np

from learning import kernel as K
from learning.model import DEFAULT_MAX_CYCLES
from learning.qtable import QTables
from learning.seeding import EVAL, kernel_rng
from learning.trainer import Evaluation
from sbc.product import Product


def state_key(state: tuple[int, ...], n_parts: int) -> int:
    """Integer key of a full state vector (the kernel's encoding)."""
    bits = int(n_parts).bit_length()
    key = 0
    for p in range(n_parts):
        if state[p]:
            key |= 1 << p
    shift = n_parts
    for part in state[n_parts:]:
        key |= int(part) << shift
        shift += bits
    return key


def decode_keys(keys: np.ndarray, n_parts: int, tls: int) -> list[tuple[int, ...]]:
    """State vectors of an array of state keys (inverse of :func:`state_key`)."""
    bits = int(n_parts).bit_length()
    keys = np.asarray(keys, dtype=np.int64)
    cols = [np.where((keys >> p) & 1, p + 1, 0) for p in range(n_parts)]
    cols += [(keys >> (n_parts + k * bits)) & ((1 << bits) - 1) for k in range(tls)]
    if not len(keys):
        return []
    return list(map(tuple, np.stack(cols, axis=1).tolist()))


def table_arrays(strategy: dict[tuple[int, ...], int], n_parts: int) -> QTables:
    """A strategy table as kernel hash tables; the action sits in Q column 0."""
    cap = 1
    while cap < max(1, len(strategy)):
        cap *= 2
    tables = QTables(1, 1, row_capacity=cap)
    for state, action in strategy.items():
        key = np.int64(state_key(state, n_parts))
        row = K.get_row(tables.keys, tables.rows, tables.n_rows, 0, key, tables.shift)
        tables.q[0, row, 0] = action
    return tables


def evaluate_strategy(
    product: Product,
    tls: int,
    strategy: dict[tuple[int, ...], int],
    episodes: int,
    seed: int,
    max_cycles: int = DEFAULT_MAX_CYCLES,
) -> Evaluation:
    """Run a strategy table for ``episodes`` episodes seeded from ``seed``."""
    n = product.n_parts
    t = table_arrays(strategy, n)
    stats = K.evaluate(
        K.MODE_TABLE, kernel_rng(seed, EVAL), np.array(product.prerequisite_masks, dtype=np.int64),
        n, tls, int(n).bit_length(), t.shift, t.keys, t.rows, t.q, False, episodes, max_cycles,
    )  # fmt: skip
    return Evaluation.from_stats(stats)
