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

Grasp and place moves (``contact=True``) are checked with a finer step
(:data:`CONTACT_STEP_M`) and without the clearance: they must not touch anything except
the contacts the move is for (:class:`Allowance`), but they come close to the belt and
the parts below by design.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from process_models.cell import Box, CellLayout
from process_models.kinematics import Kinematics, pose_from_xyz_rpy
from sbc.kernel.errors import CellError

#: Largest travel [m] of any body point between two checked samples of a transit move.
STEP_M = 0.01
#: ... of a grasp or place move (they pass the belt and the stack within millimetres:
#: the Panda's finger tips end 4.5 mm above the surface at the default grasp height).
CONTACT_STEP_M = 0.004
#: A start within this distance [rad] per joint of a checked configuration counts as it
#: (PyBullet settles every segment end to 1e-4 rad).
SNAP_TOL_RAD = 1e-4

Slot = tuple  # ("tl", k, part) | ("mount", part)


@dataclass(frozen=True)
class Scene:
    """The movable contents of the cell.

    Attributes:
        belt: Part on each TL 1..c (0 = empty).
        mounted: Parts mounted at the station.
        held: The part in the gripper (0 = none).
    """

    belt: tuple[int, ...]
    mounted: frozenset[int] = frozenset()
    held: int = 0

    def slots(self) -> tuple[Slot, ...]:
        """The occupied slots, in a fixed order."""
        tl = tuple(("tl", k, p) for k, p in enumerate(self.belt, start=1) if p > 0)
        return tl + tuple(("mount", p) for p in sorted(self.mounted))


@dataclass(frozen=True)
class Allowance:
    """Contacts a grasp or place move is for.

    Attributes:
        gripper: Slots the gripper may touch (the part it is about to grasp or has just
            released).
        held: Bodies the held part may touch: ``"belt"``, ``"station"`` or slots (the
            support it is lifted from or set down on).
    """

    gripper: frozenset[Slot] = frozenset()
    held: frozenset[object] = frozenset()


NO_ALLOWANCE = Allowance()


@dataclass(frozen=True)
class Contact:
    """A collision found on a checked motion.

    Attributes:
        first: Name of one body (a robot link or ``part P (held)``).
        second: Name of the other body.
        fraction: Where on the motion, 0 (start) .. 1 (end).
    """

    first: str
    second: str
    fraction: float

    def __str__(self) -> str:
        return f"{self.first} - {self.second}"


