"""Robot contacts and clearance in the PyBullet backend, by the rules of
:mod:`sbc.kernel.contacts`: after every physics step, every contact of the robot or its
held part is either allowed by a named rule or fed to the run's
:class:`~sbc.kernel.contacts.ContactLedger` (one event per contact); during every move
the smallest distance from every body no rule allows is measured (transit moves and
grasp/place moves kept apart). A layer of
:class:`~interfaces.pybullet_backend.PyBulletInterface`.

The per-move rules (``grasp``, ``support``) are granted when a grasp or place move
starts, for the part that move handles (the held part, or the part whose box holds the
TCP at the move's start or end), kept through the gripper command after it, and dropped
when the next move or a belt advance starts.
"""

from __future__ import annotations

import logging

import numpy as np

from interfaces._quiet_pybullet import pb
from interfaces.pybullet_state import _PyBulletState
from sbc.kernel.contracts import CollisionReport, TrajectorySegment, is_contact_move

log = logging.getLogger("sbc.interfaces.pybullet")

#: Distances [m] beyond this are not measured as clearance (nothing is that close).
_CLEARANCE_RANGE_M = 0.1
#: A link counts against the table when this much closer than at home (the collision
#: world's rule: :data:`process_models.meter.STANDING_TOL_M`).
_STANDING_TOL_M = 1e-3


