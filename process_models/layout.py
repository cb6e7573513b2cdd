"""The cell layout as data: table, belt with its transfer locations, assembly station.

Coordinates are metres in the world frame (z up); the default layout puts the table top
at z = 0 and the robot base on it at the origin. Poses returned here are 4x4 TCP grasp
poses with the tool pointing down (TCP z axis = -world z). See ``data/README.md``.
"""

from __future__ import annotations

import math
import warnings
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
from sbc.kernel.product import MAX_PARTS, Product, validate_tls
from sbc.kernel.ranges import Range, check_name, shown
from sbc.kernel.textfile import check_keys, file_kind, missing_hint, parse_toml, read_text
from sbc.kernel.timing import BELT_MODES, CYCLE_S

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
    "referenced_files",
]

#: Widest part the Panda hand can take (its opening is 0.08 m), with some clearance.
MAX_GRASP_WIDTH_M = 0.075
#: Half the side of the cell [m]: every position lies within +-CELL_M of the origin on
#: each axis, every size is at most 2 * CELL_M.
CELL_M = 10.0
#: Most ``[[obstacles]]`` a layout may have (every check and plan tests each of them).
MAX_OBSTACLES = 200

_POSITION = Range(-CELL_M, CELL_M, "m")
_SIZE = Range(0.0, 2 * CELL_M, "m", open_low=True)
_PART_SIZE = Range(0.0, 1.0, "m", open_low=True)
_ANGLE = Range(-2 * math.pi, 2 * math.pi, "rad")
_COLOUR = Range(0.0, 1.0)

#: The range of every number of a layout file (``[[parts]]`` keys as ``parts.KEY``).
#: Besides: ``belt.direction`` horizontal and not zero, ``belt.pitch_m`` more than the
#: longest part along the belt (with two TLs or more), a part's narrow side at most
#: MAX_GRASP_WIDTH_M and its ``grasp_height_m`` at most its height, at most
#: MAX_OBSTACLES obstacles, none enclosing the robot base, the station or a TL; names
#: one line of 1..200 printable characters.
RANGES: dict[str, Range] = {
    "robot.base_xyz_m": _POSITION,
    "robot.base_rpy_rad": _ANGLE,
    "home": Range(-10.0, 10.0, "rad"),
    "table.center_xyz_m": _POSITION,
    "table.size_m": _SIZE,
    "table.yaw_rad": _ANGLE,
    "table.rgba": _COLOUR,
    "belt.tl1_xyz_m": _POSITION,
    "belt.direction": Range(-1000.0, 1000.0),
    "belt.pitch_m": Range(0.0, 2.0, "m", open_low=True),
    "belt.margin_m": Range(0.0, 2.0, "m"),
    "belt.thickness_m": Range(0.001, 1.0, "m"),
    "belt.width_m": Range(0.001, 2.0, "m"),
    "belt.cycle_s": CYCLE_S,
    "belt.rgba": _COLOUR,
    "station.center_xyz_m": _POSITION,
    "station.size_m": _SIZE,
    "station.yaw_rad": _ANGLE,
    "station.rgba": _COLOUR,
    "station.sibling_gap_m": Range(0.0, 0.5, "m"),
    "motion.approach_height_m": Range(0.01, 1.0, "m"),
    "motion.grasp_height_m": Range(0.0, 0.5, "m"),
    "motion.grasp_yaw_rad": _ANGLE,
    "motion.approach_waypoints": Range(0, 10, integer=True),
    "motion.clearance_m": Range(0.0, 0.2, "m"),
    "motion.planning_budget_s": Range(0.01, 600.0, "s"),  # deprecated, ignored
    "motion.planning_iterations": Range(10, 1_000_000, integer=True),
    "part_defaults.size_m": _PART_SIZE,
    "parts.number": Range(1, MAX_PARTS, integer=True),
    "parts.size_m": _PART_SIZE,
    "parts.grasp_height_m": Range(0.0, 1.0, "m"),
    "parts.rgba": _COLOUR,
    "obstacles.center_xyz_m": _POSITION,
    "obstacles.size_m": _SIZE,
    "obstacles.rpy_rad": _ANGLE,
    "obstacles.rgba": _COLOUR,
}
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
    data = parse_toml(text, source, CellError, RANGES)
    return parse_layout(data, source, product, validate_tls(tls, f"{source}: tls"))


