"""Reference implementations the tests check the fast code against (slow, obvious)."""

from __future__ import annotations

from collections.abc import Callable
from itertools import product as cartesian

from sbc.kernel.mdp import CellModel, State


def bfs_closure(model: CellModel, policy: Callable[[State], int]) -> dict[State, int]:
    """Every non-target state reachable from any start state under ``policy`` (BFS over
    :meth:`CellModel.successors`); a forbidden action raises AssertionError."""
    m = model.n_parts + 1
    frontier = [model.make_state(0, belt) for belt in cartesian(range(m), repeat=model.tls)]
    seen = set(frontier)
    table: dict[State, int] = {}
    while frontier:
        nxt: list[State] = []
        for s in frontier:
            if model.is_target(s):
                continue
            a = policy(s)
            assert model.forbidden_reason(s, a) is None, f"forbidden action {a} in {s}"
            table[s] = a
            for s2 in model.successors(s, a):
                if s2 not in seen:
                    seen.add(s2)
                    nxt.append(s2)
        frontier = nxt
    return table
