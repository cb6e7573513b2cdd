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

Restarts. One RRT-Connect draw may go a long way round (through the window or round the
wall: which side it finds first is chance), and shortcuts cannot change the side. So
:func:`rrt_connect_candidates` runs up to :data:`RESTARTS` searches, restart ``k`` seeded
with :func:`restart_seed` of the query's seed (restart 0 with the seed itself), all within
one budget of ``iterations`` (each restart gets what the ones before it left); once a path
is found, the further restarts share at most :data:`RESTART_ITERATIONS` iterations (a
hard query does not pay its search many times over). It hands back each found path after
the cheap greedy pass; the caller picks one and
:func:`simplify` polishes only that one (the costly part: most of a detour's line checks).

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
#: RRT-Connect searches per query (seeds by :func:`restart_seed`), within one budget.
RESTARTS = 6
#: Iterations the restarts after the first path share (at most).
RESTART_ITERATIONS = 100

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


def restart_seed(seed: int, k: int) -> int:
    """The seed of restart ``k`` of a query seeded ``seed``: ``seed`` itself for ``k = 0``,
    else a CRC-32 of both, in 1 .. 2**31 - 1."""
    if k == 0:
        return int(seed)
    crc = zlib.crc32(int(seed).to_bytes(8, "little", signed=True))
    crc = zlib.crc32(int(k).to_bytes(8, "little", signed=True), crc)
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


class Candidate(NamedTuple):
    """One RRT-Connect path of :func:`rrt_connect_candidates`."""

    #: ``start``, the waypoints after the greedy pass, ``goal``.
    points: list[np.ndarray]
    #: The search it came from (its solution path is what :func:`simplify` polishes).
    problem: Problem
    #: The simplifier made for that search (before it, so the order of OMPL's RNGs holds).
    simplifier: og.PathSimplifier


def rrt_connect_candidates(
    start: np.ndarray,
    goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    valid: Valid,
    free: Free,
    seed: int,
    iterations: int,
    restarts: int = RESTARTS,
    more_iterations: int = RESTART_ITERATIONS,
) -> list[Candidate]:
    """Collision-free paths from ``start`` to ``goal``, one per successful restart.

    Args:
        start: Start configuration (valid).
        goal: Goal configuration (valid).
        lower: Joint lower limits.
        upper: Joint upper limits.
        valid: Whether a configuration is free.
        free: Whether the straight joint-space line between two configurations is free.
        seed: The query's seed (see :func:`query_seed`), > 0.
        iterations: RRT-Connect iterations of all restarts together.
        restarts: At most this many searches.
        more_iterations: At most this many iterations for the searches after the first
            path was found (together).

    Returns:
        The paths found, in restart order (empty if none was found in the budget).
    """
    start = np.asarray(start, float)
    goal = np.asarray(goal, float)
    dof = len(start)
    out: list[Candidate] = []
    left = int(iterations)
    extra: int | None = None  # what the restarts after the first path may still use
    for k in range(restarts):
        budget = left if extra is None else min(left, extra)
        if budget <= 0:
            break
        problem = rrt_connect_problem(start, goal, lower, upper, valid, free, restart_seed(seed, k))
        # Made before the search, as it always was: OMPL seeds each RNG from the seed
        # generator in order of creation, so the order is part of the path.
        simplifier = og.PathSimplifier(problem.si)
        found, used = problem.search(budget)
        left -= used
        if extra is not None:
            extra -= used
        if not found:
            continue
        if extra is None:
            extra = int(more_iterations)
        path = problem.pdef.getSolutionPath()
        points = [_array(path.getState(i), dof) for i in range(path.getStateCount())]
        points[0], points[-1] = start, goal
        out.append(Candidate(greedy_shortcut(points, free), problem, simplifier))
    return out


def simplify(candidate: Candidate, free: Free) -> list[np.ndarray]:
    """``candidate``'s search path after OMPL's simplification and the greedy pass:
    ``start``, the waypoints, ``goal``."""
    path = candidate.problem.pdef.getSolutionPath()
    for _ in range(SIMPLIFY_ROUNDS):
        candidate.simplifier.reduceVertices(path)
        candidate.simplifier.ropeShortcutPath(path)
        candidate.simplifier.partialShortcutPath(path)
        candidate.simplifier.collapseCloseVertices(path)
    dof = len(candidate.points[0])
    points = [_array(path.getState(i), dof) for i in range(path.getStateCount())]
    points[0], points[-1] = candidate.points[0], candidate.points[-1]
    return greedy_shortcut(points, free)


def rrt_connect_problem(
    start: np.ndarray,
    goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    valid: Valid,
    free: Free,
    seed: int,
) -> Problem:
    """OMPL's RRT-Connect set up for one query (arguments as :func:`rrt_connect_candidates`):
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
        return self.search(iterations)[0]

    def search(self, iterations: int) -> tuple[bool, int]:
        """:meth:`solve`, and how many iterations it used."""
        count = [0]

        def stop() -> bool:
            count[0] += 1
            return count[0] > iterations

        self.planner.solve(ob.PlannerTerminationCondition(stop))
        return bool(self.pdef.hasExactSolution()), min(count[0], iterations)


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
