"""Collision-checked joint-space paths: a cached line checker and an RRT-Connect planner.

:class:`PathChecker` checks joint-space lines against a :class:`~process_models.collision.Scene`
and caches the answer per line and per *group* of the scene (the robot against itself,
the static cell, each occupied slot): those answers do not change between cycles, only
which slots are occupied does, so after the first cycles a plan only looks results up.

:func:`plan_detour` is used when the direct line collides: first through a taught point
(home), then a bidirectional RRT (RRT-Connect, Kuffner and LaValle 2000) on the same
collision checks, followed by shortcutting. It is seeded from the query, so the same
query gives the same path; it stops after :data:`MAX_SAMPLES` samples or the time
budget, whichever comes first.

Decision: OMPL has Python wheels (``ompl`` 2.x), but its global RNG cannot be reseeded
per query, and the transformers must be deterministic; a ~100-line RRT-Connect on the
same checks is enough for a cell with a few boxes.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from process_models.collision import (
    CONTACT_STEP_M,
    NO_ALLOWANCE,
    STEP_M,
    Allowance,
    CollisionData,
    CollisionWorld,
    Contact,
    Scene,
    check_configuration,
    check_line,
    create_data,
    pair_names,
    query,
    scan_line,
)
from sbc.kernel.contracts import CellObservation, MotionReport, TrajectorySegment, is_contact_move

#: Samples after which RRT-Connect gives up (keeps failures deterministic).
MAX_SAMPLES = 3000
#: Largest joint step [rad] of one RRT extension.
RRT_STEP_RAD = 0.25
#: Random shortcut attempts after a path is found.
SHORTCUTS = 60
#: Distances [m] beyond this are not measured as clearance (reported as this value).
CLEARANCE_RANGE_M = 0.1


class PathChecker:
    """Collision checks of joint-space lines, cached per line and scene group.

    Args:
        world: The collision world.
    """

    def __init__(self, world: CollisionWorld) -> None:
        self.world = world
        self.data: CollisionData = create_data(world)
        self._cache: dict[tuple, Contact | None] = {}
        self.checks = 0  # lines checked (not answered from the cache), for benchmarks

    def __len__(self) -> int:
        return len(self._cache)

    def line(
        self,
        qa: np.ndarray,
        qb: np.ndarray,
        scene: Scene,
        contact: bool = False,
        allowance: Allowance = NO_ALLOWANCE,
    ) -> Contact | None:
        """The first collision on ``qa -> qb`` in ``scene`` (None: the line is free)."""
        qa = np.asarray(qa, float)
        qb = np.asarray(qb, float)
        base = (qa.tobytes(), qb.tobytes(), contact, scene.held, allowance)
        groups: list[object] = ["self", "cell", *scene.slots()]
        found: list[Contact] = []
        missing: list[object] = []
        for g in groups:
            key = (*base, g)
            if key in self._cache:
                hit = self._cache[key]
                if hit is not None:
                    found.append(hit)
            else:
                missing.append(g)
        if missing:
            self.checks += 1
            for g, hit in self._check_groups(qa, qb, scene, contact, allowance, missing).items():
                key = (*base, g)
                self._cache[key] = hit
                if hit is not None:
                    found.append(hit)
        return min(found, key=lambda c: c.fraction) if found else None

    def _check_groups(
        self,
        qa: np.ndarray,
        qb: np.ndarray,
        scene: Scene,
        contact: bool,
        allowance: Allowance,
        groups: list[object],
    ) -> dict[object, Contact | None]:
        """One pass along the line over every group in ``groups``; a group that collides
        is recorded at its first sample and dropped from the rest of the pass."""
        world = self.world
        out: dict[object, Contact | None] = dict.fromkeys(groups)
        left = list(groups)
        i = 0
        while left:
            q = query(world, scene, contact, allowance, left)
            found = scan_line(world, self.data, qa, qb, q, start=i)
            if found is None:
                break
            i, n = found
            s = i / n
            # Which groups collide here: check each remaining group on its own.
            for g in list(left):
                qg = query(world, scene, contact, allowance, [g])
                if qg.mask.any():
                    c = check_configuration(world, self.data, qa + (qb - qa) * s, qg)
                    if c is not None:
                        out[g] = Contact(c.first, c.second, s)
                        left.remove(g)
        return out

    def configuration(
        self,
        q: np.ndarray,
        scene: Scene,
        contact: bool = False,
        allowance: Allowance = NO_ALLOWANCE,
    ) -> Contact | None:
        """The first collision at ``q`` in ``scene`` (not cached)."""
        return check_configuration(
            self.world, self.data, q, query(self.world, scene, contact, allowance)
        )


def _seed(*arrays: np.ndarray, extra: int = 0) -> int:
    crc = 0
    for a in arrays:
        crc = zlib.crc32(np.ascontiguousarray(a, dtype=float).tobytes(), crc)
    return (crc << 8) ^ extra


def plan_detour(
    checker: PathChecker,
    start: np.ndarray,
    goal: np.ndarray,
    scene: Scene,
    lower: np.ndarray,
    upper: np.ndarray,
    budget_s: float,
    vias: Sequence[np.ndarray] = (),
) -> list[np.ndarray] | None:
    """A collision-free path of joint-space lines from ``start`` to ``goal``.

    Args:
        checker: The collision checks.
        start: Start configuration (free).
        goal: Goal configuration (free).
        scene: The cell's movable contents.
        lower: Joint lower limits.
        upper: Joint upper limits.
        budget_s: Wall-time budget of the sampling-based search.
        vias: Taught points to try as a single intermediate point first.

    Returns:
        The waypoints after ``start`` (``goal`` last), or None if none was found.
    """
    world, data = checker.world, checker.data
    q = query(world, scene)

    def free(a: np.ndarray, b: np.ndarray) -> bool:
        return check_line(world, data, a, b, q) is None

    for via in vias:
        if checker.line(start, via, scene) is None and checker.line(via, goal, scene) is None:
            return [np.asarray(via, float), np.asarray(goal, float)]
    rng = np.random.default_rng(_seed(start, goal, extra=scene.held))
    lo = np.maximum(lower, np.minimum(start, goal) - 1.5)
    hi = np.minimum(upper, np.maximum(start, goal) + 1.5)
    trees: list[list[np.ndarray]] = [[np.asarray(start, float)], [np.asarray(goal, float)]]
    parents: list[list[int]] = [[-1], [-1]]
    deadline = time.perf_counter() + budget_s

    def extend(t: int, target: np.ndarray) -> tuple[int, bool]:
        """Step tree ``t`` from its nearest node towards ``target``; (node, reached)."""
        nodes = np.asarray(trees[t])
        near = int(np.argmin(np.max(np.abs(nodes - target), axis=1)))
        delta = target - nodes[near]
        dist = float(np.max(np.abs(delta)))
        reached = dist <= RRT_STEP_RAD
        new = target if reached else nodes[near] + delta * (RRT_STEP_RAD / dist)
        if not free(nodes[near], new):
            return -1, False
        trees[t].append(new)
        parents[t].append(near)
        return len(trees[t]) - 1, reached

    def branch(t: int, i: int) -> list[np.ndarray]:
        out = []
        while i >= 0:
            out.append(trees[t][i])
            i = parents[t][i]
        return out

    path: list[np.ndarray] | None = None
    for n in range(MAX_SAMPLES):
        if time.perf_counter() > deadline:
            break
        a, b = n % 2, 1 - n % 2
        target = rng.uniform(lo, hi)
        i, _ = extend(a, target)
        if i < 0:
            continue
        # Connect: the other tree steps towards the new node until it arrives or hits.
        while True:
            j, reached = extend(b, trees[a][i])
            if j < 0:
                break
            if reached:
                ends = (branch(a, i), branch(b, j))
                fwd, back = (ends[0], ends[1]) if a == 0 else (ends[1], ends[0])
                path = fwd[::-1] + back[1:]
                break
        if path is not None:
            break
    if path is None:
        return None
    return _shortcut(path, free, rng)[1:]


def _shortcut(path: list[np.ndarray], free, rng: np.random.Generator) -> list[np.ndarray]:
    """Drop waypoints a direct line can skip: random pairs first, then greedy from the
    start (each waypoint connects to the farthest one it sees)."""
    path = list(path)
    for _ in range(SHORTCUTS):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i > 1 and free(path[i], path[j]):
            path = path[: i + 1] + path[j:]
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not free(path[i], path[j]):
            j -= 1
        out.append(path[j])
        i = j
    return out


class MotionMeter:
    """The collision world as a measuring instrument (``RobotSpec.check_motion``).

    It measures what a segment does in the cell's state while it runs: which body pairs
    touch (other than grasp contacts, on grasp and place moves) and, on transit moves,
    the smallest distance of the robot and its held part from every other body, up to
    :data:`CLEARANCE_RANGE_M`. The segment is sampled in time at the checks' resolution
    (its chord bound), so any motion a backend was given is measured, not only the
    planner's lines; distances are computed only where a sample could beat the smallest
    one so far (a collision check with that distance as margin finds those).

    A backend does not know which part a grasp move is for, so on grasp and place moves
    the gripper may touch any part and the held part the belt, the station and the
    mounted parts.

    Args:
        world: The collision world.
    """

    def __init__(self, world: CollisionWorld) -> None:
        self.world = world
        self.data = create_data(world)
        self._probe = pin.GeometryData(world.geometry)  # margins set per measurement
        self._probe_margin = -1.0
        self._cache: dict[tuple, tuple[tuple[tuple[str, str], ...], float]] = {}

    def _set_probe(self, margin: float) -> None:
        if margin != self._probe_margin:
            for req in self._probe.collisionRequests:
                req.security_margin = margin
            self._probe_margin = margin

    def __call__(self, segment: TrajectorySegment, obs: CellObservation) -> MotionReport:
        """Measure ``segment`` run while the cell holds ``obs``."""
        scene = Scene(
            tuple(max(0, int(p)) for p in obs.tl_parts),
            frozenset(int(p) for p in obs.mounted_parts),
            int(obs.held_part),
        )
        contact = is_contact_move(segment)
        if contact:
            slots = frozenset(scene.slots())
            allowance = Allowance(
                gripper=slots,
                held=frozenset({"belt", "station", *(s for s in slots if s[0] == "mount")}),
            )
        else:
            allowance = NO_ALLOWANCE
        duration = float(segment.duration_s)
        q0 = np.asarray(segment.sample(0.0)[0], float)
        q1 = np.asarray(segment.sample(duration)[0], float)
        key = (q0.tobytes(), q1.tobytes(), duration, contact, scene)
        if key not in self._cache:
            self._cache[key] = self._measure(segment, duration, q0, q1, scene, contact, allowance)
        contacts, clearance = self._cache[key]
        return MotionReport(contacts, clearance)

    def _measure(
        self,
        segment: TrajectorySegment,
        duration: float,
        q0: np.ndarray,
        q1: np.ndarray,
        scene: Scene,
        contact: bool,
        allowance: Allowance,
    ) -> tuple[tuple[tuple[str, str], ...], float]:
        world, kin = self.world, self.world.kin
        q = query(world, scene, contact, allowance)
        if not q.mask.any():
            return (), float("inf")
        n = world.samples(q0, q1, CONTACT_STEP_M if contact else STEP_M)
        n_cfg = max(n, int(np.ceil(duration * 50.0)))  # a non-line segment: 50 Hz at least
        cmap = np.zeros((len(world.names), len(world.names)), dtype=bool)
        cmap[world.pair_first[q.mask], world.pair_second[q.mask]] = True
        self._probe.setActiveCollisionPairs(world.geometry, cmap, True)
        touching: dict[tuple[str, str], None] = {}
        best = CLEARANCE_RANGE_M
        md = self.data.model_data
        for i in range(n_cfg + 1):
            qi = np.asarray(segment.sample(duration * i / n_cfg)[0], float)
            full = kin.full_configuration(qi, q.fingers)
            # Only a sample with a pair closer than the best so far needs distances.
            self._set_probe(0.0 if contact else best)
            if not pin.computeCollisions(kin.model, md, world.geometry, self._probe, full, True):
                continue
            pin.computeDistances(kin.model, md, world.geometry, self._probe, full)
            for k in np.flatnonzero(q.mask):
                d = self._probe.distanceResults[int(k)].min_distance
                if d <= 0.0:
                    touching[pair_names(world, int(k))] = None
                best = min(best, float(d))
        return tuple(touching), (float("inf") if contact else float(best))
