"""The cell layout as data: table, belt with its transfer locations, assembly station.

Coordinates are metres in the world frame (z up); the default layout puts the table top
at z = 0 and the robot base on it at the origin. Poses returned here are 4x4 TCP grasp
poses with the tool pointing down (TCP z axis = -world z). See ``data/README.md``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from process_models.kinematics import pose_from_xyz_rpy
from sbc.errors import CellError
from sbc.product import Product, validate_tls

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Widest part the Panda hand can take (its opening is 0.08 m), with some clearance.
MAX_GRASP_WIDTH_M = 0.075
_PALETTE = (
    (0.85, 0.33, 0.10, 1.0),
    (0.93, 0.69, 0.13, 1.0),
    (0.47, 0.67, 0.19, 1.0),
    (0.30, 0.75, 0.93, 1.0),
    (0.00, 0.45, 0.74, 1.0),
    (0.49, 0.18, 0.56, 1.0),
    (0.64, 0.08, 0.18, 1.0),
    (0.60, 0.85, 0.95, 0.6),
)

Vec3 = tuple[float, float, float]
Rgba = tuple[float, float, float, float]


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
class PartGeometry:
    """Simulation geometry of one part: a box of ``size_m`` with colour ``rgba``."""

    number: int
    size_m: Vec3
    rgba: Rgba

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
        station: The assembly station box; parts are stacked on its top centre.
        approach_height_m: Height of the taught points above grasp poses.
        grasp_height_m: Height of the TCP above a part's bottom face when grasping.
        grasp_yaw_rad: Rotation of the grasp about world z (0: TCP x = world x).
        approach_waypoints: IK waypoints between a taught point and its grasp pose, so
            that the vertical approach and retreat stay close to a straight line.
        parts: Geometry of parts 1..n, index p - 1.
        mount_order: Topological order of the product used to stack the parts.
        home_overrides: Optional per-robot home configuration ``(robot name, q)``.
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
    home_overrides: tuple[tuple[str, tuple[float, ...]], ...] = ()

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
        """Centre of ``part`` when mounted at the station (stacked in mount order)."""
        self._check_part(part)
        below = self.mount_order[: self.mount_order.index(part)]
        z = self.station.top_z_m + sum(self.parts[p - 1].height_m for p in below)
        x, y, _ = self.station.center_xyz_m
        return (x, y, z + self.parts[part - 1].height_m / 2)

    def tcp_to_part_center_m(self, part: int) -> float:
        """Part centre z minus grasping TCP z (the held part's offset along world z)."""
        return self.part_geometry(part).height_m / 2 - self.grasp_height_m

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


def load_layout(path: str | Path | None, product: Product, tls: int) -> CellLayout:
    """Load a layout TOML (``None``: the default layout) for ``product`` and ``tls`` TLs.

    Raises:
        CellError: for a missing or malformed file or an invalid field; the one-line
            message names the file and the field.
    """
    if path is None:
        res = resources.files("process_models").joinpath("data/layout_default.toml")
        text, source = res.read_text(encoding="utf-8"), "layout_default.toml (default layout)"
    else:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise CellError(f"{source}: cannot read layout file ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CellError(f"{source}: TOML syntax error: {exc}") from None
    return parse_layout(data, source, product, validate_tls(tls, f"{source}: tls"))


class _Reader:
    def __init__(self, data: Any, where: str) -> None:
        if not isinstance(data, dict):
            raise CellError(f"{where} must be a table")
        self.data, self.where = data, where

    def num(self, key: str, default: float | None = None, lo: float | None = None) -> float:
        v = self.data.get(key, default)
        if type(v) not in (int, float) or (lo is not None and v < lo):
            bound = f" >= {lo}" if lo is not None else ""
            raise CellError(f"{self.where}.{key}': expected a number{bound}, got {v!r}")
        return float(v)

    def vec(self, key: str, n: int, default: list[float] | None = None, pos: bool = False) -> Any:
        v = self.data.get(key, default)
        if (
            not isinstance(v, list)
            or len(v) != n
            or not all(type(x) in (int, float) for x in v)
            or (pos and not all(x > 0 for x in v))
        ):
            what = "positive numbers" if pos else "numbers"
            raise CellError(f"{self.where}.{key}': expected a list of {n} {what}, got {v!r}")
        return tuple(float(x) for x in v)

    def rgba(self, key: str, default: Rgba) -> Rgba:
        v = self.vec(key, 4, list(default))
        if not all(0.0 <= x <= 1.0 for x in v):
            raise CellError(f"{self.where}.{key}': colour values must lie in 0..1, got {list(v)}")
        return v

    def box(self) -> Box:
        return Box(
            self.vec("center_xyz_m", 3),
            self.vec("size_m", 3, pos=True),
            self.num("yaw_rad", 0.0),
            self.rgba("rgba", (0.5, 0.5, 0.5, 1.0)),
        )


def parse_layout(data: dict[str, Any], source: str, product: Product, tls: int) -> CellLayout:
    """Build a :class:`CellLayout` from parsed TOML (see :func:`load_layout`)."""

    def table(name: str, required: bool = True) -> _Reader:
        if name not in data and not required:
            return _Reader({}, f"{source}: field '{name}")
        if name not in data:
            raise CellError(f"{source}: field '{name}' is missing")
        return _Reader(data[name], f"{source}: field '{name}")

    robot, belt, motion = table("robot"), table("belt"), table("motion")
    tl1 = belt.vec("tl1_xyz_m", 3)
    direction = np.array(belt.vec("direction", 3))
    if np.linalg.norm(direction[:2]) < 1e-9 or abs(direction[2]) > 1e-9:
        raise CellError(f"{belt.where}.direction': expected a horizontal non-zero vector")
    direction /= np.linalg.norm(direction)
    pitch = belt.num("pitch_m", lo=0.0)
    margin = belt.num("margin_m", 0.08, lo=0.0)
    thickness = belt.num("thickness_m", 0.04, lo=1e-3)
    width = belt.num("width_m", 0.12, lo=1e-3)
    tl_pos = tuple(
        tuple(float(x) for x in np.array(tl1) + k * pitch * direction) for k in range(tls)
    )
    length = (tls - 1) * pitch + 2 * margin
    mid = (np.array(tl_pos[0]) + np.array(tl_pos[-1])) / 2
    belt_box = Box(
        (float(mid[0]), float(mid[1]), tl1[2] - thickness / 2),
        (length, width, thickness),
        float(np.arctan2(direction[1], direction[0])),
        belt.rgba("rgba", (0.15, 0.15, 0.15, 1.0)),
    )
    parts = _parts(data, source, product)
    homes = data.get("home", {})
    if not isinstance(homes, dict) or not all(
        isinstance(v, list) and all(type(x) in (int, float) for x in v) for v in homes.values()
    ):
        raise CellError(f"{source}: field 'home': expected robot-name = [joint angles in rad]")
    return CellLayout(
        source=source,
        tls=tls,
        robot_base_xyz_m=robot.vec("base_xyz_m", 3, [0.0, 0.0, 0.0]),
        robot_base_rpy_rad=robot.vec("base_rpy_rad", 3, [0.0, 0.0, 0.0]),
        table=table("table").box(),
        belt=belt_box,
        belt_direction=tuple(float(x) for x in direction),
        tl_positions_m=tl_pos,
        station=table("station").box(),
        approach_height_m=motion.num("approach_height_m", 0.10, lo=0.01),
        grasp_height_m=motion.num("grasp_height_m", 0.011, lo=0.0),
        grasp_yaw_rad=motion.num("grasp_yaw_rad", 0.0),
        approach_waypoints=_count(motion, "approach_waypoints", 1),
        parts=parts,
        mount_order=mount_order(product),
        home_overrides=tuple((k, tuple(float(x) for x in v)) for k, v in homes.items()),
    )


def _count(reader: _Reader, key: str, default: int) -> int:
    v = reader.data.get(key, default)
    if type(v) is not int or not 0 <= v <= 10:
        raise CellError(f"{reader.where}.{key}': expected an integer 0..10, got {v!r}")
    return v


def _parts(data: dict[str, Any], source: str, product: Product) -> tuple[PartGeometry, ...]:
    defaults = _Reader(data.get("part_defaults", {}), f"{source}: field 'part_defaults")
    size = defaults.vec("size_m", 3, [0.04, 0.04, 0.02], pos=True)
    raw = data.get("parts", [])
    if not isinstance(raw, list):
        raise CellError(f"{source}: field 'parts' must be a list of [[parts]] tables")
    given: dict[int, PartGeometry] = {}
    for i, entry in enumerate(raw):
        r = _Reader(entry, f"{source}: field 'parts[{i}]")
        num = entry.get("number")
        if type(num) is not int or num < 1:
            raise CellError(f"{r.where}.number': expected a part number >= 1, got {num!r}")
        if num in given:
            raise CellError(f"{r.where}.number': duplicate part {num}")
        geo = PartGeometry(
            num,
            r.vec("size_m", 3, list(size), pos=True),
            r.rgba("rgba", _PALETTE[(num - 1) % len(_PALETTE)]),
        )
        if min(geo.size_m[:2]) > MAX_GRASP_WIDTH_M:
            raise CellError(
                f"{r.where}.size_m': part {num} is too wide to grasp "
                f"(narrow side {min(geo.size_m[:2])} m > {MAX_GRASP_WIDTH_M} m)"
            )
        given[num] = geo
    # Parts the file does not describe get the default size and a palette colour, so
    # one layout serves any product; descriptions of parts beyond n are ignored.
    return tuple(
        given.get(p, PartGeometry(p, size, _PALETTE[(p - 1) % len(_PALETTE)]))
        for p in range(1, product.n_parts + 1)
    )
