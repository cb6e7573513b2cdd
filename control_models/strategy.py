"""Strategy tables over full states, and the set of states a strategy can meet."""

from __future__ import annotations

from collections.abc import Callable
from itertools import product as cartesian

from learning.model import CellModel
from sbc.errors import ControlModelError

#: Largest strategy table a control-model file holds (about 50 bytes of JSON a state).
MAX_STRATEGY_STATES = 2_000_000

State = tuple[int, ...]


def start_states(model: CellModel) -> list[State]:
    """Every episode start: empty assembly, any belt allocation."""
    m = model.n_parts + 1
    return [model.make_state(0, belt) for belt in cartesian(range(m), repeat=model.tls)]


def successors(model: CellModel, state: State, action: int) -> list[State]:
    """Every next state of a permitted ``action`` (one per possible new part)."""
    return [model.step(state, action, new).state for new in range(model.n_parts + 1)]


def closure(
    model: CellModel, policy: Callable[[State], int], on_forbidden: Callable[[State, int], None]
) -> dict[State, int]:
    """Every non-target state reachable from any start state while following ``policy``.

    Args:
        model: The environment model.
        policy: The strategy's action in a state.
        on_forbidden: Called (and expected to raise) when the policy picks a forbidden
            action; the state is then not expanded.

    Returns:
        ``{state: action}`` for every state the strategy can meet.
    """
    table: dict[State, int] = {}
    frontier = [s for s in start_states(model)]
    seen = set(frontier)
    while frontier:
        nxt: list[State] = []
        for s in frontier:
            if model.is_target(s):
                continue
            a = policy(s)
            if model.forbidden_reason(s, a) is not None:
                on_forbidden(s, a)
                continue
            table[s] = a
            for s2 in successors(model, s, a):
                if s2 not in seen:
                    seen.add(s2)
                    nxt.append(s2)
        frontier = nxt
    return table


def fast_closure(
    model: CellModel, mode: int, tables: object, shared: bool = False, where: str = "strategy"
) -> dict[State, int]:
    """:func:`closure` in the compiled kernel, for a learner's Q-matrices or a table.

    Args:
        model: The environment model.
        mode: ``learning.kernel.MODE_SINGLE``, ``MODE_MULTI`` or ``MODE_TABLE``.
        tables: The :class:`learning.qtable.QTables` the mode reads.
        shared: Multi-agent tables are one shared Q-matrix.
        where: How errors name the strategy (e.g. the file's field).

    Raises:
        ControlModelError: if the strategy picks a forbidden action where it can reach,
            a table misses a reachable state, or the table would exceed
            ``MAX_STRATEGY_STATES``.
    """
    import numpy as np

    from learning import kernel as K
    from learning.counting import count_states
    from learning.evaluation import decode_keys

    n, c = model.n_parts, model.tls
    bound = count_states(model.product, c)
    capacity = min(bound, MAX_STRATEGY_STATES + 1)
    prereq = np.array(model.product.prerequisite_masks, dtype=np.int64)
    t = tables
    keys, actions, count, status, bad, bad_action = K.closure(
        mode, prereq, n, c, int(n).bit_length(), t.shift, t.keys, t.rows, t.q, shared, capacity
    )
    if status == 1:
        state = decode_keys(np.array([bad]), n, c)[0]
        raise ControlModelError(
            f"{where} picks forbidden action {bad_action} in reachable state {list(state)}: "
            f"{model.forbidden_reason(state, int(bad_action))}"
        )
    if status == 2:
        state = decode_keys(np.array([bad]), n, c)[0]
        raise ControlModelError(f"{where} misses state {list(state)}, which the strategy can reach")
    if status == 3 or count > MAX_STRATEGY_STATES:
        raise ControlModelError(
            f"{where} would meet more than {MAX_STRATEGY_STATES:,} states (c = {c}, "
            f"{n} parts), too many for a control-model file; use fewer TLs or parts"
        )
    return dict(zip(decode_keys(keys[:count], n, c), actions[:count].tolist(), strict=True))
