"""Strategy tables over full states, and the set of states a strategy can meet."""

from __future__ import annotations

from collections.abc import Callable
from itertools import product as cartesian

from learning.model import CellModel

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
