"""The cell layout's data types: boxes, part geometry, and :class:`CellLayout`.

Coordinates are metres in the world frame (z up); poses are 4x4 TCP grasp poses with the
tool pointing down (TCP z axis = -world z). Loading lives in :mod:`process_models.layout`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from process_models.kinematics import pose_from_xyz_rpy
from sbc.kernel.errors import CellError
from sbc.kernel.product import Product

Vec3 = tuple[float, float, float]
Rgba = tuple[float, float, float, float]


def vec3(values: Iterable[float]) -> Vec3:
    """Three values as a :data:`Vec3` (the values as they are)."""
    x, y, z = values
    return (x, y, z)


def rgba4(values: Iterable[float]) -> Rgba:
    """Four values as an :data:`Rgba` (the values as they are)."""
    r, g, b, a = values
    return (r, g, b, a)


@dataclass(frozen=True)
class Box:
    """A box primitive for the simulated scene.

    Attributes:
        center_xyz_m: Centre of the box in the world.
        size_m: Full extents along its x, y, z axes.
        yaw_rad: Rotation about world z.
        rgba: Colour.
    """

    center_xyz_m: Vec3
    size_m: Vec3
    yaw_rad: float
    rgba: Rgba

    @property
    def top_z_m(self) -> float:
        """Height of the top surface."""
        return self.center_xyz_m[2] + self.size_m[2] / 2


@dataclass(frozen=True)
class Obstacle:
    """A static box of the cell the robot must keep clear of (``[[obstacles]]``).

    Attributes:
        name: Name used in messages (``obstacle 'NAME'``).
        center_xyz_m: Centre of the box in the world.
        size_m: Full extents along its own x, y, z axes.
        rpy_rad: Its orientation as roll-pitch-yaw (R = Rz Ry Rx).
        rgba: Colour.
    """

    name: str
    center_xyz_m: Vec3
    size_m: Vec3
    rpy_rad: Vec3
    rgba: Rgba

    @property
    def pose(self) -> np.ndarray:
        """4x4 world pose of the box centre."""
        return pose_from_xyz_rpy(self.center_xyz_m, self.rpy_rad)


@dataclass(frozen=True)
class PartGeometry:
    """Simulation geometry of one part: a box of ``size_m`` with colour ``rgba``; a tall
    part may be grasped higher than the layout's ``grasp_height_m`` (``grasp_height_m``
    here, None: the layout's)."""

    number: int
    size_m: Vec3
    rgba: Rgba
    grasp_height_m: float | None = None

    @property
    def height_m(self) -> float:
        """Extent along z."""
        return self.size_m[2]


