"""The collision world as a measuring instrument (``RobotSpec.check_motion``): what a
segment a backend was given does in the cell, by the rules of
:mod:`sbc.kernel.contacts`.

A backend does not say which part a grasp or place move is for, so the instrument finds
it as the PyBullet backend does: the held part, or else the part whose box (grown by
the grasp margin) holds the TCP at the move's start or end. Only that part's grasp is
allowed (the ``grasp`` rule: the fingers touching that one slot) and, for a held part,
only its support (``support``: the belt while its centre lies over a TL, the station and
the mounted parts of ``CellLayout.supports`` while it is within the fixture's capture
distance of its mount pose). Nothing else is allowed on any move, and transit moves
allow nothing at all.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from process_models.cell import CellLayout
from process_models.collision import (
    CONTACT_STEP_M,
    NO_ALLOWANCE,
    STEP_M,
    Allowance,
    CollisionWorld,
    Scene,
    Slot,
    create_data,
    pair_names,
    query,
)
from process_models.kinematics import tcp_pose
from sbc.kernel.contracts import CellObservation, MotionReport, TrajectorySegment, is_contact_move

#: Distances [m] beyond this are not measured as clearance.
CLEARANCE_RANGE_M = 0.1
#: A standing pair (:func:`standing_gaps`) counts when a task brings it this much closer
#: than it is at home: the UR5's upper-arm housing over the table (0.08 mm as the lift
#: joint turns) and its wrist_2_link against the hand (0.17 mm as wrist 3 turns) move
#: by less, and say nothing about the task.
STANDING_TOL_M = 1e-3
#: The TCP handles a part when it lies inside the part's box grown by this (the
#: backends' grasp margin).
GRASP_MARGIN_M = 0.005
#: A held part is at its mount pose within this distance (the fixture's capture).
CAPTURE_M = 0.010
#: ... and over a TL when its centre is this close to the TL horizontally, at most
#: ``_TL_HEIGHT_M`` above it (the backends' measurement rule).
TL_RADIUS_M = 0.03
_TL_HEIGHT_M = 0.1


class MotionMeter:
    """Measures segments in ``world`` (see the module docstring).

    The clearance leaves out what the robot's standing pose already decides: a pair of
    the robot's own bodies, or a robot body and the table it stands on, counts only
    where a task brings it closer than it is at home (:func:`standing_gaps`; the
    UR5's shoulder and upper-arm housing keep the same distance from the table
    whatever the task). Their contacts still count; every other pair always counts.

    Each measurement samples the segment in time at the checks' resolution (its chord
    bound, at least 50 Hz), so any motion is measured, not only the planner's lines;
    distances are computed only where a sample could beat the smallest one so far.

    Args:
        world: The collision world.
        layout: The layout it was built from (part boxes, TLs, mount poses, supports).
        home_rad: The robot's home configuration (the standing pose of the rule above).
    """

    def __init__(self, world: CollisionWorld, layout: CellLayout, home_rad: np.ndarray) -> None:
        self.world = world
        self.layout = layout
        self.data = create_data(world)
        self._probe = pin.GeometryData(world.geometry)  # margins set per measurement
        self._probe_margin = -1.0
        # Every pair's request and result, looked up once here and not per sample (the
        # lookups were a third of a measurement's time).
        self._requests = list(self._probe.collisionRequests)
        self._results = list(self._probe.distanceResults)
        self._cache: dict[tuple, MotionReport] = {}
        self._standing = standing_gaps(world, np.asarray(home_rad, float))
        # a pair counts in the clearance below this distance (the rule above)
        self._counted_below = self._standing - STANDING_TOL_M

    def _set_probe(self, best: float, requests: list, below: np.ndarray) -> None:
        """Let a sample through the probe only where a pair could beat ``best``: a
        standing pair only below its standing gap (so a shoulder that always stands
        23 mm over the table does not send every sample to the distances). Only the
        active pairs' ``requests`` are set (``below``: their ``_counted_below``; the
        probe computes no other pair); a measurement starts with ``_probe_margin``
        reset, so a pair it activates is always set."""
        if best != self._probe_margin:
            margins = np.maximum(np.minimum(best, below), 0.0)
            for request, margin in zip(requests, margins.tolist(), strict=True):
                request.security_margin = margin
            self._probe_margin = best

    def allowance(self, q0: np.ndarray, q1: np.ndarray, scene: Scene) -> Allowance:
        """The ``grasp`` and ``support`` rules of a grasp or place move from ``q0`` to
        ``q1`` in ``scene`` (the module docstring)."""
        kin, md = self.world.kin, self.data.model_data
        lay = self.layout
        if scene.held:
            h = scene.held
            held: set[object] = set()
            for q in (q0, q1):
                pin.forwardKinematics(kin.model, md, kin.full_configuration(q))
                obj = self.world.geometry.geometryObjects[self.world.held_geometry[h]]
                centre = (md.oMi[int(obj.parentJoint)] * obj.placement).translation
                for k in range(1, lay.tls + 1):
                    tl = np.asarray(lay.tl_part_center_m(k, h), float)
                    dz = centre[2] - tl[2]
                    if np.hypot(*(centre[:2] - tl[:2])) <= TL_RADIUS_M and 0 <= dz <= _TL_HEIGHT_M:
                        held.add("belt")
                if lay.belt_mode == "continuous" and self._over_belt(h, centre):
                    held.add("belt")  # a moving part is picked wherever the belt has taken it
                mount = np.asarray(lay.mount_part_center_m(h), float)
                if np.linalg.norm(centre - mount) <= CAPTURE_M:
                    held.update(lay.supports(h))
            return Allowance(held=frozenset(held))
        for q in (q0, q1):
            tcp = tcp_pose(kin, md, q)[:3, 3]
            for slot in scene.slots():
                if self._inside(slot, tcp):
                    return Allowance(fingers=frozenset({slot}))
        return NO_ALLOWANCE

    def _over_belt(self, part: int, centre: np.ndarray) -> bool:
        """Whether ``part``'s centre lies over the belt's surface, at most
        ``_TL_HEIGHT_M`` above where it rests on it (a continuous belt's support)."""
        belt = self.layout.belt
        yaw = float(belt.yaw_rad)
        rel = np.asarray(centre, float) - np.asarray(belt.center_xyz_m, float)
        along = np.cos(yaw) * rel[0] + np.sin(yaw) * rel[1]
        across = -np.sin(yaw) * rel[0] + np.cos(yaw) * rel[1]
        rest = np.asarray(self.layout.tl_part_center_m(1, part), float)[2]
        size = np.asarray(belt.size_m, float)
        flat = abs(along) <= size[0] / 2 and abs(across) <= size[1] / 2
        return bool(flat and -1e-6 <= centre[2] - rest <= _TL_HEIGHT_M)  # rounding of the IK

    def _inside(self, slot: Slot, point: np.ndarray) -> bool:
        part = int(slot[-1])
        lay = self.layout
        centre = (
            lay.tl_part_center_m(slot[1], part)
            if slot[0] == "tl"
            else lay.mount_part_center_m(part)
        )
        half = np.asarray(lay.part_geometry(part).size_m, float) / 2 + GRASP_MARGIN_M
        return bool(np.all(np.abs(point - np.asarray(centre, float)) <= half))

    def __call__(self, segment: TrajectorySegment, obs: CellObservation) -> MotionReport:
        """Measure ``segment`` run while the cell holds ``obs``."""
        scene = Scene(
            tuple(max(0, int(p)) for p in obs.tl_parts),
            frozenset(int(p) for p in obs.mounted_parts),
            int(obs.held_part),
        )
        contact = is_contact_move(segment)
        duration = float(segment.duration_s)
        q0 = np.asarray(segment.sample(0.0)[0], float)
        q1 = np.asarray(segment.sample(duration)[0], float)
        allowance = self.allowance(q0, q1, scene) if contact else NO_ALLOWANCE
        key = (q0.tobytes(), q1.tobytes(), duration, contact, scene, allowance)
        if key not in self._cache:
            self._cache[key] = self._measure(segment, duration, q0, q1, scene, contact, allowance)
        return self._cache[key]

    def _measure(
        self,
        segment: TrajectorySegment,
        duration: float,
        q0: np.ndarray,
        q1: np.ndarray,
        scene: Scene,
        contact: bool,
        allowance: Allowance,
    ) -> MotionReport:
        world, kin = self.world, self.world.kin
        q = query(world, scene, contact, allowance)
        if not q.mask.any():
            return MotionReport()
        n = world.samples(q0, q1, CONTACT_STEP_M if contact else STEP_M)
        n_cfg = max(n, int(np.ceil(duration * 50.0)))  # a non-line segment: 50 Hz at least
        cmap = np.zeros((len(world.names), len(world.names)), dtype=bool)
        cmap[world.pair_first[q.mask], world.pair_second[q.mask]] = True
        self._probe.setActiveCollisionPairs(world.geometry, cmap, True)
        active = np.flatnonzero(q.mask).tolist()
        below = self._counted_below[active]
        requests = [self._requests[k] for k in active]
        results = [self._results[k] for k in active]
        self._probe_margin = -1.0  # this measurement's active pairs get their margins
        depth: dict[tuple[str, str], float] = {}
        ends: tuple[set[tuple[str, str]], set[tuple[str, str]]] = (set(), set())
        best = CLEARANCE_RANGE_M
        md = self.data.model_data
        for i in range(n_cfg + 1):
            qi = np.asarray(segment.sample(duration * i / n_cfg)[0], float)
            full = kin.full_configuration(qi, q.fingers)
            # Only a sample with a pair closer than the best so far needs distances.
            self._set_probe(max(best, 0.0), requests, below)
            if not pin.computeCollisions(kin.model, md, world.geometry, self._probe, full, True):
                continue
            pin.computeDistances(kin.model, md, world.geometry, self._probe, full)
            d = np.fromiter((r.min_distance for r in results), float, count=len(results))
            for j in np.flatnonzero(d <= 0.0).tolist():
                pair = pair_names(world, active[j])
                depth[pair] = max(depth.get(pair, 0.0), -float(d[j]))
                if i in (0, n_cfg):
                    ends[0 if i == 0 else 1].add(pair)
            counted = d[d < below]
            if counted.size:
                best = min(best, float(counted.min()))
        return MotionReport(
            tuple(depth),
            float(best),
            tuple(depth.values()),
            frozenset(ends[0]),
            frozenset(ends[1]),
        )


def standing_gaps(world: CollisionWorld, home_rad: np.ndarray) -> np.ndarray:
    """Per pair, the distance below which it counts in the clearance figure: for a pair
    of robot bodies, or a robot body and the table, its distance at ``home_rad``
    (fingers open); for every other pair (parts, belt, station, obstacles, the held
    part) infinity, so it always counts.

    The robot with itself and with the table it stands on is the only pair whose
    distance is there before any task (the layout's taught-point check keeps it above
    the margin at home); a body that keeps its distance from the table whatever the
    task (the UR5's shoulder, turned only about the vertical, and its upper-arm
    housing round the lift axis) would otherwise be the figure on every run.
    """
    kin = world.kin
    n_robot = len(kin.geometry.geometryObjects)
    table = world.names.index("table")
    gd = pin.GeometryData(world.geometry)
    md = kin.model.createData()
    pin.computeDistances(
        kin.model, md, world.geometry, gd, kin.full_configuration(home_rad, world.finger_open)
    )
    out = np.full(world.n_pairs, np.inf)
    for k in range(world.n_pairs):
        a, b = int(world.pair_first[k]), int(world.pair_second[k])
        robot_pair = a < n_robot and b < n_robot
        on_table = table in (a, b) and min(a, b) < n_robot
        if robot_pair or on_table:
            out[k] = float(gd.distanceResults[k].min_distance)
    return out