def recorded_tls(path: str | Path | None) -> int | None:
    """The TL count a layout file records (``[cell] tls``, what ``sbc layout init``
    writes), or None: no file, a layout without the field, or one that does not parse
    (loading it reports that)."""
    if path is None:
        return None
    try:
        data = parse_toml(read_text(path, CellError, "layout file"), str(path), CellError)
    except InputError:
        return None
    cell = data.get("cell")
    tls = cell.get("tls") if isinstance(cell, dict) else None
    return tls if type(tls) is int else None


def referenced_files(path: str | Path | None) -> tuple[tuple[str, Path], ...]:
    """The files a layout names (``cell.product_file``), as ``(label, path)``: inputs
    of a command that reads the layout, which no output may replace. Empty for an
    unreadable or malformed layout (loading it reports that)."""
    if path is None:
        return ()
    try:
        data = parse_toml(read_text(path, CellError, "layout file"), str(path), CellError)
    except InputError:
        return ()
    cell = data.get("cell")
    ref = cell.get("product_file") if isinstance(cell, dict) else None
    if not isinstance(ref, str) or not ref:
        return ()
    return ((f"cell.product_file of {path}", Path(path).parent / ref),)


class _Reader:
    """One TOML table; remembers every key the parser asks for, so that :meth:`done`
    can refuse the keys nobody asked for (a typo never silently drops a setting).
    ``kind`` names its entries in :data:`RANGES` (``belt``, ``parts``)."""

    def __init__(self, data: Any, where: str, kind: str = "") -> None:
        if not isinstance(data, dict):
            raise CellError(f"{where} must be a table")
        self.data, self.where, self.kind = data, where, kind
        self.asked: set[str] = set()

    def allow(self, *keys: str) -> None:
        """Keys the parser reads without the typed getters."""
        self.asked.update(keys)

    def done(self) -> None:
        """Refuse keys the parser did not ask for, naming the closest valid one."""
        table = self.where.replace(": field '", ": [", 1) + "]"
        check_keys(self.data, sorted(self.asked), table, CellError)

    def range(self, key: str) -> Range:
        return RANGES[f"{self.kind}.{key}"]

    def num(self, key: str, default: float | None = None) -> float:
        self.asked.add(key)
        v = self.data.get(key, default)
        hint = missing_hint(self.data, key) if v is None else ""
        return float(self.range(key).check(v, f"{self.where}.{key}'", CellError, hint))

    def vec(self, key: str, n: int, default: list[float] | None = None) -> Any:
        self.asked.add(key)
        v = self.data.get(key, default)
        rng = self.range(key)
        if not isinstance(v, list) or len(v) != n or not all(rng.contains(x) for x in v):
            hint = missing_hint(self.data, key) if v is None else ""
            raise CellError(
                f"{self.where}.{key}': expected a list of {n} numbers {rng.phrase}, "
                f"got {shown(v)}{hint}"
            )
        return tuple(float(x) for x in v)

    def rgba(self, key: str, default: Rgba) -> Rgba:
        return self.vec(key, 4, list(default))

    def box(self) -> Box:
        return Box(
            self.vec("center_xyz_m", 3),
            self.vec("size_m", 3),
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
            return _Reader({}, f"{source}: field '{name}", name)
        if name not in data:
            raise CellError(f"{source}: field '{name}' is missing")
        return _Reader(data[name], f"{source}: field '{name}", name)

    kind = file_kind(data)
    if kind not in (None, "layout"):
        raise CellError(f"{source}: this is a {kind} file, not a layout file")
    check_keys(data, LAYOUT_KEYS, source, CellError)
    _check_product(data, source, product, tls)
    robot, belt, motion = table("robot"), table("belt"), table("motion")
    table_box = table("table")
    tl1 = belt.vec("tl1_xyz_m", 3)
    direction = np.array(belt.vec("direction", 3))
    if np.linalg.norm(direction[:2]) < 1e-9 or abs(direction[2]) > 1e-9:
        raise CellError(f"{belt.where}.direction': expected a horizontal non-zero vector")
    direction /= np.linalg.norm(direction)
    pitch = belt.num("pitch_m")
    margin = belt.num("margin_m", 0.08)
    thickness = belt.num("thickness_m", 0.04)
    width = belt.num("width_m", 0.12)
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
    sibling_gap = station_table.num("sibling_gap_m", SIBLING_GAP_M)
    homes = data.get("home", {})
    joint = RANGES["home"]
    if not isinstance(homes, dict) or not all(
        isinstance(v, list) and all(joint.contains(x) for x in v) for v in homes.values()
    ):
        raise CellError(
            f"{source}: field 'home': expected robot-name = [joint angles {joint.phrase}]"
        )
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
        approach_height_m=motion.num("approach_height_m", 0.10),
        grasp_height_m=motion.num("grasp_height_m", 0.014),
        grasp_yaw_rad=motion.num("grasp_yaw_rad", 0.0),
        approach_waypoints=_count(motion, "approach_waypoints", 1),
        parts=parts,
        mount_order=mount_order(product),
        mount_centers_m=mount_centers(product, parts, station, sibling_gap),
        home_overrides=tuple((k, tuple(float(x) for x in v)) for k, v in homes.items()),
        obstacles=_obstacles(data, source),
        clearance_m=motion.num("clearance_m", 0.005),
        planning_iterations=_count(motion, "planning_iterations", 5000),
        sibling_gap_m=sibling_gap,
        belt_mode=belt_mode,
        belt_cycle_s=belt_cycle_s,
        belt_pitch_m=float(pitch),
    )
    if "planning_budget_s" in motion.data:
        motion.num("planning_budget_s")  # still range-checked, then ignored
        warnings.warn(
            f"{source}: motion.planning_budget_s is deprecated and ignored (plans must not "
            f"depend on the clock); set motion.planning_iterations instead",
            FutureWarning,
            stacklevel=2,
        )
    for reader in (robot, belt, motion, station_table, table_box):
        reader.done()  # every key of every table was asked for: none is a typo
    _check_geometry(layout, source)
    return layout


