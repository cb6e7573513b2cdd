"""Collision-checked joint-space paths: a cached line checker and the motion meter.

:class:`PathChecker` checks joint-space lines against a :class:`~process_models.collision.Scene`
and caches the answer per line and per *group* of the scene (the robot against itself,
the static cell, each occupied slot): those answers do not change between cycles, only
which slots are occupied does, so after the first cycles a plan only looks results up.

Detours around a colliding line are planned by :mod:`process_models.detour` (OMPL's
RRT-Connect on the same checks, :mod:`process_models.ompl_planner`).
"""

from __future__ import annotations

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
    create_data,
    pair_names,
    query,
    scan_line,
)
from sbc.kernel.contracts import CellObservation, MotionReport, TrajectorySegment, is_contact_move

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
