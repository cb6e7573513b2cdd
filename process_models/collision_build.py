"""Building the collision world of a cell (:func:`build_world`), step by step: the
robot's convex geometry and its self-collision pairs, the cell's bodies and slots, the
collision pairs and their groups, and the bounds of the resolution (the ``R_j`` and
bounding-box corners of :mod:`process_models.collision`'s module docstring).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from process_models.cell import Box, CellLayout
from process_models.collision_world import SNAP_TOL_RAD, CollisionWorld, PairGroup, Slot
from process_models.kinematics import Kinematics, pose_from_xyz_rpy
from sbc.kernel.errors import CellError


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
    geometry, names, self_pairs = _robot_geometry(kin, srdf_path)
    n_robot = len(names)
    moving, gripper, fingers = _robot_bodies(kin, geometry, n_robot)
    bodies = _cell_bodies(kin, geometry, names, layout, grasp_offsets)
    pairs = _collision_pairs(geometry, self_pairs, moving, gripper, fingers, bodies, n_robot)
    radii = _joint_radii(kin, geometry)
    opened, closes = _finger_positions(layout, finger_open, finger_closed)
    corners, movers, subtree_rows = _moving_corners(kin, geometry)
    return CollisionWorld(
        kin=kin,
        geometry=geometry,
        names=tuple(names),
        pair_first=np.array(pairs.firsts, dtype=int),
        pair_second=np.array(pairs.seconds, dtype=int),
        pair_group=tuple(pairs.groups),
        pair_kind=tuple(pairs.kinds),
        pair_gripper=np.array(pairs.grips, dtype=bool),
        radii=radii,
        clearance_m=float(layout.clearance_m),
        snap_slack_m=float(np.sum(radii)) * SNAP_TOL_RAD,
        group_index=_group_index(pairs, bodies.slots),
        pair_scene_group=_scene_groups(pairs.groups),
        corners=corners,
        corner_geometry=movers,
        subtree_of_arm=subtree_rows,
        held_geometry=dict(bodies.held),
        cell_keys=tuple(bodies.cell),
        finger_open=opened,
        finger_closed=closes,
        source=str(layout.source),
    )


def _robot_geometry(
    kin: Kinematics, srdf_path: Path | None
) -> tuple[pin.GeometryModel, list[str], list[tuple[int, int]]]:
    """A copy of the robot's collision geometry (meshes as convex hulls), the body name of
    each geometry (its link), and the self-collision pairs the SRDF leaves enabled.

    Raises:
        CellError: if the SRDF cannot be applied.
    """
    model = kin.model
    geometry = kin.geometry.copy()
    for obj in geometry.geometryObjects:
        obj.geometry = _convex(obj.geometry)
    names: list[str] = [model.frames[o.parentFrame].name for o in geometry.geometryObjects]
    geometry.addAllCollisionPairs()
    if srdf_path is not None:
        try:
            pin.removeCollisionPairs(model, geometry, str(srdf_path))
        except (ValueError, RuntimeError) as exc:
            raise CellError(f"{srdf_path}: cannot apply the SRDF ({exc})") from None
    self_pairs = [(int(p.first), int(p.second)) for p in geometry.collisionPairs]
    geometry.removeAllCollisionPairs()
    return geometry, names, self_pairs


def _robot_bodies(
    kin: Kinematics, geometry: pin.GeometryModel, n_robot: int
) -> tuple[list[int], set[int], set[int]]:
    """The robot geometries that move (those fixed to the base stand on the table and are
    never checked against the cell), those of them that move with the last arm joint
    or a finger (the gripper), and the fingers (the geometries a finger joint moves; the
    whole gripper for a robot without finger joints)."""
    model = kin.model
    subtree = set(model.subtrees[kin.last_joint])
    moving = [i for i in range(n_robot) if geometry.geometryObjects[i].parentJoint != 0]
    gripper = {i for i in moving if geometry.geometryObjects[i].parentJoint in subtree}
    finger_q = {int(v) for v in kin.finger_q}
    finger_joints = {j for j in range(1, model.njoints) if model.joints[j].idx_q in finger_q}
    fingers = {i for i in gripper if geometry.geometryObjects[i].parentJoint in finger_joints}
    return moving, gripper, fingers or set(gripper)


@dataclass
class _Bodies:
    """Geometry indices of the cell's bodies: the static ones (``"table"``, ``"belt"``,
    ``"station"``, ``("obstacle", name)``), the slots, and each part held."""

    cell: dict[object, int] = field(default_factory=dict)
    slots: dict[Slot, int] = field(default_factory=dict)
    held: dict[int, int] = field(default_factory=dict)


def _cell_bodies(
    kin: Kinematics,
    geometry: pin.GeometryModel,
    names: list[str],
    layout: CellLayout,
    grasp_offsets: dict[int, np.ndarray],
) -> _Bodies:
    """Add the cell's bodies to ``geometry`` (and their names to ``names``): the static
    boxes, a slot for each part on each TL and at its mount pose, and each part held in
    the gripper (attached to the last arm joint at its grasp offset)."""
    bodies = _Bodies()

    def add(obj: pin.GeometryObject, name: str) -> int:
        names.append(name)
        return int(geometry.addGeometryObject(obj))

    for key, box in (("table", layout.table), ("belt", layout.belt), ("station", layout.station)):
        bodies.cell[key] = add(
            _box_object(key, np.array(box.center_xyz_m), _yaw(box), box.size_m), key
        )
    for ob in layout.obstacles:
        pose = ob.pose
        bodies.cell[("obstacle", ob.name)] = add(
            _box_object(f"obstacle {ob.name}", pose[:3, 3], pose[:3, :3], ob.size_m),
            f"obstacle {ob.name!r}",
        )
    n_parts = len(layout.parts)
    for k in range(1, layout.tls + 1):
        for p in range(1, n_parts + 1):
            c = np.array(layout.tl_part_center_m(k, p))
            bodies.slots[("tl", k, p)] = add(
                _box_object(f"tl{k}_part{p}", c, np.eye(3), layout.part_geometry(p).size_m),
                f"part {p} on TL {k}",
            )
    for p in range(1, n_parts + 1):
        c = np.array(layout.mount_part_center_m(p))
        bodies.slots[("mount", p)] = add(
            _box_object(f"mount_part{p}", c, np.eye(3), layout.part_geometry(p).size_m),
            f"part {p} (mounted)",
        )
    tcp_in_joint = kin.model.frames[kin.tcp_frame].placement
    for p in range(1, n_parts + 1):
        sx, sy, sz = layout.part_geometry(p).size_m
        placement = tcp_in_joint * pin.SE3(np.asarray(grasp_offsets[p], float))
        obj = pin.GeometryObject(f"held_part{p}", kin.last_joint, placement, coal.Box(sx, sy, sz))
        bodies.held[p] = add(obj, f"part {p} (held)")
    return bodies


@dataclass
class _Pairs:
    """The collision pairs as they are added: per pair its two geometries (ascending), its
    group key, its kind (``"self"``: both bodies move, ``"cell"``), whether its robot
    body moves with the gripper and whether it is a finger."""

    firsts: list[int] = field(default_factory=list)
    seconds: list[int] = field(default_factory=list)
    groups: list[PairGroup] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)
    grips: list[bool] = field(default_factory=list)
    fingers: list[bool] = field(default_factory=list)


def _collision_pairs(
    geometry: pin.GeometryModel,
    self_pairs: list[tuple[int, int]],
    moving: list[int],
    gripper: set[int],
    fingers: set[int],
    bodies: _Bodies,
    n_robot: int,
) -> _Pairs:
    """Add every collision pair to ``geometry``: the robot against itself, its moving
    bodies against the cell and the slots, and each held part against the cell, the
    slots and the arm (not the gripper: their contact is the grasp)."""
    pairs = _Pairs()

    def pair(a: int, b: int, group: PairGroup, kind: str, grip: bool) -> None:
        pairs.fingers.append(grip and (a in fingers or b in fingers))
        lo, hi = min(a, b), max(a, b)
        geometry.addCollisionPair(pin.CollisionPair(lo, hi))
        pairs.firsts.append(lo)
        pairs.seconds.append(hi)
        pairs.groups.append(group)
        pairs.kinds.append(kind)
        pairs.grips.append(grip)

    for a, b in self_pairs:
        pair(a, b, "self", "self", False)
    for i in moving:
        for key, j in bodies.cell.items():
            pair(i, j, ("cell", key), "cell", i in gripper)
        for slot, j in bodies.slots.items():
            pair(i, j, slot, "cell", i in gripper)
    for p, h in bodies.held.items():
        for key, j in bodies.cell.items():
            pair(h, j, ("held", p, ("cell", key)), "cell", False)
        for slot, j in bodies.slots.items():
            pair(h, j, ("held", p, slot), "cell", False)
        for i in range(n_robot):
            if i not in gripper:
                pair(h, i, ("held", p, "robot"), "self", False)
    return pairs


def _joint_radii(kin: Kinematics, geometry: pin.GeometryModel) -> np.ndarray:
    """``R_j`` per arm joint: a bound of every body point's distance from joint j over
    every configuration (:mod:`process_models.collision`'s module docstring)."""
    model = kin.model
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
    return np.array([reach[model.getJointId(n)] for n in kin.joint_names])


def _finger_positions(
    layout: CellLayout, finger_open: tuple[float, ...], finger_closed: tuple[float, ...]
) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """Finger positions while nothing is held, and per part while holding it (closed onto
    its faces, within the fingers' range)."""
    opened = np.asarray(finger_open, float)
    closed = np.asarray(finger_closed, float)
    closes = {}
    for p in range(1, len(layout.parts) + 1):
        width = float(min(layout.part_geometry(p).size_m[:2]))
        closes[p] = np.clip(
            np.full_like(opened, width / 2), np.minimum(closed, opened), np.maximum(closed, opened)
        )
    return opened, closes


def _group_index(pairs: _Pairs, slots: Iterable[Slot]) -> dict[object, np.ndarray]:
    """Pair indices per group: ``"self"``, ``"cell"``, each slot, each slot without the
    gripper's pairs (``("arm", slot)``) and without the fingers' (``("nofinger", slot)``),
    and per held part ``("held", part, other)``."""
    index: dict[object, list[int]] = {}
    for k, group in enumerate(pairs.groups):
        if group == "self":
            index.setdefault("self", []).append(k)
        elif group[0] == "cell":
            index.setdefault("cell", []).append(k)
        elif group[0] == "held":
            index.setdefault(group, []).append(k)
        else:
            index.setdefault(group, []).append(k)
            if not pairs.grips[k]:
                index.setdefault(("arm", group), []).append(k)
            if not pairs.fingers[k]:
                index.setdefault(("nofinger", group), []).append(k)
    for slot in slots:
        index.setdefault(("arm", slot), [])
        index.setdefault(("nofinger", slot), [])
    return {k: np.array(v, dtype=int) for k, v in index.items()}


def _scene_groups(groups: list[PairGroup]) -> tuple[object, ...]:
    """The scene group each pair reports to (for caches per group): the robot against
    itself, the static cell, or one slot; held-part pairs count with their other body."""
    scene_groups: list[object] = []
    for group in groups:
        other = group[2] if isinstance(group, tuple) and group[0] == "held" else group
        if other in ("self", "robot"):
            scene_groups.append("self")
        elif isinstance(other, tuple) and other[0] == "cell":
            scene_groups.append("cell")
        else:
            scene_groups.append(other)
    return tuple(scene_groups)


def _moving_corners(
    kin: Kinematics, geometry: pin.GeometryModel
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bounding-box corners (local) of the moving geometries, for the tight travel bound:
    ``(corners (k, 8, 3), the geometry of each row, per arm joint the rows it moves)``."""
    model = kin.model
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
    return np.array(corner_rows), np.array(movers, dtype=int), subtree_rows
