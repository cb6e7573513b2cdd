"""Strategy tables over full states: every state a strategy can meet, and its action."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sbc.kernel.errors import ControlModelError
from sbc.kernel.mdp import (
    FORBIDDEN,
    MISSING,
    TARGET,
    CellModel,
    State,
    StateSpace,
    state_space,
    strategy_table,
)
from sbc.kernel.product import Product
from sbc.kernel.smdp import reachable_timed, timed_transitions
from sbc.kernel.timing import CellTiming

#: Largest strategy table a control-model file holds (about 50 bytes of JSON a state).
MAX_STRATEGY_STATES = 2_000_000


def table_from_actions(
    space: StateSpace,
    actions: np.ndarray,
    where: str = "strategy",
    timing: CellTiming | None = None,
) -> dict[State, int]:
    """The table of a strategy given as an action per dense state: every state it can
    meet on the paper's model and, with a ``timing``, also on that time-aware model
    (on a continuous belt a step may move the belt by several TLs, so other states
    follow).

    Raises:
        ControlModelError: if the strategy picks a forbidden action in, or lacks, a
            state it can reach, or would need more than ``MAX_STRATEGY_STATES`` entries.
    """
    table = strategy_table(space, actions, where)
    if timing is not None:
        table.update(_timed_table(space, actions, where, timing))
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


def _timed_table(
    space: StateSpace, actions: np.ndarray, where: str, timing: CellTiming
) -> dict[State, int]:
    """``{state: action}`` over the states reachable on the time-aware model."""
    act = np.asarray(actions, dtype=np.int64).ravel()
    tt = timed_transitions(space, act, timing)
    seen = reachable_timed(space, tt)
    for bad in (FORBIDDEN, MISSING):
        hit = np.flatnonzero(seen & (tt.kind == bad))
        if hit.size:
            state = space.states(hit[:1])[0]
            if bad == MISSING:
                raise ControlModelError(
                    f"{where} misses state {list(state)}, which the strategy can reach"
                )
            reason = CellModel(space.product, space.tls).forbidden_reason(state, int(act[hit[0]]))
            raise ControlModelError(
                f"{where} picks forbidden action {int(act[hit[0]])} in reachable state "
                f"{list(state)}: {reason}"
            )
    keep = np.flatnonzero(seen & (tt.kind != TARGET))
    return dict(zip(space.states(keep), act[keep].tolist(), strict=True))