def _check_geometry(layout: CellLayout, source: str) -> None:
    """The layout itself, before any taught point is solved: parts on neighbouring TLs
    apart, and no obstacle enclosing the robot base, the station or a TL.

    Raises:
        CellError: naming the field.
    """
    dx, dy, _ = layout.belt_direction
    if layout.tls >= 2:
        along = [(abs(dx) * g.size_m[0] + abs(dy) * g.size_m[1], g.number) for g in layout.parts]
        longest, part = max(along)
        pitch = math.dist(layout.tl_positions_m[1][:2], layout.tl_positions_m[0][:2])
        if pitch <= longest:
            raise CellError(
                f"{source}: field 'belt.pitch_m': {pitch:g} m puts parts on neighbouring TLs "
                f"into each other; expected more than the longest part along the belt "
                f"(part {part}: {longest:g} m)"
            )
    base = np.asarray(layout.robot_base_pose)
    points = [("the robot base", base[:3, 3] + 0.05 * base[:3, 2])]
    sx, sy, _ = layout.station.center_xyz_m
    points.append(("the station", np.array([sx, sy, layout.station.top_z_m + 0.005])))
    for k, (x, y, z) in enumerate(layout.tl_positions_m, start=1):
        points.append((f"TL {k}", np.array([x, y, z + 0.005])))
    for i, ob in enumerate(layout.obstacles):
        pose = ob.pose
        half = np.asarray(ob.size_m) / 2
        for what, point in points:
            local = pose[:3, :3].T @ (point - pose[:3, 3])
            if np.all(np.abs(local) < half):
                at = ", ".join(f"{v:.3g}" for v in point)
                raise CellError(
                    f"{source}: field 'obstacles[{i}]': obstacle {ob.name!r} encloses {what} "
                    f"(at {at}); expected obstacles clear of the robot base, the station "
                    "and the TLs"
                )