@dataclass(frozen=True)
class CellLayout:
    """Where everything is in the cell, for a given product and number of TLs.

    Attributes:
        source: File the layout was read from.
        tls: Number of transfer locations c.
        robot_base_xyz_m: Robot base position (overrides the robot file's base pose).
        robot_base_rpy_rad: Robot base orientation.
        table: The table box (its top carries robot, belt and station).
        belt: The belt box, long enough for every TL.
        belt_direction: Unit vector in which parts travel (TL1 -> TLc).
        tl_positions_m: Per TL, the point on the belt surface under a part's centre.
        station: The assembly station box; the module is built on its top centre.
        approach_height_m: Height of the taught points above grasp poses.
        grasp_height_m: Height of the TCP above a part's bottom face when grasping (a
            part's own ``grasp_height_m`` replaces it).
        grasp_yaw_rad: Rotation of the grasp about world z (0: TCP x = world x).
        approach_waypoints: IK waypoints between a taught point and its grasp pose, so
            that the vertical approach and retreat stay close to a straight line.
        parts: Geometry of parts 1..n, index p - 1.
        mount_order: A topological order of the product (the order parts are laid out).
        mount_centers_m: Per part, its centre when mounted (see :func:`mount_centers`).
        home_overrides: Optional per-robot home configuration ``(robot name, q)``.
        obstacles: Further static boxes (``[[obstacles]]``).
        clearance_m: Minimum distance the robot and the part it holds keep from every
            other body during transit moves (grasp and place moves: see
            :mod:`process_models.collision`).
        planning_iterations: RRT-Connect iterations one detour may take before planning
            fails (a count, never a time: plans do not depend on the clock).
        sibling_gap_m: Gap between parts laid side by side on a common support.
        belt_mode: How the belt moves: ``"indexed"`` (it waits for the robot, the
            paper's belt) or ``"continuous"`` (its own clock); see :mod:`sbc.kernel.timing`.
        belt_cycle_s: Seconds the belt takes to move one TL pitch.
        belt_pitch_m: Distance between neighbouring TLs (the belt moves it per cycle).
    """

    source: str
    tls: int
    robot_base_xyz_m: Vec3
    robot_base_rpy_rad: Vec3
    table: Box
    belt: Box
    belt_direction: Vec3
    tl_positions_m: tuple[Vec3, ...]
    station: Box
    approach_height_m: float
    grasp_height_m: float
    grasp_yaw_rad: float
    approach_waypoints: int
    parts: tuple[PartGeometry, ...]
    mount_order: tuple[int, ...]
    mount_centers_m: tuple[Vec3, ...] = ()
    home_overrides: tuple[tuple[str, tuple[float, ...]], ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    clearance_m: float = 0.005
    planning_iterations: int = 5000
    sibling_gap_m: float = 0.012
    belt_mode: str = "indexed"
    belt_cycle_s: float = 1.0
    belt_pitch_m: float = 0.1

    @property
    def robot_base_pose(self) -> np.ndarray:
        """4x4 world pose of the robot's URDF root link."""
        return pose_from_xyz_rpy(self.robot_base_xyz_m, self.robot_base_rpy_rad)

    @property
    def grasp_rotation(self) -> np.ndarray:
        """3x3 TCP orientation for every grasp: tool down, yawed by ``grasp_yaw_rad``."""
        c, s = np.cos(self.grasp_yaw_rad), np.sin(self.grasp_yaw_rad)
        return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])

    def part_geometry(self, part: int) -> PartGeometry:
        """Geometry of part ``part`` (1..n)."""
        self._check_part(part)
        return self.parts[part - 1]

    def tl_part_center_m(self, tl: int, part: int) -> Vec3:
        """Centre of ``part`` lying on transfer location ``tl``."""
        x, y, z = self._tl(tl)
        return (x, y, z + self.part_geometry(part).height_m / 2)

    def mount_part_center_m(self, part: int) -> Vec3:
        """Centre of ``part`` when mounted at the station (see :func:`mount_centers`)."""
        self._check_part(part)
        return self.mount_centers_m[part - 1]

    def tcp_to_part_center_m(self, part: int) -> float:
        """Part centre z minus grasping TCP z (the held part's offset along world z)."""
        return self.part_geometry(part).height_m / 2 - self.grasp_height(part)

    def grasp_height(self, part: int) -> float:
        """Height of the TCP above ``part``'s bottom face when grasping it."""
        own = self.part_geometry(part).grasp_height_m
        return self.grasp_height_m if own is None else own

    def tl_pose(self, tl: int, part: int | None = None) -> np.ndarray:
        """TCP grasp pose for ``part`` (default: the tallest part) on transfer location ``tl``."""
        p = part if part is not None else self._tallest()
        c = self.tl_part_center_m(tl, p)
        return self._pose(c, p, 0.0)

    def tl_approach_pose(self, tl: int, part: int | None = None) -> np.ndarray:
        """The taught point above :meth:`tl_pose`."""
        p = part if part is not None else self._tallest()
        return self._pose(self.tl_part_center_m(tl, p), p, self.approach_height_m)

    def mount_pose(self, part: int) -> np.ndarray:
        """TCP pose that holds ``part`` at its mount position on the station."""
        return self._pose(self.mount_part_center_m(part), part, 0.0)

    def mount_approach_pose(self, part: int) -> np.ndarray:
        """The taught point above :meth:`mount_pose`."""
        return self._pose(self.mount_part_center_m(part), part, self.approach_height_m)

    def supports(self, part: int) -> tuple[object, ...]:
        """What ``part`` rests on when mounted: ``("station",)`` or the slots
        ``("mount", q)`` of its direct predecessors whose tops it touches."""
        self._check_part(part)
        bottom = self.mount_part_center_m(part)[2] - self.part_geometry(part).height_m / 2
        out: list[object] = []
        for q in range(1, len(self.parts) + 1):
            if q == part:
                continue
            top = self.mount_part_center_m(q)[2] + self.part_geometry(q).height_m / 2
            if abs(top - bottom) < 1e-6 and self._overlaps(part, q):
                out.append(("mount", q))
        if abs(bottom - self.station.top_z_m) < 1e-6:
            out.append("station")
        return tuple(out)

    def _overlaps(self, a: int, b: int) -> bool:
        ca, cb = self.mount_part_center_m(a), self.mount_part_center_m(b)
        sa, sb = self.part_geometry(a).size_m, self.part_geometry(b).size_m
        return all(abs(ca[i] - cb[i]) < (sa[i] + sb[i]) / 2 - 1e-9 for i in (0, 1))

    def home_rad(self, robot_name: str) -> tuple[float, ...] | None:
        """The layout's home configuration for ``robot_name``, or None to use the robot's."""
        return dict(self.home_overrides).get(robot_name)

    def _pose(self, center: Vec3, part: int, lift: float) -> np.ndarray:
        pose = np.eye(4)
        pose[:3, :3] = self.grasp_rotation
        pose[:3, 3] = (center[0], center[1], center[2] - self.tcp_to_part_center_m(part) + lift)
        return pose

    def _tallest(self) -> int:
        return max(self.parts, key=lambda g: g.height_m).number

    def _tl(self, tl: int) -> Vec3:
        if type(tl) is not int or not 1 <= tl <= self.tls:
            raise CellError(f"{self.source}: transfer location {tl!r} not in 1..{self.tls}")
        return self.tl_positions_m[tl - 1]

    def _check_part(self, part: int) -> None:
        if type(part) is not int or not 1 <= part <= len(self.parts):
            raise CellError(f"{self.source}: part {part!r} not in 1..{len(self.parts)}")