@dataclass(frozen=True, eq=False)
class CollisionWorld:
    """The constant collision model of one cell (see the module docstring).

    Build with :func:`build_world`.

    Attributes:
        kin: The robot's kinematics (its ``model`` drives the geometry placements).
        geometry: Robot geometries followed by the cell's bodies and slots.
        names: Body name of each geometry (links by their URDF link name).
        pair_first: First geometry of each collision pair.
        pair_second: Second geometry of each collision pair.
        pair_group: Group key of each pair: ``"self"``, ``"cell"`` or a slot; held-part
            pairs are ``("held", part, other)`` with ``other`` one of those.
        pair_kind: Per pair, ``"self"`` (both bodies move) or ``"cell"``.
        pair_gripper: Per pair, whether its robot body moves with the gripper.
        group_index: Pair indices per group: ``"self"``, ``"cell"``, each slot, each
            slot without the gripper's pairs (``("arm", slot)``), and per held part
            ``("held", part, other)``.
        pair_scene_group: Per pair, the group a query restricted by ``groups`` counts it
            in (``"self"``, ``"cell"`` or a slot).
        corners: Bounding-box corners (local) of every moving geometry, (k, 8, 3).
        corner_geometry: The geometry index of each row of ``corners``.
        subtree_of_arm: Per arm joint, which rows of ``corners`` it moves.
        held_geometry: Part -> geometry index of the held part.
        cell_keys: Keys of the static bodies (``"table"``, ..., ``("obstacle", name)``).
        radii: ``R_j`` per arm joint (see the module docstring).
        clearance_m: The layout's clearance.
        snap_slack_m: How far a start snapped by :data:`SNAP_TOL_RAD` moves any point.
        finger_open: Finger positions while nothing is held.
        finger_closed: Per part, finger positions while holding it.
        source: The layout, for messages.
    """

    kin: Kinematics = field(repr=False)
    geometry: pin.GeometryModel = field(repr=False)
    names: tuple[str, ...]
    pair_first: np.ndarray
    pair_second: np.ndarray
    pair_group: tuple[object, ...]
    pair_kind: tuple[str, ...]
    pair_gripper: np.ndarray
    radii: np.ndarray
    clearance_m: float
    snap_slack_m: float
    group_index: dict[object, np.ndarray] = field(repr=False)
    pair_scene_group: tuple[object, ...] = field(repr=False)
    corners: np.ndarray = field(repr=False)
    corner_geometry: np.ndarray = field(repr=False)
    subtree_of_arm: np.ndarray = field(repr=False)
    held_geometry: dict[int, int] = field(repr=False)
    cell_keys: tuple[object, ...]
    finger_open: np.ndarray
    finger_closed: dict[int, np.ndarray]
    source: str

    @property
    def n_pairs(self) -> int:
        """Number of collision pairs in the model."""
        return len(self.pair_group)

    def path_length_bound(self, qa: np.ndarray, qb: np.ndarray) -> float:
        """Upper bound [m] of how far any body point travels on the line ``qa -> qb``."""
        return float(np.dot(self.radii, np.abs(np.asarray(qb) - np.asarray(qa))))

    def samples(self, qa: np.ndarray, qb: np.ndarray, step: float) -> int:
        """Intervals the line ``qa -> qb`` is split into for a travel <= ``step`` by the
        configuration-independent bound (see :func:`line_samples` for the tight one)."""
        return max(1, math.ceil(self.path_length_bound(qa, qb) / step - 1e-12))


@dataclass(eq=False)
class CollisionData:
    """Workspace of :class:`CollisionWorld` queries: pinocchio data, one geometry data
    per margin set (``transit``, ``contact``) and one for placements only (``scratch``).
    Create with :func:`create_data`."""

    model_data: pin.Data
    transit: pin.GeometryData
    contact: pin.GeometryData
    scratch: pin.GeometryData
    active_key: dict[str, object] = field(default_factory=dict)


def _convex(geometry: coal.CollisionGeometry) -> coal.CollisionGeometry:
    """A mesh's convex hull (contains it; GJK on it is fast), other shapes as they are."""
    if isinstance(geometry, coal.BVHModelBase):
        geometry.buildConvexHull(True, "Qt")
        return geometry.convex
    return geometry


def _aabb_radius(obj: pin.GeometryObject) -> float:
    """Largest distance from the parent joint's origin to the object's bounding box."""
    geo = obj.geometry
    geo.computeLocalAABB()
    lo, hi = np.asarray(geo.aabb_local.min_), np.asarray(geo.aabb_local.max_)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    pts = corners @ obj.placement.rotation.T + obj.placement.translation
    return float(np.max(np.linalg.norm(pts, axis=1)))


def _box_object(
    name: str, center: np.ndarray, rotation: np.ndarray, size: Iterable[float]
) -> pin.GeometryObject:
    sx, sy, sz = (float(v) for v in size)
    return pin.GeometryObject(
        name, 0, pin.SE3(rotation, np.asarray(center, float)), coal.Box(sx, sy, sz)
    )


def _yaw(box: Box) -> np.ndarray:
    return pose_from_xyz_rpy((0.0, 0.0, 0.0), (0.0, 0.0, box.yaw_rad))[:3, :3]


