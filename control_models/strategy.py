"""Strategy tables over full states: every state a strategy can meet, and its action."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sbc.errors import ControlModelError
from sbc.mdp import State, StateSpace, state_space, strategy_table
from sbc.product import Product

#: Largest strategy table a control-model file holds (about 50 bytes of JSON a state).
MAX_STRATEGY_STATES = 2_000_000


def table_from_actions(
    space: StateSpace, actions: np.ndarray, where: str = "strategy"
) -> dict[State, int]:
    """The table of a strategy given as an action per dense state.

    Raises:
        ControlModelError: if the strategy picks a forbidden action in, or lacks, a
            state it can reach, or would need more than ``MAX_STRATEGY_STATES`` entries.
    """
    table = strategy_table(space, actions, where)
    if len(table) > MAX_STRATEGY_STATES:
        raise ControlModelError(
            f"{where} would meet {len(table):,} states (c = {space.tls}, "
            f"{space.n_parts} parts), more than a control-model file holds "
            f"({MAX_STRATEGY_STATES:,}); use fewer TLs or parts"
        )
    return table


def table_from_policy(
    product: Product, tls: int, policy: Callable[[State], int], where: str = "strategy"
) -> dict[State, int]:
    """The table of a strategy given as a function of the state vector (it is asked
    once for every non-target state of the dense state space)."""
    space = state_space(product, tls)
    actions = np.zeros(space.size, dtype=np.int64)
    full = len(space.masks) - 1
    states = space.states(np.arange(full * space.belts))  # every non-target state
    actions[: len(states)] = [int(policy(s)) for s in states]
    return table_from_actions(space, actions, where)
