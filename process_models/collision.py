"""The collision world of a cell, on pinocchio and coal.

What is in it: the robot's collision geometry (its meshes as convex hulls, which contain
them), the table, the belt, the station, the layout's ``[[obstacles]]``, and *slots* for
everything that comes and goes: a box for each part on each TL, for each part at its
mount pose, and for each part held in the gripper (attached to the last arm joint at
the grasp offset). A :class:`Scene` (the parts on the belt, the mounted parts, the held
part) switches the slots' collision pairs on and off, so the model itself never
changes: :class:`CollisionWorld` is constant, :class:`CollisionData` is the workspace,
and the free functions take both (pinocchio's model/data split).

Pairs. Robot self-collisions are every pair of robot geometries except the SRDF's
disabled ones; geometries fixed to the base (they stand on the table) are not checked
against the cell. The held part is checked against the cell and against the arm, but
not against the gripper (the geometries moving with the last arm joint), whose contact
with it is the grasp itself.

Resolution. A joint-space line ``qa -> qb`` is checked at ``N + 1`` evenly spaced
configurations with ``N = ceil(L / step)``, where ``L`` bounds the path length of every
point of every moving body (held part included) along the line:
``L = sum_j |dq_j| * (r_j + sum_{i>j} R_i |dq_i|)``. Here ``r_j`` is the largest distance
of the bodies joint ``j`` moves from joint ``j``'s origin at the line's start (or end,
whichever is smaller; bounding-box corners), which joints ``i <= j`` cannot change and
joints ``i > j`` change by at most their own travel; ``R_i`` bounds that distance over
every configuration (triangle inequality over the joint placements and the bounding
boxes). Between two checked samples no point then travels more than ``step``, hence
stays within ``step / 2`` of a checked position.
A pair checked with the security margin ``clearance + step / 2`` (robot or held part
against the cell) therefore keeps ``clearance`` over the whole line, and with margin
``step`` (robot against itself, both bodies moving) it never touches. Every margin also
carries the snap slack ``sum_j R_j * SNAP_TOL_RAD`` (about 0.5 mm), so a motion may
start from a measured joint state within :data:`SNAP_TOL_RAD` of the checked start
(every point of the executed line then stays within that slack of the checked one).
Transit pairs against the cell carry :data:`TRACKING_M` (1 mm) more, the tracking
allowance: the robot of a physics backend leaves its commanded path by up to that much
(measured: 0.55 mm), so the *executed* clearance still keeps ``clearance``.

Grasp and place moves (``contact=True``) are checked with a finer step
(:data:`CONTACT_STEP_M`) and without the clearance: they must not touch anything except
the contacts the move is for (:class:`Allowance`), but they come close to the belt and
the parts below by design.

The data (:class:`Scene`, :class:`CollisionWorld`, ...) is defined in
:mod:`process_models.collision_world` and the world is built by
:mod:`process_models.collision_build`; both are re-exported here, next to the queries.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from process_models.collision_build import build_world
from process_models.collision_world import (
    CONTACT_STEP_M,
    NO_ALLOWANCE,
    SNAP_TOL_RAD,
    STEP_M,
    TRACKING_M,
    Allowance,
    CollisionData,
    CollisionWorld,
    Contact,
    Scene,
    Slot,
)
from process_models.segment import scan_segment

__all__ = [
    "CONTACT_STEP_M",
    "NO_ALLOWANCE",
    "SNAP_TOL_RAD",
    "STEP_M",
    "TRACKING_M",
    "Allowance",
    "CollisionData",
    "CollisionWorld",
    "Contact",
    "Query",
    "Scene",
    "Slot",
    "build_world",
    "check_configuration",
    "check_line",
    "create_data",
    "joint_travel",
    "line_free",
    "line_samples",
    "min_distance",
    "pair_mask",
    "pair_names",
    "query",
    "scan_line",
    "scan_line_every_sample",
]


def create_data(world: CollisionWorld) -> CollisionData:
    """A workspace with the security margins of transit and of grasp/place moves."""
    slack = world.snap_slack_m
    own = np.array([kind == "self" for kind in world.pair_kind], dtype=bool)
    margins = {
        "transit": np.where(own, STEP_M, world.clearance_m + STEP_M / 2 + TRACKING_M) + slack,
        "contact": np.where(own, CONTACT_STEP_M, CONTACT_STEP_M / 2) + slack,
    }
    gds = {}
    for name, margin in margins.items():
        gd = pin.GeometryData(world.geometry)
        for req, m in zip(gd.collisionRequests, margin, strict=True):
            req.security_margin = float(m)
            req.num_max_contacts = 1
        gds[name] = gd
    return CollisionData(
        world.kin.create_data(), gds["transit"], gds["contact"],
        pin.GeometryData(world.geometry), margins=margins,
    )  # fmt: skip


def pair_mask(
    world: CollisionWorld,
    scene: Scene,
    allowance: Allowance = NO_ALLOWANCE,
    groups: Iterable[object] | None = None,
) -> np.ndarray:
    """Which pairs a query in ``scene`` checks (bool per pair).

    Args:
        world: The collision world.
        scene: The cell's movable contents.
        allowance: Contacts the move is for (grasp and place moves).
        groups: Restrict to pairs of these groups: ``"self"`` (the robot and the held
            part against the arm), ``"cell"`` (the static bodies) or slots; None: all.
    """
    wanted = None if groups is None else set(groups)
    index = world.group_index

    def want(key: object) -> bool:
        return wanted is None or key in wanted

    mask = np.zeros(world.n_pairs, dtype=bool)
    if want("self"):
        mask[index["self"]] = True
    if want("cell"):
        mask[index["cell"]] = True
    for slot in scene.slots():
        if want(slot):
            if slot in allowance.gripper:
                key: object = ("arm", slot)
            elif slot in allowance.fingers:
                key = ("nofinger", slot)
            else:
                key = slot
            mask[index[key]] = True
    if scene.held:
        h = scene.held
        if want("self"):
            mask[index[("held", h, "robot")]] = True
        if want("cell"):
            for cell_key in world.cell_keys:
                if cell_key not in allowance.held:
                    mask[index[("held", h, ("cell", cell_key))]] = True
        for slot in scene.slots():
            if want(slot) and slot not in allowance.held:
                mask[index[("held", h, slot)]] = True
    return mask


def _activate(world: CollisionWorld, gd: pin.GeometryData, mask: np.ndarray) -> None:
    n = len(world.names)
    cmap = np.zeros((n, n), dtype=bool)
    cmap[world.pair_first[mask], world.pair_second[mask]] = True
    gd.setActiveCollisionPairs(world.geometry, cmap, True)


def _fingers(world: CollisionWorld, scene: Scene) -> np.ndarray:
    return world.finger_closed[scene.held] if scene.held else world.finger_open


@dataclass(frozen=True)
class Query:
    """A prepared check: which pairs, which margins, where the fingers are.

    Attributes:
        mask: Active pairs.
        contact: Grasp/place move margins (else transit margins).
        fingers: Finger positions.
        key: Hashable identity of the query (for caches).
        held: The held part (0 = none).
    """

    mask: np.ndarray = field(repr=False)
    contact: bool
    fingers: np.ndarray = field(repr=False)
    key: tuple
    held: int = 0


def query(
    world: CollisionWorld,
    scene: Scene,
    contact: bool = False,
    allowance: Allowance = NO_ALLOWANCE,
    groups: Iterable[object] | None = None,
) -> Query:
    """Prepare a check of ``scene`` (see :func:`pair_mask`)."""
    mask = pair_mask(world, scene, allowance, groups)
    fingers = _fingers(world, scene)
    key = (contact, scene.held, np.packbits(mask).tobytes())
    return Query(mask, contact, fingers, key, scene.held)


def _geometry_data(data: CollisionData, world: CollisionWorld, q: Query) -> pin.GeometryData:
    gd = data.contact if q.contact else data.transit
    name = "contact" if q.contact else "transit"
    if data.active_key.get(name) != q.key:
        _activate(world, gd, q.mask)
        data.active_key[name] = q.key
    return gd


def _contact_at(
    world: CollisionWorld, gd: pin.GeometryData, mask: np.ndarray, fraction: float
) -> Contact:
    for k in np.flatnonzero(mask):
        if gd.collisionResults[int(k)].isCollision():
            return Contact(
                world.names[world.pair_first[k]], world.names[world.pair_second[k]], fraction
            )
    return Contact("?", "?", fraction)  # unreachable: computeCollisions reported one


def check_configuration(
    world: CollisionWorld, data: CollisionData, q_arm: np.ndarray, q: Query, name: bool = True
) -> Contact | None:
    """The first pair in collision (within its margin) at ``q_arm``, or None (``name``
    False: a contact with the pair unnamed, "?", which saves a second pass)."""
    gd = _geometry_data(data, world, q)
    full = world.kin.full_configuration(np.asarray(q_arm, float), q.fingers)
    if pin.computeCollisions(world.kin.model, data.model_data, world.geometry, gd, full, True):
        if not name:
            return Contact("?", "?", 0.0)
        pin.computeCollisions(world.kin.model, data.model_data, world.geometry, gd, full, False)
        return _contact_at(world, gd, q.mask, 0.0)
    return None


def _reach(world: CollisionWorld, data: CollisionData, q: Query, q_arm: np.ndarray) -> np.ndarray:
    """``r_j`` of the module docstring at ``q_arm``: per arm joint, the largest distance
    of the bodies it moves from its origin (robot, fingers as in ``q``, the held part)."""
    kin = world.kin
    md, gd = data.model_data, data.scratch
    full = kin.full_configuration(q_arm, q.fingers)
    pin.forwardKinematics(kin.model, md, full)
    pin.updateGeometryPlacements(kin.model, md, world.geometry, gd)
    held = world.held_geometry.get(q.held, -1)
    rows = np.array(
        [g not in world.held_geometry.values() or g == held for g in world.corner_geometry]
    )
    oMg = gd.oMg
    h = np.array([oMg[int(g)].homogeneous for g in world.corner_geometry[rows]])
    pts = np.einsum("kij,kcj->kci", h[:, :3, :3], world.corners[rows]) + h[:, None, :3, 3]
    origins = np.array(
        [md.oMi[kin.model.getJointId(n)].translation for n in kin.joint_names]
    )  # (dof, 3)
    # (dof, k): the farthest corner of each row from each joint's origin.
    far = np.max(np.linalg.norm(pts[None] - origins[:, None, None, :], axis=3), axis=2)
    sel = world.subtree_of_arm[:, rows]
    return np.asarray(np.max(np.where(sel, far, 0.0), axis=1), dtype=float)


def line_samples(
    world: CollisionWorld,
    data: CollisionData,
    qa: np.ndarray,
    qb: np.ndarray,
    q: Query,
    step: float,
) -> int:
    """Intervals the line ``qa -> qb`` is split into so that no point of a moving body
    (``q``'s held part and finger positions) travels more than ``step`` between two
    samples (the tight bound of the module docstring)."""
    return _intervals(joint_travel(world, data, qa, qb, q), step)


def _intervals(travel: np.ndarray, step: float) -> int:
    """Intervals for a line whose per-joint travel bounds are ``travel``."""
    return max(1, math.ceil(float(np.sum(travel)) / step - 1e-12))


def joint_travel(
    world: CollisionWorld, data: CollisionData, qa: np.ndarray, qb: np.ndarray, q: Query
) -> np.ndarray:
    """Per arm joint ``j``, ``|dq_j| * min(r_j + sum_{i>j} R_i |dq_i|, R_j)``: a bound of how
    far joint ``j`` alone moves any point it carries along the line (the terms of the
    module docstring's ``L``)."""
    dq = np.abs(np.asarray(qb, float) - np.asarray(qa, float))
    # sum_{i>j} R_i |dq_i|: what the distal joints add to r_j along the line.
    distal = np.concatenate([np.cumsum((world.radii * dq)[::-1])[::-1][1:], [0.0]])
    r = np.minimum(_reach(world, data, q, qa), _reach(world, data, q, qb))
    return np.asarray(dq * np.minimum(r + distal, world.radii), dtype=float)


def scan_line(
    world: CollisionWorld,
    data: CollisionData,
    qa: np.ndarray,
    qb: np.ndarray,
    q: Query,
    start: int = 0,
) -> tuple[int, int] | None:
    """The first sample index ``i >= start`` (of ``n`` intervals) at which the line
    ``qa -> qb`` collides, as ``(i, n)``; None if it is free from ``start`` on.

    Visits only the samples a pair could collide at (conservative advancement on the
    grid, :mod:`process_models.segment`); the answer is that of checking every sample
    (:func:`scan_line_every_sample`)."""
    qa = np.asarray(qa, float)
    qb = np.asarray(qb, float)
    travel = joint_travel(world, data, qa, qb, q)
    n = _intervals(travel, CONTACT_STEP_M if q.contact else STEP_M)
    gd = _geometry_data(data, world, q)
    margins = data.margins["contact" if q.contact else "transit"]
    i = scan_segment(world, data, gd, margins, q.mask, q.fingers, qa, qb, n, travel, start)
    return None if i is None else (i, n)


def line_free(
    world: CollisionWorld, data: CollisionData, qa: np.ndarray, qb: np.ndarray, q: Query
) -> bool:
    """Whether the line ``qa -> qb`` is free: the answer of :func:`scan_line` (None), got
    sooner on a colliding line. A planner's extension usually ends inside the obstacle
    it hits, or passes it halfway: the end sample and the middle one of the same grid are
    checked first (one configuration check each, a fraction of a scan)."""
    qa = np.asarray(qa, float)
    qb = np.asarray(qb, float)
    travel = joint_travel(world, data, qa, qb, q)
    n = _intervals(travel, CONTACT_STEP_M if q.contact else STEP_M)
    delta = qb - qa
    for i in dict.fromkeys((n, n // 2)):
        if check_configuration(world, data, qa + delta * (i / n), q, name=False) is not None:
            return False
    gd = _geometry_data(data, world, q)
    margins = data.margins["contact" if q.contact else "transit"]
    return scan_segment(world, data, gd, margins, q.mask, q.fingers, qa, qb, n, travel) is None


def scan_line_every_sample(
    world: CollisionWorld,
    data: CollisionData,
    qa: np.ndarray,
    qb: np.ndarray,
    q: Query,
    start: int = 0,
) -> tuple[int, int] | None:
    """:func:`scan_line` by checking every sample (the reference it must agree with)."""
    qa = np.asarray(qa, float)
    qb = np.asarray(qb, float)
    n = line_samples(world, data, qa, qb, q, CONTACT_STEP_M if q.contact else STEP_M)
    gd = _geometry_data(data, world, q)
    model, md, geom = world.kin.model, data.model_data, world.geometry
    full = world.kin.full_configuration(qa, q.fingers)
    arm = world.kin.arm_q
    delta = qb - qa
    for i in range(start, n + 1):
        full[arm] = qa + delta * (i / n)
        if pin.computeCollisions(model, md, geom, gd, full, True):
            return i, n
    return None


def check_line(
    world: CollisionWorld, data: CollisionData, qa: np.ndarray, qb: np.ndarray, q: Query
) -> Contact | None:
    """The first collision on the joint-space line ``qa -> qb`` at the resolution of
    the module docstring (both ends included), or None."""
    found = scan_line(world, data, qa, qb, q)
    if found is None:
        return None
    i, n = found
    qa = np.asarray(qa, float)
    hit = check_configuration(world, data, qa + (np.asarray(qb, float) - qa) * (i / n), q)
    return Contact(hit.first, hit.second, i / n) if hit is not None else Contact("?", "?", i / n)


def min_distance(
    world: CollisionWorld, data: CollisionData, q_arm: np.ndarray, q: Query
) -> tuple[float, int]:
    """Smallest distance [m] over the active pairs at ``q_arm`` and that pair's index
    (``inf, -1`` when no pair is active)."""
    if not q.mask.any():
        return math.inf, -1
    gd = _geometry_data(data, world, q)
    full = world.kin.full_configuration(np.asarray(q_arm, float), q.fingers)
    # computeDistances visits the active pairs only and returns the closest one.
    k = int(pin.computeDistances(world.kin.model, data.model_data, world.geometry, gd, full))
    return float(gd.distanceResults[k].min_distance), k


def pair_names(world: CollisionWorld, k: int) -> tuple[str, str]:
    """The two body names of pair ``k``."""
    return world.names[world.pair_first[k]], world.names[world.pair_second[k]]