def build_world(
    kin: Kinematics,
    srdf_path: Path | None,
    layout: CellLayout,
    finger_open: tuple[float, ...],
    finger_closed: tuple[float, ...],
    grasp_offsets: dict[int, np.ndarray],
) -> CollisionWorld:
    """The collision world of ``layout`` for the robot ``kin``.

    Args:
        kin: The robot, mounted at the layout's base pose.
        srdf_path: SRDF with the disabled self-collision pairs (None: none disabled).
        layout: The cell layout (table, belt, station, obstacles, TLs, parts).
        finger_open: Finger positions while nothing is held.
        finger_closed: Finger positions when fully closed (holding clamps to a part).
        grasp_offsets: Per part, the 4x4 pose of the held part in the TCP frame.

    Raises:
        CellError: if the SRDF cannot be applied.
    """
    model = kin.model
    geometry = kin.geometry.copy()
    for obj in geometry.geometryObjects:
        obj.geometry = _convex(obj.geometry)
    n_robot = len(geometry.geometryObjects)
    names: list[str] = [model.frames[o.parentFrame].name for o in geometry.geometryObjects]
    geometry.addAllCollisionPairs()
    if srdf_path is not None:
        try:
            pin.removeCollisionPairs(model, geometry, str(srdf_path))
        except (ValueError, RuntimeError) as exc:
            raise CellError(f"{srdf_path}: cannot apply the SRDF ({exc})") from None
    self_pairs = [(int(p.first), int(p.second)) for p in geometry.collisionPairs]
    geometry.removeAllCollisionPairs()

    # Robot bodies: those fixed to the base stand on the table (never checked against the
    # cell); those moving with the last arm joint or a finger form the gripper.
    last = kin.last_joint
    subtree = set(model.subtrees[last])
    moving = [i for i in range(n_robot) if geometry.geometryObjects[i].parentJoint != 0]
    gripper = {i for i in moving if geometry.geometryObjects[i].parentJoint in subtree}

    def add(obj: pin.GeometryObject, name: str) -> int:
        names.append(name)
        return int(geometry.addGeometryObject(obj))

    cell: dict[object, int] = {}
    for key, box in (("table", layout.table), ("belt", layout.belt), ("station", layout.station)):
        cell[key] = add(_box_object(key, np.array(box.center_xyz_m), _yaw(box), box.size_m), key)
    for ob in layout.obstacles:
        pose = ob.pose
        cell[("obstacle", ob.name)] = add(
            _box_object(f"obstacle {ob.name}", pose[:3, 3], pose[:3, :3], ob.size_m),
            f"obstacle {ob.name!r}",
        )
    n_parts = len(layout.parts)
    slots: dict[Slot, int] = {}
    for k in range(1, layout.tls + 1):
        for p in range(1, n_parts + 1):
            c = np.array(layout.tl_part_center_m(k, p))
            slots[("tl", k, p)] = add(
                _box_object(f"tl{k}_part{p}", c, np.eye(3), layout.part_geometry(p).size_m),
                f"part {p} on TL {k}",
            )
    for p in range(1, n_parts + 1):
        c = np.array(layout.mount_part_center_m(p))
        slots[("mount", p)] = add(
            _box_object(f"mount_part{p}", c, np.eye(3), layout.part_geometry(p).size_m),
            f"part {p} (mounted)",
        )
    tcp_in_joint = model.frames[kin.tcp_frame].placement
    held: dict[int, int] = {}
    for p in range(1, n_parts + 1):
        sx, sy, sz = layout.part_geometry(p).size_m
        placement = tcp_in_joint * pin.SE3(np.asarray(grasp_offsets[p], float))
        obj = pin.GeometryObject(f"held_part{p}", last, placement, coal.Box(sx, sy, sz))
        held[p] = add(obj, f"part {p} (held)")

    firsts: list[int] = []
    seconds: list[int] = []
    groups: list[object] = []
    kinds: list[str] = []
    grips: list[bool] = []

    def pair(a: int, b: int, group: object, kind: str, grip: bool) -> None:
        lo, hi = min(a, b), max(a, b)
        geometry.addCollisionPair(pin.CollisionPair(lo, hi))
        firsts.append(lo)
        seconds.append(hi)
        groups.append(group)
        kinds.append(kind)
        grips.append(grip)

    for a, b in self_pairs:
        pair(a, b, "self", "self", False)
    for i in moving:
        for key, j in cell.items():
            pair(i, j, ("cell", key), "cell", i in gripper)
        for slot, j in slots.items():
            pair(i, j, slot, "cell", i in gripper)
    for p, h in held.items():
        for key, j in cell.items():
            pair(h, j, ("held", p, ("cell", key)), "cell", False)
        for slot, j in slots.items():
            pair(h, j, ("held", p, slot), "cell", False)
        for i in range(n_robot):
            if i not in gripper:
                pair(h, i, ("held", p, "robot"), "self", False)

    # R_j: bound of every body point's distance from joint j (module docstring).
    own: dict[int, float] = {}
    for obj in geometry.geometryObjects:
        j = int(obj.parentJoint)
        own[j] = max(own.get(j, 0.0), _aabb_radius(obj))
    reach: dict[int, float] = {}
    for j in range(model.njoints - 1, 0, -1):
        r = own.get(j, 0.0)
        for c in range(j + 1, model.njoints):
            if model.parents[c] == j:
                travel = 0.0
                if model.joints[c].shortname().startswith("JointModelP"):
                    idx = model.joints[c].idx_q
                    travel = float(
                        max(abs(model.lowerPositionLimit[idx]), abs(model.upperPositionLimit[idx]))
                    )
                r = max(
                    r,
                    float(np.linalg.norm(model.jointPlacements[c].translation)) + travel + reach[c],
                )
        reach[j] = r
    radii = np.array([reach[model.getJointId(n)] for n in kin.joint_names])
    opened = np.asarray(finger_open, float)
    closed = np.asarray(finger_closed, float)
    closes = {}
    for p in range(1, n_parts + 1):
        width = float(min(layout.part_geometry(p).size_m[:2]))
        closes[p] = np.clip(
            np.full_like(opened, width / 2), np.minimum(closed, opened), np.maximum(closed, opened)
        )
    index: dict[object, list[int]] = {}
    for k, group in enumerate(groups):
        if group == "self":
            index.setdefault("self", []).append(k)
        elif group[0] == "cell":
            index.setdefault("cell", []).append(k)
        elif group[0] == "held":
            index.setdefault(group, []).append(k)
        else:
            index.setdefault(group, []).append(k)
            if not grips[k]:
                index.setdefault(("arm", group), []).append(k)
    for slot in slots:
        index.setdefault(("arm", slot), [])
    # The scene group each pair reports to (for caches per group): the robot against
    # itself, the static cell, or one slot; held-part pairs count with their other body.
    scene_groups: list[object] = []
    for group in groups:
        other = group[2] if isinstance(group, tuple) and group[0] == "held" else group
        if other in ("self", "robot"):
            scene_groups.append("self")
        elif isinstance(other, tuple) and other[0] == "cell":
            scene_groups.append("cell")
        else:
            scene_groups.append(other)
    # Bounding-box corners of the moving bodies, for the tight travel bound.
    movers = [i for i, o in enumerate(geometry.geometryObjects) if o.parentJoint != 0]
    corner_rows = []
    for i in movers:
        geo = geometry.geometryObjects[i].geometry
        geo.computeLocalAABB()
        lo, hi = np.asarray(geo.aabb_local.min_), np.asarray(geo.aabb_local.max_)
        corner_rows.append(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
    arm_ids = [model.getJointId(n) for n in kin.joint_names]
    subtree_rows = np.array(
        [
            [geometry.geometryObjects[i].parentJoint in set(model.subtrees[j]) for i in movers]
            for j in arm_ids
        ],
        dtype=bool,
    )
    return CollisionWorld(
        kin=kin,
        geometry=geometry,
        names=tuple(names),
        pair_first=np.array(firsts, dtype=int),
        pair_second=np.array(seconds, dtype=int),
        pair_group=tuple(groups),
        pair_kind=tuple(kinds),
        pair_gripper=np.array(grips, dtype=bool),
        radii=radii,
        clearance_m=float(layout.clearance_m),
        snap_slack_m=float(np.sum(radii)) * SNAP_TOL_RAD,
        group_index={k: np.array(v, dtype=int) for k, v in index.items()},
        pair_scene_group=tuple(scene_groups),
        corners=np.array(corner_rows),
        corner_geometry=np.array(movers, dtype=int),
        subtree_of_arm=subtree_rows,
        held_geometry=dict(held),
        cell_keys=tuple(cell),
        finger_open=opened,
        finger_closed=closes,
        source=str(layout.source),
    )


def create_data(world: CollisionWorld) -> CollisionData:
    """A workspace with the security margins of transit and of grasp/place moves."""
    transit = pin.GeometryData(world.geometry)
    contact = pin.GeometryData(world.geometry)
    slack = world.snap_slack_m
    for k, kind in enumerate(world.pair_kind):
        if kind == "self":
            transit.collisionRequests[k].security_margin = STEP_M + slack
            contact.collisionRequests[k].security_margin = CONTACT_STEP_M + slack
        else:
            transit.collisionRequests[k].security_margin = world.clearance_m + STEP_M / 2 + slack
            contact.collisionRequests[k].security_margin = CONTACT_STEP_M / 2 + slack
    for gd in (transit, contact):
        for req in gd.collisionRequests:
            req.num_max_contacts = 1
    return CollisionData(
        world.kin.create_data(), transit, contact, pin.GeometryData(world.geometry)
    )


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
            key = ("arm", slot) if slot in allowance.gripper else slot
            mask[index[key]] = True
    if scene.held:
        h = scene.held
        if want("self"):
            mask[index[("held", h, "robot")]] = True
        if want("cell"):
            for key in world.cell_keys:
                if key not in allowance.held:
                    mask[index[("held", h, ("cell", key))]] = True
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
    world: CollisionWorld, data: CollisionData, q_arm: np.ndarray, q: Query
) -> Contact | None:
    """The first pair in collision (within its margin) at ``q_arm``, or None."""
    gd = _geometry_data(data, world, q)
    full = world.kin.full_configuration(np.asarray(q_arm, float), q.fingers)
    if pin.computeCollisions(world.kin.model, data.model_data, world.geometry, gd, full, True):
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
    pts = np.empty(world.corners.shape)
    for r, g in enumerate(world.corner_geometry):
        if rows[r]:
            m = gd.oMg[int(g)]
            pts[r] = world.corners[r] @ m.rotation.T + m.translation
    out = np.zeros(kin.dof)
    for j, jid in enumerate(kin.model.getJointId(n) for n in kin.joint_names):
        sel = world.subtree_of_arm[j] & rows
        origin = md.oMi[jid].translation
        out[j] = float(np.max(np.linalg.norm(pts[sel] - origin, axis=2)))
    return out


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
    dq = np.abs(np.asarray(qb, float) - np.asarray(qa, float))
    # sum_{i>j} R_i |dq_i|: what the distal joints add to r_j along the line.
    distal = np.concatenate([np.cumsum((world.radii * dq)[::-1])[::-1][1:], [0.0]])
    r = np.minimum(_reach(world, data, q, qa), _reach(world, data, q, qb))
    bound = float(np.dot(dq, np.minimum(r + distal, world.radii)))
    return max(1, math.ceil(bound / step - 1e-12))


def scan_line(
    world: CollisionWorld,
    data: CollisionData,
    qa: np.ndarray,
    qb: np.ndarray,
    q: Query,
    start: int = 0,
) -> tuple[int, int] | None:
    """The first sample index ``i >= start`` (of ``n`` intervals) at which the line
    ``qa -> qb`` collides, as ``(i, n)``; None if it is free from ``start`` on."""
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
