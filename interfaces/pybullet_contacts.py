"""Robot contacts and clearance in the PyBullet backend: every contact of the robot or
its held part other than the grasp contacts is counted once, when it starts, and during
transit moves the smallest distance from every other body is measured every step
(:mod:`interfaces.pybullet_backend`'s docstring). A layer of
:class:`~interfaces.pybullet_backend.PyBulletInterface`.
"""

from __future__ import annotations

import logging

from interfaces._quiet_pybullet import pb
from interfaces.pybullet_state import _PyBulletState
from sbc.kernel.contracts import CollisionReport

log = logging.getLogger("sbc.interfaces.pybullet")

#: Distances [m] beyond this are not measured as clearance (nothing is that close).
_CLEARANCE_RANGE_M = 0.1


class _Contacts(_PyBulletState):
    """Counts contacts and measures clearance after every physics step."""

    def _body_name(self, body: int, link: int = -1) -> str:
        if body == self._robot:
            return self._link_names.get(link, f"link {link}")
        if body in self._parts:
            held = self._grasp is not None and self._grasp[0] == body
            return f"part {self._parts[body]}" + (" (held)" if held else "")
        return self._names_of.get(body, f"body {body}")

    def _allowed(self, body: int, link: int, other: int) -> bool:
        """Whether a contact of the robot's ``link`` (or of the held part ``body``) with
        ``other`` is a grasp contact (:mod:`interfaces.pybullet_backend`)."""
        held = self._grasp[0] if self._grasp is not None else None
        grasping = self._phase != "transit"
        if body == self._robot:
            if other == held:
                return True
            if other == self._table and link in self._mount_links:
                return True
            return grasping and other in self._parts
        # The held part: lifted off (or set down on) the belt while grasping.
        return other == self._robot or (grasping and other in (self._belt_body, self._table))

    def _count_contacts(self) -> None:
        c = self._cid
        now: set[tuple[int, int, int]] = set()
        kept: set[tuple[int, int, int]] = set()
        sources = [self._robot]
        if self._grasp is not None:
            sources.append(self._grasp[0])
        for body in sources:
            for pt in pb.getContactPoints(bodyA=body, physicsClientId=c):
                other, link, dist = pt[2], pt[3], pt[8]
                if dist >= 0.0:
                    continue
                key = (body, link, other)
                # A grasp contact stays one until it ends (a part lifted off the belt
                # touches it for the first steps of the ascent, whatever the segment says).
                if key in self._grasp_contacts or self._allowed(body, link, other):
                    if self._phase != "transit" or key in self._grasp_contacts:
                        kept.add(key)
                    continue
                now.add(key)
                if key not in self._touching:
                    self._collisions += 1
                    names = (self._body_name(body, link), self._body_name(other, pt[4]))
                    if len(self._collision_pairs) < 5:
                        self._collision_pairs.append(names)
                    log.warning("collision: %s - %s (%.1f mm)", *names, -1000 * dist)
        self._touching = now
        self._grasp_contacts = kept

    def _measure_clearance(self) -> None:
        c = self._cid
        held = self._grasp[0] if self._grasp is not None else None
        # The cell's static bodies (table, belt, station, obstacles) and every other part.
        others = [*self._names_of, *(b for b in self._parts if b != held)]
        best = self._clearance
        for body in (self._robot, held):
            if body is None:
                continue
            for other in others:
                for pt in pb.getClosestPoints(body, other, _CLEARANCE_RANGE_M, physicsClientId=c):
                    if body == self._robot and other == self._table and pt[3] in self._mount_links:
                        continue
                    best = min(best, float(pt[8]))
        self._clearance = best

    def collision_report(self) -> CollisionReport:
        """Robot contacts and clearance since ``reset`` (:mod:`interfaces.pybullet_backend`)."""
        self._c()
        return CollisionReport(self._collisions, tuple(self._collision_pairs), self._clearance)