def mount_order(product: Product) -> tuple[int, ...]:
    """A topological order of the product's precedence (smallest ready part first)."""
    done = 0
    order: list[int] = []
    while len(order) < product.n_parts:
        ready = [p for p in range(1, product.n_parts + 1) if product.can_mount(p, done)]
        order.append(ready[0])  # the product validated acyclic, so one is always ready
        done |= 1 << (ready[0] - 1)
    return tuple(order)


def direct_predecessors(product: Product, part: int) -> tuple[int, ...]:
    """Parts ``part`` directly depends on: its prerequisites not implied by another one
    (the transitive reduction of the precedence relation)."""
    pre = product.prerequisite_masks
    need = pre[part - 1]
    implied = 0
    for q in range(1, product.n_parts + 1):
        if need >> (q - 1) & 1:
            implied |= pre[q - 1]
    return tuple(q for q in range(1, product.n_parts + 1) if (need & ~implied) >> (q - 1) & 1)


#: Default gap between parts laid side by side on a common support: the Panda's finger
#: pads are 22 mm wide, so a 12 mm pin held between them overhangs by 5 mm on each
#: side; 12 mm leaves the fingers about 7 mm from the neighbour.
SIBLING_GAP_M = 0.012


def mount_centers(
    product: Product,
    parts: tuple[PartGeometry, ...],
    station: Box,
    sibling_gap_m: float = SIBLING_GAP_M,
) -> tuple[Vec3, ...]:
    """Where each part sits in the finished module, derived from the precedence rules.

    A part without prerequisites stands on the station; a part with one direct
    predecessor stands on it (siblings side by side along world x, across the
    fingers' closing direction); a part with several covers them, resting on the highest
    and centred over their footprints. So whatever valid order the parts come in, each
    one rests on parts that are already mounted: nothing is ever placed above a gap.

    Returns:
        Centre of each part 1..n, index p - 1.
    """
    n = product.n_parts
    order = mount_order(product)
    direct = {p: direct_predecessors(product, p) for p in range(1, n + 1)}
    centers: dict[int, Vec3] = {}

    def top(q: int) -> float:
        return centers[q][2] + parts[q - 1].height_m / 2

    def place_row(row: list[int], cx: float, cy: float, z: float) -> None:
        widths = [parts[p - 1].size_m[0] for p in row]
        x = cx - (sum(widths) + sibling_gap_m * (len(row) - 1)) / 2
        for p, w in zip(row, widths, strict=True):
            centers[p] = (x + w / 2, cy, z + parts[p - 1].height_m / 2)
            x += w + sibling_gap_m

    sx, sy, _ = station.center_xyz_m
    place_row([p for p in order if not direct[p]], sx, sy, station.top_z_m)
    for q in order:  # children of q, once q itself is placed
        kids = [p for p in order if direct[p] == (q,)]
        if kids:
            place_row(kids, centers[q][0], centers[q][1], top(q))
        for p in order:
            if len(direct[p]) > 1 and p not in centers and all(d in centers for d in direct[p]):
                lo = min(centers[d][0] - parts[d - 1].size_m[0] / 2 for d in direct[p])
                hi = max(centers[d][0] + parts[d - 1].size_m[0] / 2 for d in direct[p])
                y = sum(centers[d][1] for d in direct[p]) / len(direct[p])
                z = max(top(d) for d in direct[p])
                centers[p] = ((lo + hi) / 2, y, z + parts[p - 1].height_m / 2)
                kids = [k for k in order if direct[k] == (p,)]
                if kids:
                    place_row(kids, centers[p][0], centers[p][1], top(p))
    return tuple(centers[p] for p in range(1, n + 1))
