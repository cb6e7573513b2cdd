"""Detours around obstacles: where they are planned (the envelope) and which one is taken.

A transit move whose straight joint-space line collides in the cell's current scene is
replaced by a detour (:meth:`DetourPlanner.plan`):

- **In the envelope, not in the current scene.** The detour of a move is planned in the
  most crowded cell the move can meet (:meth:`DetourPlanner.envelope`): every part on
  every TL at once, and at the station every part that may be mounted when the robot is
  there (above the station of part ``p``: every part that does not need ``p``, plus ``p``
  itself once it is placed; elsewhere: the whole module). A detour free there is free in
  every cell the move meets, so it depends on the move alone (its start, goal and held
  part), never on what the belt happened to carry: ``sbc layout check`` plans exactly the
  detours a run can need. If none is found there (or the current scene is not inside the
  envelope, e.g. a hand-written task sequence), the detour is planned in the current scene.
- **The best of two candidates.** Via home (one taught intermediate point), when both its
  lines are free, and OMPL's RRT-Connect with simplification
  (:mod:`process_models.ompl_planner`); the one the robot runs in less time (ruckig,
  at rest at each waypoint) is taken, so a detour goes via home only when that is best.
- **Deterministic.** OMPL is seeded from the query (:func:`~process_models.ompl_planner.query_seed`
  of start, goal and held part) and stops after ``motion.planning_iterations``
  iterations, so a plan never depends on the clock, the load or the backend.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from process_models.collision import (
    CollisionWorld,
    Scene,
    check_configuration,
    check_line,
    create_data,
    query,
)
from process_models.motion import PathChecker
from process_models.ompl_planner import plan_rrt_connect, query_seed

Lines = list[np.ndarray]
Duration = Callable[[np.ndarray, np.ndarray], float]


class DetourPlanner:
    """Plans and caches detours for one planning context.

    Args:
        world: The collision world.
        checker: The context's cached line checks (the final check of every detour).
        home: The home configuration (the via-point candidate).
        endpoints: Named taught points, ``(name, q)``: ``"home"``, ``("tl", k)`` for above
            TL k, ``("station", p)`` for above the station of part p.
        may_mount: Per part ``p``, the parts that may be mounted while ``p`` is not.
        parts: Number of parts.
        tls: Number of TLs.
        lower: Joint lower limits.
        upper: Joint upper limits.
        iterations: RRT-Connect iterations per search.
        duration: Robot time of one line, at rest at both ends.
    """

    def __init__(
        self,
        world: CollisionWorld,
        checker: PathChecker,
        home: np.ndarray,
        endpoints: Callable[[], Sequence[tuple[object, np.ndarray]]],
        may_mount: dict[int, frozenset[int]],
        parts: int,
        tls: int,
        lower: np.ndarray,
        upper: np.ndarray,
        iterations: int,
        duration: Duration,
    ) -> None:
        self.world = world
        self.checker = checker
        self.home = np.asarray(home, float)
        self._endpoints = endpoints
        self.may_mount = may_mount
        self.parts = parts
        self.tls = tls
        self.lower = np.asarray(lower, float)
        self.upper = np.asarray(upper, float)
        self.iterations = iterations
        self.duration = duration
        self.data = create_data(world)  # the planner's own workspace
        self._cache: dict[tuple, Lines | None] = {}
        self.searches = 0  # OMPL searches run, for benchmarks

    def endpoint(self, q: np.ndarray) -> object:
        """The taught point ``q`` is (``"home"``, ``("tl", k)``, ``("station", p)``), or
        None."""
        for name, p in self._endpoints():
            if np.array_equal(p, q):
                return name
        return None

    def envelope(self, start: np.ndarray, goal: np.ndarray, scene: Scene) -> Scene:
        """The most crowded cell the move ``start -> goal`` holding ``scene.held`` can meet
        (module docstring), widened by ``scene`` where it is not inside."""
        mounted = frozenset(range(1, self.parts + 1))
        for end in (self.endpoint(start), self.endpoint(goal)):
            if isinstance(end, tuple) and end[0] == "station":
                p = int(end[1])
                near = self.may_mount.get(p, frozenset()) | (
                    frozenset() if scene.held == p else {p}
                )
                mounted &= near
        crowd = frozenset(
            ("tl", k, p) for k in range(1, self.tls + 1) for p in range(1, self.parts + 1)
        )
        belt = (0,) * self.tls  # every TL slot is in the crowd
        return Scene(belt, mounted | scene.mounted, scene.held, crowd | scene.crowd)

    def plan(self, start: np.ndarray, goal: np.ndarray, scene: Scene) -> Lines | None:
        """A detour from ``start`` to ``goal`` free in ``scene`` (the waypoints after
        ``start``, ``goal`` last), or None if none is found within the budget."""
        env = self.envelope(start, goal, scene)
        for where in (env, scene) if env != scene else (scene,):
            key = (start.tobytes(), goal.tobytes(), where)
            if key not in self._cache:
                self._cache[key] = self._search(start, goal, where)
            found = self._cache[key]
            if found is not None and self.free(start, found, scene):
                return found
        return None

    def free(self, start: np.ndarray, lines: Lines, scene: Scene) -> bool:
        """Whether every line of ``start`` then ``lines`` is free in ``scene``."""
        a = start
        for b in lines:
            if self.checker.line(a, b, scene) is not None:
                return False
            a = b
        return True

    def _search(self, start: np.ndarray, goal: np.ndarray, scene: Scene) -> Lines | None:
        world, data = self.world, self.data
        q = query(world, scene)

        def valid(x: np.ndarray) -> bool:
            return check_configuration(world, data, x, q) is None

        def free(a: np.ndarray, b: np.ndarray) -> bool:
            return check_line(world, data, a, b, q) is None

        if not (valid(start) and valid(goal)):
            return None
        candidates: list[Lines] = []
        if free(start, self.home) and free(self.home, goal):
            candidates.append([self.home, np.asarray(goal, float)])
        self.searches += 1
        found = plan_rrt_connect(
            start,
            goal,
            self.lower,
            self.upper,
            valid,
            free,
            query_seed(start, goal, scene.held),
            self.iterations,
        )
        if found is not None:
            candidates.append(found)
        if not candidates:
            return None
        return min(candidates, key=lambda lines: self.time(start, lines))

    def time(self, start: np.ndarray, lines: Lines) -> float:
        """Robot time [s] of ``start`` then ``lines``, at rest at every waypoint."""
        total, a = 0.0, start
        for b in lines:
            total += self.duration(a, b)
            a = b
        return total
