"""Evaluate strategy tables (control models): exactly, or on sampled episodes."""

from __future__ import annotations

import numpy as np

from learning import kernel as K
from learning.exact import ExactEvaluation, evaluate_actions
from learning.model import DEFAULT_MAX_CYCLES
from learning.qtable import QTables
from learning.seeding import EVAL, kernel_rng
from learning.time_exact import TimedEvaluation, evaluate_timed
from learning.trainer import Evaluation
from sbc.kernel.mdp import State, dense_actions, state_space
from sbc.kernel.product import Product
from sbc.kernel.timing import CellTiming


def state_key(state: State, n_parts: int) -> int:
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


def table_arrays(strategy: dict[State, int], n_parts: int) -> QTables:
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
    strategy: dict[State, int],
    episodes: int,
    seed: int,
    max_cycles: int = DEFAULT_MAX_CYCLES,
) -> Evaluation:
    """Run a strategy table for ``episodes`` episodes seeded from ``seed`` (sampled)."""
    n = product.n_parts
    pol = table_arrays(strategy, n).policy(K.MODE_TABLE)
    prereq = np.array(product.prerequisite_masks, dtype=np.int64)
    stats = K.evaluate(
        pol, kernel_rng(seed, EVAL), prereq, n, tls, int(n).bit_length(), episodes, max_cycles
    )
    return Evaluation.from_stats(stats)


def evaluate_strategy_exact(
    product: Product,
    tls: int,
    strategy: dict[State, int],
    max_cycles: int = DEFAULT_MAX_CYCLES,
) -> ExactEvaluation:
    """Exact figures of a strategy table (a control model's): no sampling."""
    space = state_space(product, tls)
    return evaluate_actions(space, dense_actions(space, strategy), max_cycles)


def evaluate_strategy_timed(
    product: Product,
    tls: int,
    strategy: dict[State, int],
    timing: CellTiming,
    max_cycles: int = DEFAULT_MAX_CYCLES,
) -> TimedEvaluation:
    """Exact seconds per module of a strategy table on the time-aware model."""
    space = state_space(product, tls)
    return evaluate_timed(space, dense_actions(space, strategy), timing, max_cycles)
