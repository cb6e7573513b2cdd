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
- **The best of several candidates.** Via home (one taught intermediate point), when both
  its lines are free, and up to :data:`~process_models.ompl_planner.RESTARTS` RRT-Connect
  paths (:mod:`process_models.ompl_planner`, one budget for all). Of these, the *short*
  ones are those whose TCP path is at most :data:`NEAR_SHORTEST` longer than the shortest;
  of those the one the robot runs in least time (ruckig, at rest at each waypoint) is
  taken (:func:`pick`). An RRT-Connect path is then simplified by OMPL, and the simplified
  path replaces it if it is picked over it by the same rule. So a detour is about as short
  as the shortest found (what the TCP sweeps), and goes via home only when that is best.
- **Canonical moves first.** The moves between the same TL and the station differ by a
  few centimetres at the station and by the part held; searching each afresh costs most
  of a run's planning. A move's *canonical* move (:meth:`DetourPlanner.canonical`) has
  the same ends with the station's end taken as part :data:`CANONICAL_PART`'s, holds
  nothing, and is planned in its own envelope. If the canonical detour's waypoints,
  joined to the move's own start and goal, are free in the move's envelope (held part
  included), they are the move's RRT candidate (greedily shortcut) and no search runs;
  else the move is searched as above. The canonical move depends on the move alone,
  never on which moves a run planned before, so the result does not either.
- **Deterministic.** OMPL is seeded from the query (:func:`~process_models.ompl_planner.query_seed`
  of start, goal and held part) and stops after ``motion.planning_iterations``
  iterations, so a plan never depends on the clock, the load or the backend.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from process_models.collision import (
    CollisionWorld,
    Scene,
    check_configuration,
    create_data,
    line_free,
    query,
)
from process_models.motion import PathChecker
from process_models.ompl_planner import (
    greedy_shortcut,
    query_seed,
    rrt_connect_candidates,
    simplify,
)

Lines = list[np.ndarray]
Duration = Callable[[np.ndarray, np.ndarray], float]
Position = Callable[[np.ndarray], np.ndarray]

#: A candidate counts as short if its TCP path is at most this fraction longer than the
#: shortest candidate's; the fastest short one is taken.
NEAR_SHORTEST = 0.10
#: TCP points per line for the TCP path length (chords of the joint-space line's image).
TCP_SAMPLES = 16
#: The part whose station endpoint stands for every part's in a canonical move.
CANONICAL_PART = 1
#: The TL whose taught point stands for every TL's in a canonical move.
CANONICAL_TL = 1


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
        tcp: The TCP position [m] at a configuration (for the TCP path length).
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
        tcp: Position,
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
        self.tcp = tcp
        self.data = create_data(world)  # the planner's own workspace
        self._cache: dict[tuple, Lines | None] = {}
        self.searches = 0  # detour searches run, for benchmarks
        self.line_checks = 0  # line checks those searches made, for benchmarks
        self.reused = 0  # detours made from a canonical move's, for benchmarks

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
            return check_configuration(world, data, x, q, name=False) is None

        def free(a: np.ndarray, b: np.ndarray) -> bool:
            self.line_checks += 1
            return line_free(world, data, a, b, q)

        if not (valid(start) and valid(goal)):
            return None
        candidates: list[Lines] = []
        if free(start, self.home) and free(self.home, goal):
            candidates.append([self.home, np.asarray(goal, float)])
        reused = self._reuse(start, goal, scene.held, free)
        if reused is not None:
            candidates.append(reused)
            return candidates[self.pick(start, candidates)]
        self.searches += 1
        found = rrt_connect_candidates(
            start,
            goal,
            self.lower,
            self.upper,
            valid,
            free,
            query_seed(start, goal, scene.held),
            self.iterations,
        )
        if not found and not candidates:
            return None
        searched = [c.points[1:] for c in found]
        best = self.pick(start, [*candidates, *searched])
        if best >= len(candidates):  # an RRT-Connect path: polish it
            rough = searched[best - len(candidates)]
            smooth = simplify(found[best - len(candidates)], free)[1:]
            return [rough, smooth][self.pick(start, [rough, smooth])]
        return candidates[best]

    def canonical(self, start: np.ndarray, goal: np.ndarray, held: int) -> tuple | None:
        """The canonical move of ``start -> goal`` holding ``held`` (module docstring):
        ``(start, goal, scene)`` with every station endpoint replaced by the one of part
        :data:`CANONICAL_PART` and nothing held; None if the move is canonical itself
        or does not join taught points."""
        ends = []
        for q in (start, goal):
            name = self.endpoint(q)
            if name is None:
                return None
            if isinstance(name, tuple):
                name = (name[0], CANONICAL_PART if name[0] == "station" else CANONICAL_TL)
            ends.append(dict(self._endpoints())[name])
        a, b = (np.asarray(e, float) for e in ends)
        if held == 0 and np.array_equal(a, start) and np.array_equal(b, goal):
            return None
        return a, b, self.envelope(a, b, Scene((0,) * self.tls))

    def _reuse(self, start: np.ndarray, goal: np.ndarray, held: int, free) -> Lines | None:
        """The canonical move's detour, joined to ``start`` and ``goal`` and shortcut
        greedily, if all its lines are ``free``; else None."""
        canonical = self.canonical(start, goal, held)
        if canonical is None:
            return None
        a, b, where = canonical
        key = (a.tobytes(), b.tobytes(), where)
        if key not in self._cache:
            self._cache[key] = self._search(a, b, where)
        ref = self._cache[key]
        if ref is None:
            return None
        points = [np.asarray(start, float), *ref[:-1], np.asarray(goal, float)]
        if not all(free(p, q) for p, q in zip(points[:-1], points[1:], strict=True)):
            return None
        self.reused += 1
        return greedy_shortcut(points, free)[1:]

    def pick(self, start: np.ndarray, options: list[Lines]) -> int:
        """Index of the fastest of the short ``options`` from ``start`` (module docstring;
        the first of equals): TCP path within :data:`NEAR_SHORTEST` of the shortest, then
        robot time."""
        lengths = [self.tcp_length(start, lines) for lines in options]
        short = min(lengths) * (1.0 + NEAR_SHORTEST)
        times = [
            self.time(start, lines) if length <= short else math.inf
            for length, lines in zip(lengths, options, strict=True)
        ]
        return int(np.argmin(times))

    def tcp_length(self, start: np.ndarray, lines: Lines) -> float:
        """Length [m] of the TCP's path along ``start`` then ``lines`` (chords through
        :data:`TCP_SAMPLES` points of each line)."""
        total, a = 0.0, np.asarray(start, float)
        for b in lines:
            pts = np.array([self.tcp(a + (b - a) * s) for s in np.linspace(0.0, 1.0, TCP_SAMPLES)])
            total += float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
            a = b
        return total

    def time(self, start: np.ndarray, lines: Lines) -> float:
        """Robot time [s] of ``start`` then ``lines``, at rest at every waypoint."""
        total, a = 0.0, start
        for b in lines:
            total += self.duration(a, b)
            a = b
        return total