class _Contacts(_PyBulletState):
    """Counts contacts and measures clearance after every physics step."""

    def _body_name(self, body: int, link: int = -1) -> str:
        if body == self._robot:
            return self._link_names.get(link, f"link {link}")
        if body in self._parts:
            held = self._grasp is not None and self._grasp[0] == body
            return f"part {self._parts[body]}" + (" (held)" if held else "")
        return self._names_of.get(body, f"body {body}")

    # -- the per-move rules -----------------------------------------------------------------
    def _begin_move(self, segment: TrajectorySegment | None) -> None:
        """A segment (or, for None, a belt advance) starts: grant the rules of a grasp or
        place move for the part it handles, or drop those of the last one."""
        self._handled = None
        self._support = set()
        if segment is not None and is_contact_move(segment):
            self._phase = "contact"
            self._grant(segment)
        elif segment is not None:
            self._phase = "transit"
        self._ledger.begin_move(
            {"contact": "grasp/place", "transit": "transit"}.get(self._phase, "hold")
        )

    def _grant(self, segment: TrajectorySegment) -> None:
        """``grasp`` and ``support`` for the part ``segment`` handles (see module doc)."""
        tcp0 = self.tcp_pose()
        q1 = np.asarray(segment.sample(float(segment.duration_s))[0], float)
        tcp1 = np.asarray(self.motion.tcp_pose(q1))
        if self._grasp is not None:
            body = self._grasp[0]
            now = self._body_pose(body)
            part = self._parts[body]
            self._handled = body
            for pose in (now, tcp1 @ np.linalg.inv(tcp0) @ now):
                if self.geometry.tl_of(part, pose) or (
                    self.cell.belt_continuous and self.geometry.over_belt(part, pose)
                ):
                    self._support.add(self._belt_body)
                if self.geometry.is_captured(part, pose):
                    self._support |= self._support_bodies(part)
            return
        duration = float(segment.duration_s)
        for body, part in self._parts.items():
            pose = self._body_pose(body)
            # At the move's end a part on a moving belt is where the belt has taken it.
            later = self._pose_after(body, duration)
            if self.geometry.tcp_in_part(part, pose, tcp0) or self.geometry.tcp_in_part(
                part, later, tcp1
            ):
                self._handled = body
                return

    def _support_bodies(self, part: int) -> set[int]:
        """The bodies ``part`` rests on at its mount pose (the station, mounted parts)."""
        wanted = self.geometry.supports(part)
        out = {self._station} if "station" in wanted else set()
        for body in self._fixed:
            if ("mount", self._parts[body]) in wanted:
                out.add(body)
        return out

    def _allowed(self, body: int, link: int, other: int) -> str | None:
        """The rule (:data:`sbc.kernel.contacts.ALLOWED_CONTACTS`) that allows a contact of
        the robot's ``link`` (or of the held part ``body``) with ``other``, or None."""
        held = self._grasp[0] if self._grasp is not None else None
        if body == self._robot:
            if other == self._table and link in self._mount_links:
                return "base-on-table"
            if other == held and link in self._gripper_links:
                return "held"
            if other == self._handled and link in self._finger_links:
                return "grasp"
            return None
        if other == self._robot:
            return "robot"  # the robot's side of this contact is judged (and counted) there
        return "support" if other in self._support else None

    # -- every step -----------------------------------------------------------------------------
    def _count_contacts(self) -> None:
        c = self._cid
        touching: set[tuple[str, str]] = set()
        sources = [self._robot]
        if self._grasp is not None:
            sources.append(self._grasp[0])
        for body in sources:
            for pt in pb.getContactPoints(bodyA=body, physicsClientId=c):
                other, link, dist = pt[2], pt[3], pt[8]
                if dist >= 0.0 or self._allowed(body, link, other) is not None:
                    continue
                names = (self._body_name(body, link), self._body_name(other, pt[4]))
                touching.add(names)
                self._ledger.touch(*names, -float(dist))
        self._touching = touching

    def _end_move(self) -> None:
        """The move (or hold) ends: contacts apart at its last step close their events."""
        self._ledger.end_move(self._touching)
        self._phase = "hold"

    def _measure_clearance(self) -> None:
        """Smallest distance of the robot and its held part from every body no rule lets
        them touch, into the transit or the grasp/place figure; a robot link against the
        table counts only where it is closer than at home (``_standing``): the standing
        pose decides that distance, not the task (a UR5's shoulder and upper arm)."""
        c = self._cid
        held = self._grasp[0] if self._grasp is not None else None
        # The cell's static bodies (table, belt, station, obstacles) and every other part.
        others = [*self._names_of, *(b for b in self._parts if b != held)]
        best = float("inf")
        for body in (self._robot, held):
            if body is None:
                continue
            for other in others:
                for pt in pb.getClosestPoints(body, other, _CLEARANCE_RANGE_M, physicsClientId=c):
                    if self._allowed(body, pt[3], other) is not None:
                        continue
                    d = float(pt[8])
                    standing = self._standing.get(pt[3], np.inf) if other == self._table else np.inf
                    if body == self._robot and d >= standing - _STANDING_TOL_M:
                        continue  # no closer to the table than the standing pose has it
                    best = min(best, d)
        if self._phase == "transit":
            self._clearance = min(self._clearance, best)
        else:
            self._contact_clearance = min(self._contact_clearance, best)

    # -- grasps ---------------------------------------------------------------------------------
    def _finger_gaps(self, body: int) -> tuple[float, ...]:
        """Per finger (its links), its distance [m] from ``body`` (negative: pressed in)."""
        out = []
        for links in self._finger_groups:
            gaps = [
                float(pt[8])
                for link in links
                for pt in pb.getClosestPoints(
                    self._robot,
                    body,
                    _CLEARANCE_RANGE_M,
                    linkIndexA=link,
                    physicsClientId=self._cid,
                )
            ]
            out.append(min(gaps, default=float("inf")))
        return tuple(out)

    def grasp_report(self) -> dict[str, float | int]:
        """The grasps since ``reset``: how many closes took hold of a part and, for a
        robot with finger joints, on how many every finger touched it (a grasp needs
        that: without it the part is not taken) and the widest finger gap seen."""
        self._c()
        out: dict[str, float | int] = {"grasps": sum(1 for g in self._grasp_gaps if g.taken)}
        if self._fingers:
            touched = [g for g in self._grasp_gaps if g.touching]
            out["grasps_with_finger_contact"] = len(touched)
            gaps = [max(g.gaps) for g in self._grasp_gaps]
            if gaps:
                out["max_finger_gap_mm"] = round(1000 * max(gaps), 3)
        return out

    def collision_report(self) -> CollisionReport:
        """Robot contacts and clearance since ``reset`` (:mod:`interfaces.pybullet_backend`)."""
        self._c()
        events = tuple(self._ledger.events)
        return CollisionReport(
            len(events),
            self._ledger.pairs(),
            self._clearance,
            events,
            self._contact_clearance,
        )
