"""Detours: as short as plain OMPL on the window (the restarts find it), reused from the
canonical move without a search, and independent of what was planned before."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ompl import geometric as og

from process_models import ProcessModel
from process_models.collision import Scene, check_configuration, line_free, query
from process_models.ompl_planner import query_seed, rrt_connect_problem

EXAMPLES = Path(__file__).parents[2] / "examples" / "obstacles"


def _model(product, name: str) -> ProcessModel:
    return ProcessModel.create(product, 3, "panda", EXAMPLES / f"{name}.toml")


def _move(pm: ProcessModel, a: object, b: object, held: int = 0):
    named = dict(pm.context.endpoints())
    start, goal = np.asarray(named[a]), np.asarray(named[b])
    env = pm.context.detours.envelope(start, goal, Scene((0,) * pm.tls, frozenset(), held))
    return start, goal, env


def _plain_ompl(pm: ProcessModel, start, goal, scene) -> list[np.ndarray]:
    """OMPL's RRT-Connect and simplifyMax, one draw seeded by the query: the reference."""
    d = pm.context.detours
    q = query(d.world, scene)
    problem = rrt_connect_problem(
        start,
        goal,
        d.lower,
        d.upper,
        lambda x: check_configuration(d.world, d.data, x, q) is None,
        lambda a, b: line_free(d.world, d.data, a, b, q),
        query_seed(start, goal, scene.held),
    )
    assert problem.solve(pm.layout.planning_iterations)
    path = problem.pdef.getSolutionPath()
    og.PathSimplifier(problem.si).simplifyMax(path)
    return [
        np.array([path.getState(i)[j] for j in range(7)]) for i in range(1, path.getStateCount())
    ]


@pytest.mark.slow
def test_the_window_detour_is_as_short_as_plain_ompl(product):
    """One RRT-Connect draw went round the wall (1.33 m of TCP path against OMPL's 0.65 m);
    the restarts find the window."""
    pm = _model(product, "window")
    start, goal, env = _move(pm, "home", ("tl", 1))
    d = pm.context.detours
    assert pm.context.checker.line(start, goal, env) is not None  # the wall is in the way
    ours = d.plan(start, goal, env)
    reference = _plain_ompl(pm, start, goal, env)
    assert ours is not None and d.free(start, ours, env)
    assert d.tcp_length(start, ours) <= 1.15 * d.tcp_length(start, reference)
    # The same query in a fresh process model gives the same path.
    again = _model(product, "window").context.detours.plan(start, goal, env)
    assert again is not None
    assert [w.tobytes() for w in again] == [w.tobytes() for w in ours]


def test_a_move_reuses_its_canonical_detour_whatever_was_planned_before(product):
    """Above TL 1 to above the station of part 2, holding it: the canonical move (part 1's
    station point, nothing held) is searched once, the move itself is not; planning
    another move first changes nothing."""
    pm = _model(product, "wall")
    d = pm.context.detours
    start, goal, env = _move(pm, ("tl", 1), ("station", 2), held=2)
    assert pm.context.checker.line(start, goal, env) is not None  # the wall is in the way
    lines = d.plan(start, goal, env)
    assert lines is not None and d.free(start, lines, env)
    assert (d.searches, d.reused) == (1, 1)  # the canonical move's search only
    # Another process model plans a different move first.
    other = _model(product, "wall")
    first = _move(other, ("tl", 1), ("station", 3), held=3)
    assert other.context.detours.plan(*first) is not None
    again = other.context.detours.plan(start, goal, env)
    assert again is not None
    assert [w.tobytes() for w in again] == [w.tobytes() for w in lines]
