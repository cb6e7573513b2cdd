"""Collision-checked joint-space paths: a line checker that caches its answers.

:class:`PathChecker` checks joint-space lines against a :class:`~process_models.collision.Scene`
and caches the answer per line and per *group* of the scene (the robot against itself,
the static cell, each occupied slot): those answers do not change between cycles, only
which slots are occupied does, so after the first cycles a plan only looks results up.

Detours around a colliding line are planned by :mod:`process_models.detour` (OMPL's
RRT-Connect on the same checks, :mod:`process_models.ompl_planner`).
"""

from __future__ import annotations

import numpy as np

from process_models.collision import (
    NO_ALLOWANCE,
    Allowance,
    CollisionData,
    CollisionWorld,
    Contact,
    Scene,
    check_configuration,
    create_data,
    query,
    scan_line,
)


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
