"""The cell layout as data: table, belt with its transfer locations, assembly station.

Coordinates are metres in the world frame (z up); the default layout puts the table top
at z = 0 and the robot base on it at the origin. Poses returned here are 4x4 TCP grasp
poses with the tool pointing down (TCP z axis = -world z). See ``data/README.md``.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from process_models.cell import (
    SIBLING_GAP_M,
    Box,
    CellLayout,
    Obstacle,
    PartGeometry,
    Rgba,
    direct_predecessors,
    mount_centers,
    mount_order,
    vec3,
)
from sbc.kernel.errors import CellError, InputError
from sbc.kernel.product import Product, validate_tls
from sbc.kernel.textfile import check_keys, file_kind, missing_hint, parse_toml, read_text
from sbc.kernel.timing import BELT_MODES

__all__ = [
    "Box",
    "CellLayout",
    "Obstacle",
    "PartGeometry",
    "direct_predecessors",
    "load_layout",
    "mount_centers",
    "mount_order",
    "parse_layout",
]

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
        text = read_text(path, CellError, "layout file")
    data = parse_toml(text, source, CellError)
    return parse_layout(data, source, product, validate_tls(tls, f"{source}: tls"))


class _Reader:
    """One TOML table; remembers every key the parser asks for, so that :meth:`done`
    can refuse the keys nobody asked for (a typo never silently drops a setting)."""

    def __init__(self, data: Any, where: str) -> None:
        if not isinstance(data, dict):
            raise CellError(f"{where} must be a table")
        self.data, self.where = data, where
        self.asked: set[str] = set()

    def allow(self, *keys: str) -> None:
        """Keys the parser reads without the typed getters."""
        self.asked.update(keys)

    def done(self) -> None:
        """Refuse keys the parser did not ask for, naming the closest valid one."""
        table = self.where.replace(": field '", ": [", 1) + "]"
        check_keys(self.data, sorted(self.asked), table, CellError)

    def num(self, key: str, default: float | None = None, lo: float | None = None) -> float:
        self.asked.add(key)
        v = self.data.get(key, default)
        if v is None or type(v) not in (int, float) or (lo is not None and v < lo):
            bound = f" >= {lo}" if lo is not None else ""
            hint = missing_hint(self.data, key) if v is None else ""
            raise CellError(f"{self.where}.{key}': expected a number{bound}, got {v!r}{hint}")
        return float(v)

    def vec(self, key: str, n: int, default: list[float] | None = None, pos: bool = False) -> Any:
        self.asked.add(key)
        v = self.data.get(key, default)
        if (
            not isinstance(v, list)
            or len(v) != n
            or not all(type(x) in (int, float) for x in v)
            or (pos and not all(x > 0 for x in v))
        ):
            what = "positive numbers" if pos else "numbers"
            hint = missing_hint(self.data, key) if v is None else ""
            raise CellError(f"{self.where}.{key}': expected a list of {n} {what}, got {v!r}{hint}")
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


#: Top-level tables of a layout file.
LAYOUT_KEYS = ("cell", "robot", "table", "belt", "station", "motion", "home", "part_defaults",
               "parts", "obstacles")  # fmt: skip


def parse_layout(data: dict[str, Any], source: str, product: Product, tls: int) -> CellLayout:
    """Build a :class:`CellLayout` from parsed TOML (see :func:`load_layout`)."""

    def table(name: str, required: bool = True) -> _Reader:
        if name not in data and not required:
            return _Reader({}, f"{source}: field '{name}")
        if name not in data:
            raise CellError(f"{source}: field '{name}' is missing")
        return _Reader(data[name], f"{source}: field '{name}")

    kind = file_kind(data)
    if kind not in (None, "layout"):
        raise CellError(f"{source}: this is a {kind} file, not a layout file")
    check_keys(data, LAYOUT_KEYS, source, CellError)
    _check_product(data, source, product)
    robot, belt, motion = table("robot"), table("belt"), table("motion")
    table_box = table("table")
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
        vec3(float(x) for x in np.array(tl1) + k * pitch * direction) for k in range(tls)
    )
    length = (tls - 1) * pitch + 2 * margin
    mid = (np.array(tl_pos[0]) + np.array(tl_pos[-1])) / 2
    belt_box = Box(
        (float(mid[0]), float(mid[1]), tl1[2] - thickness / 2),
        (length, width, thickness),
        float(np.arctan2(direction[1], direction[0])),
        belt.rgba("rgba", (0.15, 0.15, 0.15, 1.0)),
    )
    belt_mode, belt_cycle_s = _belt_clock(belt)
    parts = _parts(data, source, product)
    station_table = table("station")
    station = station_table.box()
    sibling_gap = station_table.num("sibling_gap_m", SIBLING_GAP_M, lo=0.0)
    homes = data.get("home", {})
    if not isinstance(homes, dict) or not all(
        isinstance(v, list) and all(type(x) in (int, float) for x in v) for v in homes.values()
    ):
        raise CellError(f"{source}: field 'home': expected robot-name = [joint angles in rad]")
    layout = CellLayout(
        source=source,
        tls=tls,
        robot_base_xyz_m=robot.vec("base_xyz_m", 3, [0.0, 0.0, 0.0]),
        robot_base_rpy_rad=robot.vec("base_rpy_rad", 3, [0.0, 0.0, 0.0]),
        table=table_box.box(),
        belt=belt_box,
        belt_direction=vec3(float(x) for x in direction),
        tl_positions_m=tl_pos,
        station=station,
        approach_height_m=motion.num("approach_height_m", 0.10, lo=0.01),
        grasp_height_m=motion.num("grasp_height_m", 0.014, lo=0.0),
        grasp_yaw_rad=motion.num("grasp_yaw_rad", 0.0),
        approach_waypoints=_count(motion, "approach_waypoints", 1),
        parts=parts,
        mount_order=mount_order(product),
        mount_centers_m=mount_centers(product, parts, station, sibling_gap),
        home_overrides=tuple((k, tuple(float(x) for x in v)) for k, v in homes.items()),
        obstacles=_obstacles(data, source),
        clearance_m=motion.num("clearance_m", 0.005, lo=0.0),
        planning_budget_s=motion.num("planning_budget_s", 5.0, lo=0.01),
        sibling_gap_m=sibling_gap,
        belt_mode=belt_mode,
        belt_cycle_s=belt_cycle_s,
    )
    for reader in (robot, belt, motion, station_table, table_box):
        reader.done()  # every key of every table was asked for: none is a typo
    return layout


def _obstacles(data: dict[str, Any], source: str) -> tuple[Obstacle, ...]:
    """``[[obstacles]]``: static boxes (``size_m``, ``center_xyz_m``, optional
    ``rpy_rad``, ``name``, ``rgba``)."""
    raw = data.get("obstacles", [])
    if not isinstance(raw, list):
        raise CellError(f"{source}: field 'obstacles' must be a list of [[obstacles]] tables")
    out: list[Obstacle] = []
    names: set[str] = set()
    for i, entry in enumerate(raw):
        r = _Reader(entry, f"{source}: field 'obstacles[{i}]")
        r.allow("name")
        name = entry.get("name", f"obstacle {i + 1}")
        if not isinstance(name, str) or not name.strip():
            raise CellError(f"{r.where}.name': expected a non-empty string, got {name!r}")
        if name in names:
            raise CellError(f"{r.where}.name': duplicate obstacle name {name!r}")
        names.add(name)
        out.append(
            Obstacle(
                name,
                r.vec("center_xyz_m", 3),
                r.vec("size_m", 3, pos=True),
                r.vec("rpy_rad", 3, [0.0, 0.0, 0.0]),
                r.rgba("rgba", (0.80, 0.25, 0.25, 1.0)),
            )
        )
        r.done()
    return tuple(out)


def _belt_clock(belt: _Reader) -> tuple[str, float]:
    """``belt.mode`` and ``belt.cycle_s`` (defaults: the paper's indexed belt, 1 s)."""
    belt.allow("mode")
    mode = belt.data.get("mode", "indexed")
    if mode not in BELT_MODES:
        raise CellError(f"{belt.where}.mode': expected one of {list(BELT_MODES)}, got {mode!r}")
    cycle = belt.num("cycle_s", 1.0)
    if not math.isfinite(cycle) or cycle <= 0:
        raise CellError(
            f"{belt.where}.cycle_s': expected a positive number of seconds, got {cycle!r}"
        )
    return mode, cycle


def _count(reader: _Reader, key: str, default: int) -> int:
    reader.asked.add(key)
    v = reader.data.get(key, default)
    if type(v) is not int or not 0 <= v <= 10:
        raise CellError(f"{reader.where}.{key}': expected an integer 0..10, got {v!r}")
    return v


def _check_product(data: dict[str, Any], source: str, product: Product) -> None:
    """A layout made for one product refuses another: its part geometry and station
    stack would not fit. ``[cell] product = "name"`` pins the product's name;
    ``product_file = "product.toml"`` (relative to the layout) pins its whole
    definition: parts and rules."""
    cell = _Reader(data.get("cell", {}), f"{source}: field 'cell")
    cell.allow("product", "product_file")
    cell.done()
    name = cell.data.get("product")
    if name is not None:
        if not isinstance(name, str):
            raise CellError(f"{source}: field 'cell.product': expected a product name")
        if name != product.name:
            raise CellError(
                f"{source}: field 'cell.product': this layout is for product {name!r}, "
                f"not {product.name!r}"
            )
    ref = cell.data.get("product_file")
    if ref is None:
        return
    if not isinstance(ref, str) or not ref:
        raise CellError(f"{source}: field 'cell.product_file': expected a path")
    from sbc.kernel.product import load_product

    path = Path(source).parent / ref
    try:
        pinned = load_product(path)[0]
    except InputError as exc:
        raise CellError(f"{source}: field 'cell.product_file': {exc}") from None
    if pinned != product:
        raise CellError(
            f"{source}: field 'cell.product_file': this layout is for the product in {path} "
            f"({pinned.n_parts} parts, rules {'; '.join(pinned.rules) or 'none'}), not "
            f"{product.name!r} ({product.n_parts} parts, rules "
            f"{'; '.join(product.rules) or 'none'})"
        )


def _parts(data: dict[str, Any], source: str, product: Product) -> tuple[PartGeometry, ...]:
    defaults = _Reader(data.get("part_defaults", {}), f"{source}: field 'part_defaults")
    size = defaults.vec("size_m", 3, [0.04, 0.04, 0.02], pos=True)
    defaults.done()
    raw = data.get("parts", [])
    if not isinstance(raw, list):
        raise CellError(f"{source}: field 'parts' must be a list of [[parts]] tables")
    given: dict[int, PartGeometry] = {}
    for i, entry in enumerate(raw):
        r = _Reader(entry, f"{source}: field 'parts[{i}]")
        r.allow("number", "grasp_height_m")
        num = entry.get("number")
        if type(num) is not int or num < 1:
            raise CellError(f"{r.where}.number': expected a part number >= 1, got {num!r}")
        if num in given:
            raise CellError(f"{r.where}.number': duplicate part {num}")
        grasp = entry.get("grasp_height_m")
        geo = PartGeometry(
            num,
            r.vec("size_m", 3, list(size), pos=True),
            r.rgba("rgba", _PALETTE[(num - 1) % len(_PALETTE)]),
            None if grasp is None else r.num("grasp_height_m", lo=0.0),
        )
        if geo.grasp_height_m is not None and geo.grasp_height_m > geo.size_m[2]:
            raise CellError(
                f"{r.where}.grasp_height_m': {geo.grasp_height_m} m is above part {num}'s "
                f"top ({geo.size_m[2]} m)"
            )
        if min(geo.size_m[:2]) > MAX_GRASP_WIDTH_M:
            raise CellError(
                f"{r.where}.size_m': part {num} is too wide to grasp "
                f"(narrow side {min(geo.size_m[:2])} m > {MAX_GRASP_WIDTH_M} m)"
            )
        r.done()
        given[num] = geo
    # Parts the file does not describe get the default size and a palette colour, so
    # one layout serves any product; descriptions of parts beyond n are ignored.
    return tuple(
        given.get(p, PartGeometry(p, size, _PALETTE[(p - 1) % len(_PALETTE)]))
        for p in range(1, product.n_parts + 1)
    )
