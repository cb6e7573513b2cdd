"""Detours by OMPL: RRT-Connect and OMPL's path simplification on our collision world.

OMPL (the ``ompl`` wheel) plans in the arm's joint space (a ``RealVectorStateSpace``
bounded by the joint limits, within :data:`BOX_RAD` of the start and the goal). Its state
validity checker is :func:`process_models.collision.check_configuration` and its motion
validator :func:`process_models.collision.check_line`, both on the query's collision
world, so every edge OMPL accepts is checked at the resolution of
:mod:`process_models.collision` (the clearance holds between samples) and the path it
returns needs no further repair.

Determinism. Nothing depends on the clock: the search stops after ``iterations``
evaluations of its termination condition (one per RRT-Connect iteration), and OMPL's
random numbers are reseeded with the query's seed before the space, the planner and the
simplifier are made (``ompl.util.RNG.setSeed`` reseeds the generator that seeds every RNG
made after it; OMPL logs an error that sampling "already started", which is why its log
is switched off). The same query therefore gives the same path in every process, on
every machine and under any load.

Simplification: OMPL's ``reduceVertices``, ``ropeShortcutPath``, ``partialShortcutPath``
and ``collapseCloseVertices``, repeated :data:`SIMPLIFY_ROUNDS` times, then a greedy pass that
joins each waypoint to the farthest one it sees (every waypoint is a stop at rest, so
fewer is faster). No B-spline smoothing: it would add waypoints.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

#: Search box around start and goal [rad per joint] (within the joint limits).
BOX_RAD = 1.5
#: RRT-Connect's extension range [rad, OMPL's L2 metric].
RANGE_RAD = 0.5
#: Rounds of OMPL's simplifier (each: reduce vertices, rope and partial shortcuts, collapse).
SIMPLIFY_ROUNDS = 3

ou.setLogLevel(ou.LOG_NONE)

Free = Callable[[np.ndarray, np.ndarray], bool]
Valid = Callable[[np.ndarray], bool]


def query_seed(start: np.ndarray, goal: np.ndarray, extra: int = 0) -> int:
    """The planner's seed for a query: CRC-32 of the start and goal bytes (float64) and
    ``extra`` (e.g. the held part), in 1 .. 2**31 - 1 (OMPL needs a positive seed)."""
    crc = zlib.crc32(np.ascontiguousarray(start, dtype=float).tobytes())
    crc = zlib.crc32(np.ascontiguousarray(goal, dtype=float).tobytes(), crc)
    crc = zlib.crc32(int(extra).to_bytes(8, "little", signed=True), crc)
    return crc % (2**31 - 2) + 1


class _Motion(ob.MotionValidator):
    """OMPL motion validator calling our line check."""

    def __init__(self, si: ob.SpaceInformation, free: Free, dof: int) -> None:
        super().__init__(si)
        self._free = free
        self._dof = dof

    def checkMotion(self, s1, s2, *rest) -> bool:  # noqa: N802 (OMPL's name)
        return self._free(_array(s1, self._dof), _array(s2, self._dof))


def _array(state, dof: int) -> np.ndarray:
    return np.array([state[i] for i in range(dof)], dtype=float)


def plan_rrt_connect(
    start: np.ndarray,
    goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    valid: Valid,
    free: Free,
    seed: int,
    iterations: int,
) -> list[np.ndarray] | None:
    """A collision-free path from ``start`` to ``goal`` by RRT-Connect and simplification.

    Args:
        start: Start configuration (valid).
        goal: Goal configuration (valid).
        lower: Joint lower limits.
        upper: Joint upper limits.
        valid: Whether a configuration is free.
        free: Whether the straight joint-space line between two configurations is free.
        seed: OMPL's seed (see :func:`query_seed`), > 0.
        iterations: RRT-Connect iterations before the search gives up.

    Returns:
        The waypoints after ``start`` (``goal`` last), or None if none was found.
    """
    start = np.asarray(start, float)
    goal = np.asarray(goal, float)
    problem = rrt_connect_problem(start, goal, lower, upper, valid, free, seed)
    # Made before the search, as it always was: OMPL seeds each RNG from the seed
    # generator in order of creation, so the order is part of the path.
    simplifier = og.PathSimplifier(problem.si)
    if not problem.solve(iterations):
        return None
    dof = len(start)
    path = problem.pdef.getSolutionPath()
    for _ in range(SIMPLIFY_ROUNDS):
        simplifier.reduceVertices(path)
        simplifier.ropeShortcutPath(path)
        simplifier.partialShortcutPath(path)
        simplifier.collapseCloseVertices(path)
    points = [_array(path.getState(i), dof) for i in range(path.getStateCount())]
    points[0], points[-1] = start, goal
    return greedy_shortcut(points, free)[1:]


def rrt_connect_problem(
    start: np.ndarray,
    goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    valid: Valid,
    free: Free,
    seed: int,
) -> Problem:
    """OMPL's RRT-Connect set up for one query (arguments as :func:`plan_rrt_connect`):
    the joint space within :data:`BOX_RAD` of start and goal, our checks as its state
    and motion validators, OMPL's generator reseeded with ``seed`` first."""
    dof = len(start)
    ou.RNG.setSeed(int(seed))
    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    lo = np.maximum(lower, np.minimum(start, goal) - BOX_RAD)
    hi = np.minimum(upper, np.maximum(start, goal) + BOX_RAD)
    for j in range(dof):
        bounds.setLow(j, float(lo[j]))
        bounds.setHigh(j, float(hi[j]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: valid(_array(s, dof)))
    motion = _Motion(si, free, dof)
    si.setMotionValidator(motion)
    si.setup()
    a, b = space.allocState(), space.allocState()
    for j in range(dof):
        a[j], b[j] = float(start[j]), float(goal[j])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(a, b)
    planner = og.RRTConnect(si)
    planner.setRange(RANGE_RAD)
    planner.setProblemDefinition(pdef)
    planner.setup()
    return Problem(si, pdef, planner, motion)


class Problem(NamedTuple):
    """One query set up for RRT-Connect (:func:`rrt_connect_problem`)."""

    si: ob.SpaceInformation
    pdef: ob.ProblemDefinition
    planner: og.RRTConnect
    #: Held here: OMPL keeps only a C++ reference to the Python validator.
    motion: ob.MotionValidator

    def solve(self, iterations: int) -> bool:
        """Search for at most ``iterations`` iterations (never a time); whether an exact
        solution was found (``pdef.getSolutionPath()``)."""
        count = [0]

        def stop() -> bool:
            count[0] += 1
            return count[0] > iterations

        self.planner.solve(ob.PlannerTerminationCondition(stop))
        return bool(self.pdef.hasExactSolution())


def greedy_shortcut(path: list[np.ndarray], free: Free) -> list[np.ndarray]:
    """Each waypoint joined to the farthest later one it sees by a free line."""
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not free(path[i], path[j]):
            j -= 1
        out.append(path[j])
        i = j
    return out