def _obstacles(data: dict[str, Any], source: str) -> tuple[Obstacle, ...]:
    """``[[obstacles]]``: static boxes (``size_m``, ``center_xyz_m``, optional
    ``rpy_rad``, ``name``, ``rgba``)."""
    raw = data.get("obstacles", [])
    if not isinstance(raw, list):
        raise CellError(f"{source}: field 'obstacles' must be a list of [[obstacles]] tables")
    if len(raw) > MAX_OBSTACLES:
        raise CellError(
            f"{source}: field 'obstacles': expected at most {MAX_OBSTACLES} obstacles, "
            f"got {len(raw)}"
        )
    out: list[Obstacle] = []
    names: set[str] = set()
    for i, entry in enumerate(raw):
        r = _Reader(entry, f"{source}: field 'obstacles[{i}]", "obstacles")
        r.allow("name")
        name = check_name(entry.get("name", f"obstacle {i + 1}"), f"{r.where}.name'", CellError)
        if name in names:
            raise CellError(f"{r.where}.name': duplicate obstacle name {name!r}")
        names.add(name)
        out.append(
            Obstacle(
                name,
                r.vec("center_xyz_m", 3),
                r.vec("size_m", 3),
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
    return mode, belt.num("cycle_s", 1.0)


def _count(reader: _Reader, key: str, default: int) -> int:
    reader.asked.add(key)
    v = reader.data.get(key, default)
    return int(reader.range(key).check(v, f"{reader.where}.{key}'", CellError))


def _check_product(data: dict[str, Any], source: str, product: Product, tls: int) -> None:
    """A layout made for one product refuses another: its part geometry and station
    stack would not fit. ``[cell] product = "name"`` pins the product's name;
    ``product_file = "product.toml"`` (relative to the layout) pins its whole
    definition: parts and rules; ``tls = c`` the TL count it was made (and checked)
    for. A layout without these fields takes any."""
    cell = _Reader(data.get("cell", {}), f"{source}: field 'cell", "cell")
    cell.allow("product", "product_file", "tls")
    cell.done()
    made_for = cell.data.get("tls")
    if made_for is not None:
        validate_tls(made_for, f"{source}: field 'cell.tls'")
        if made_for != tls:
            raise CellError(
                f"{source}: field 'cell.tls': this layout is for {made_for} TLs, not {tls} "
                f"(write one for {tls} with: sbc layout init --tls {tls})"
            )
    name = cell.data.get("product")
    if name is not None:
        check_name(name, f"{source}: field 'cell.product'", CellError)
        if name != product.name:
            raise CellError(
                f"{source}: field 'cell.product': this layout is for product {name!r}, "
                f"not {product.name!r} (give its product file with --product)"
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
    defaults = _Reader(data.get("part_defaults", {}), f"{source}: field 'part_defaults",
                       "part_defaults")  # fmt: skip
    size = defaults.vec("size_m", 3, [0.04, 0.04, 0.02])
    defaults.done()
    raw = data.get("parts", [])
    if not isinstance(raw, list):
        raise CellError(f"{source}: field 'parts' must be a list of [[parts]] tables")
    given: dict[int, PartGeometry] = {}
    for i, entry in enumerate(raw):
        r = _Reader(entry, f"{source}: field 'parts[{i}]", "parts")
        r.allow("number", "grasp_height_m")
        num = entry.get("number")
        r.range("number").check(num, f"{r.where}.number'", CellError)
        if num in given:
            raise CellError(f"{r.where}.number': duplicate part {num}")
        grasp = entry.get("grasp_height_m")
        geo = PartGeometry(
            num,
            r.vec("size_m", 3, list(size)),
            r.rgba("rgba", _PALETTE[(num - 1) % len(_PALETTE)]),
            None if grasp is None else r.num("grasp_height_m"),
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
