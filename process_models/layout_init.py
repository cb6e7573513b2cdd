"""Writing a layout for a product: ``sbc layout init`` (no hand-placed coordinates).

A product file says which parts there are and in which order they may be mounted, not
how big they are or where the belt is. :func:`design_layout` derives both:

- **Part sizes from the precedence rules.** A part stands on its direct predecessor, side
  by side with its siblings, or covers several predecessors (the rules
  :func:`process_models.cell.mount_centers` stacks by). Sizes are chosen bottom-up so
  that no part overhangs what it stands on: a leaf is 25 mm square (wider than the
  Panda's 22 mm finger pads, so the fingers never reach past it), a part is as long
  (along world x, across the fingers) as the row of parts standing on it, a cover as
  long as what it covers; across the fingers (world y) every part is at most 50 mm, well
  inside the grippers' opening. Parts that carry others are 15 mm plates, the rest 20 mm
  high, so the hand's grasp height (14 mm) fits every part.
- **Positions from the robot's reach, checked.** The belt runs along world -x beside the
  robot, the station lies on the other side, as in the default layout; the pitch leaves
  40 mm between the longest parts on neighbouring TLs. Candidate places for the belt
  (distance from the robot, centre of the TLs), the station and the gap between
  siblings are tried in a fixed order of preference, and the first one wins in which
  every taught point is reachable and clear (:func:`~process_models.layout_check.check_layout`)
  *and* every Pick&Place can be planned: each part from each TL, next to the longest part
  on every other TL, into the station holding every part that may be mounted before it
  (the most crowded cell it can meet).

:func:`layout_toml` writes the result as a commented layout file (the fields of
``process_models/data/README.md``), which loads like any other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from process_models.cell import Box, PartGeometry, direct_predecessors, mount_centers, mount_order
from process_models.layout import CellLayout, parse_layout
from process_models.layout_check import LayoutReport, check_process_model
from process_models.model import ProcessModel
from process_models.robot import RobotModel
from sbc.kernel.errors import CellError, PlanningError
from sbc.kernel.product import Product
from sbc.kernel.textfile import parse_toml

#: Smallest part footprint [m]: wider than the Panda's finger pads (22 mm).
LEAF_M = 0.025
#: Largest part extent across the fingers [m] (the hands open 80-85 mm).
MAX_ACROSS_M = 0.05
#: Longest part along the fingers' closing direction's normal [m] (the belt's pitch grows
#: with it; the station has to hold the widest row).
MAX_ALONG_M = 0.20
PLATE_H_M = 0.015
PART_H_M = 0.02
#: Free space between the longest parts on neighbouring TLs [m].
TL_GAP_M = 0.04
BELT_Z_M = 0.04
PALETTE = (
    (0.55, 0.55, 0.60, 1.0),
    (0.85, 0.33, 0.10, 1.0),
    (0.93, 0.69, 0.13, 1.0),
    (0.47, 0.67, 0.19, 1.0),
    (0.00, 0.45, 0.74, 1.0),
    (0.49, 0.18, 0.56, 1.0),
    (0.64, 0.08, 0.18, 1.0),
    (0.30, 0.75, 0.93, 1.0),
    (0.20, 0.55, 0.30, 1.0),
    (0.90, 0.45, 0.70, 1.0),
)
#: Candidate places, most preferred first: the belt's distance from the robot (world y
#: of the TLs), the x of the TLs' middle, the station's centre, the gap between siblings.
BELT_Y_M = (0.40, 0.35, 0.45, 0.30, 0.50)
BELT_MID_X_M = (0.25, 0.20, 0.30, 0.15, 0.35, 0.10)
STATIONS_XY_M = ((0.50, 0.08), (0.50, -0.20), (0.45, -0.25), (0.40, -0.30), (0.55, -0.15))
SIBLING_GAPS_M = (0.012, 0.03, 0.05)


@dataclass(frozen=True)
class PartBox:
    """The box of one part and why it is that size."""

    number: int
    size_m: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    why: str


@dataclass(frozen=True)
class LayoutDesign:
    """A layout for one product, robot and number of TLs (see the module docstring).

    Attributes:
        product: The product's name.
        robot: The robot's name.
        tls: Transfer locations c.
        parts: The part boxes.
        belt_y_m: World y of the belt's TLs.
        tl1_x_m: World x of TL 1 (TLs run towards -x).
        pitch_m: Distance between TLs.
        station_xy_m: Centre of the station.
        station_size_m: Footprint of the station.
        sibling_gap_m: Gap between parts side by side.
        table_center_m: Centre of the table top (x, y).
        table_size_m: Footprint of the table.
        tried: Candidates rejected before this one.
        report: The layout check of the chosen candidate.
    """

    product: str
    robot: str
    tls: int
    parts: tuple[PartBox, ...]
    belt_y_m: float
    tl1_x_m: float
    pitch_m: float
    station_xy_m: tuple[float, float]
    station_size_m: tuple[float, float]
    sibling_gap_m: float
    table_center_m: tuple[float, float]
    table_size_m: tuple[float, float]
    tried: int = 0
    report: LayoutReport | None = field(default=None, repr=False)


def part_boxes(product: Product, sibling_gap_m: float) -> tuple[PartBox, ...]:
    """Part sizes from the precedence rules (see the module docstring)."""
    n = product.n_parts
    direct = {p: direct_predecessors(product, p) for p in range(1, n + 1)}
    kids = {p: [q for q in mount_order(product) if direct[q] == (p,)] for p in range(1, n + 1)}
    covers = {p: direct[p] for p in range(1, n + 1) if len(direct[p]) > 1}
    along: dict[int, float] = {}
    across: dict[int, float] = {}

    def size(p: int) -> float:
        # Along x: the row standing on p, or 25 mm for a leaf.
        if p not in along:
            row = [size(q) for q in kids[p]]
            width = sum(row) + sibling_gap_m * (len(row) - 1) if row else LEAF_M
            along[p] = min(max(LEAF_M, width), MAX_ALONG_M)
            across[p] = min(max(LEAF_M, along[p]), MAX_ACROSS_M)
        return along[p]

    for p in reversed(mount_order(product)):
        size(p)
    # A cover spans what it covers: their extent along x, the widest across.
    for _ in range(2):  # the covers' own sizes move what stands on them
        geos = tuple(
            PartGeometry(p, (along[p], across[p], _height(p, kids, covers)), PALETTE[0])
            for p in range(1, n + 1)
        )
        station = Box((0.0, 0.0, 0.0), (1.0, 1.0, 0.0), 0.0, (0, 0, 0, 1))
        centres = mount_centers(product, geos, station, sibling_gap_m)
        for p, below in covers.items():
            lo = min(centres[q - 1][0] - along[q] / 2 for q in below)
            hi = max(centres[q - 1][0] + along[q] / 2 for q in below)
            along[p] = min(max(along[p], hi - lo), MAX_ALONG_M)
            across[p] = min(max(across[p], *(across[q] for q in below)), MAX_ACROSS_M)
    out = []
    for p in range(1, n + 1):
        if p in covers:
            why = f"covers parts {', '.join(map(str, covers[p]))}"
        elif direct[p]:
            why = f"stands on part {direct[p][0]}"
        else:
            why = "stands on the station"
        if kids[p]:
            why += f", carries part{'s' if len(kids[p]) > 1 else ''} {', '.join(map(str, kids[p]))}"
        h = _height(p, kids, covers)
        out.append(
            PartBox(
                p,
                (round(along[p], 4), round(across[p], 4), h),
                PALETTE[(p - 1) % len(PALETTE)],
                why,
            )
        )
    return tuple(out)


def _height(p: int, kids: dict[int, list[int]], covers: dict[int, tuple[int, ...]]) -> float:
    return PLATE_H_M if kids[p] or p in covers else PART_H_M


def _candidate(
    product: Product,
    tls: int,
    robot: RobotModel,
    parts: tuple[PartBox, ...],
    belt_y: float,
    mid_x: float,
    station_xy: tuple[float, float],
    gap: float,
) -> LayoutDesign:
    pitch = max(0.10, round(max(b.size_m[0] for b in parts) + TL_GAP_M, 3))
    tl1_x = round(mid_x + (tls - 1) * pitch / 2, 4)
    bases = [b for b in parts if not direct_predecessors(product, b.number)]
    row = sum(b.size_m[0] for b in bases) + gap * (len(bases) - 1)
    station = (
        round(max(0.12, row + 0.04), 3),
        round(max(0.12, max(b.size_m[1] for b in parts) + 0.04), 3),
    )
    # The table under robot, belt and station, 0.15 m beyond each.
    xs = [0.0, tl1_x + 0.1, tl1_x - (tls - 1) * pitch - 0.1, station_xy[0] + station[0] / 2]
    xs.append(station_xy[0] - station[0] / 2)
    ys = [0.0, belt_y + 0.06, station_xy[1] - station[1] / 2, station_xy[1] + station[1] / 2]
    lo_x, hi_x = min(xs) - 0.2, max(xs) + 0.15
    lo_y, hi_y = min(ys) - 0.15, max(ys) + 0.15
    return LayoutDesign(
        product=product.name,
        robot=robot.name,
        tls=tls,
        parts=parts,
        belt_y_m=belt_y,
        tl1_x_m=tl1_x,
        pitch_m=pitch,
        station_xy_m=station_xy,
        station_size_m=station,
        sibling_gap_m=gap,
        table_center_m=(round((lo_x + hi_x) / 2, 3), round((lo_y + hi_y) / 2, 3)),
        table_size_m=(round(hi_x - lo_x, 3), round(hi_y - lo_y, 3)),
    )


def layout_of(design: LayoutDesign, product: Product, source: str = "<layout init>") -> CellLayout:
    """The :class:`CellLayout` a design's file loads as."""
    return parse_layout(
        parse_toml(layout_toml(design), source, CellError), source, product, design.tls
    )


def design_layout(product: Product, tls: int, robot: RobotModel) -> LayoutDesign:
    """The first candidate layout that works (see the module docstring).

    Raises:
        CellError: if no candidate works, naming the last one's first problem.
    """
    tried = 0
    last = ""
    for gap in SIBLING_GAPS_M:
        parts = part_boxes(product, gap)
        for belt_y in BELT_Y_M:
            for mid_x in BELT_MID_X_M:
                for station in STATIONS_XY_M:
                    design = _candidate(product, tls, robot, parts, belt_y, mid_x, station, gap)
                    pm = ProcessModel(product, layout_of(design, product), robot, teach=False)
                    report = check_process_model(pm)
                    tried += 1
                    if not report.ok:
                        p = report.problems[0]
                        last = f"{p.name}: {p.reason}"
                        continue
                    problem = dry_assembly(pm)
                    if problem:
                        last = problem
                        continue
                    return _with(design, tried - 1, report)
    raise CellError(
        f"layout init: no layout found for product {product.name!r} with {tls} TLs and robot "
        f"{robot.name!r} after {tried} candidates (last: {last})"
    )


def _with(design: LayoutDesign, tried: int, report: LayoutReport) -> LayoutDesign:
    return replace(design, tried=tried, report=report)


def dry_assembly(pm: ProcessModel) -> str:
    """Plan every Pick&Place in the most crowded cell it can meet; "" if all plan, else
    the first failure."""
    product, tls = pm.product, pm.tls
    n = product.n_parts
    longest = max(range(1, n + 1), key=lambda p: pm.layout.part_geometry(p).size_m[0])
    home = pm.home_configuration_rad
    pre = product.prerequisite_masks
    for part in mount_order(product):
        # Everything that may already be mounted when ``part`` comes: every part that
        # does not need it.
        mounted = [q for q in range(1, n + 1) if q != part and not (pre[q - 1] >> (part - 1)) & 1]
        for tl in range(1, tls + 1):
            belt = [part if k == tl else longest for k in range(1, tls + 1)]
            state = tuple(q if q in mounted else 0 for q in range(1, n + 1)) + tuple(belt)
            try:
                pm.plan_action(tl, state, home)
            except PlanningError as exc:
                return f"Pick&Place of part {part} from TL {tl}: {exc}"
    return ""


def _c(code: str, comment: str) -> str:
    """``code`` with ``comment`` in the column the examples use."""
    return f"{code:<39} # {comment}"


def _vec(values: tuple[float, ...] | list[float]) -> str:
    return "[" + ", ".join(_num(v) for v in values) + "]"


def _num(v: float) -> str:
    text = f"{v:.4f}".rstrip("0")
    return text + "0" if text.endswith(".") else text


def layout_toml(design: LayoutDesign) -> str:
    """The design as a commented layout file."""
    d = design
    tl_c_x = d.tl1_x_m - (d.tls - 1) * d.pitch_m
    dist = [math.hypot(d.tl1_x_m - k * d.pitch_m, d.belt_y_m) for k in range(d.tls)]
    lines = [
        f"# Cell layout for product {d.product!r} on {d.tls} transfer locations, robot "
        f"{d.robot!r},",
        "# written by 'sbc layout init' (fields: process_models/data/README.md).",
        "# World frame: z up, table top at z = 0, robot base at the origin on the table.",
        "# Every position is in metres, every angle in radians, colours are rgba in 0..1.",
    ]
    if d.report is not None:
        r = d.report
        lines += [
            f"# Checked when written: all {len(r.points)} taught points reachable and clear "
            f"(closest {r.min_clearance_m() * 1000:.0f} mm above the",
            "# cell), and every Pick&Place planned collision-free in the most crowded cell "
            "it can meet.",
            "# Check it again after an edit: sbc layout check THIS_FILE --product ...",
        ]
    lines += [
        "",
        "[cell]",
        _c(f'product = "{d.product}"', "refuse any other product's control model"),
        _c(f"tls = {d.tls}", "the transfer locations it was made and checked for"),
        "",
        "[robot]",
        "base_xyz_m = [0.0, 0.0, 0.0]",
        "base_rpy_rad = [0.0, 0.0, 0.0]",
        "",
        "[table]",
        _c(
            f"center_xyz_m = [{_num(d.table_center_m[0])}, {_num(d.table_center_m[1])}, -0.025]",
            "top surface at z = 0",
        ),
        _c(
            f"size_m = [{_num(d.table_size_m[0])}, {_num(d.table_size_m[1])}, 0.05]",
            "robot, belt and station, with room around",
        ),
        "rgba = [0.62, 0.52, 0.40, 1.0]",
        "",
        "[belt]",
        "# TL k lies at tl1_xyz_m + (k - 1) * pitch_m * direction (a point on the belt surface).",
        f"# TL1..TL{d.tls} are {min(dist):.2f}..{max(dist):.2f} m from the robot base; they run "
        f"from x = {_num(d.tl1_x_m)} to {_num(tl_c_x)}.",
        f"tl1_xyz_m = [{_num(d.tl1_x_m)}, {_num(d.belt_y_m)}, {_num(BELT_Z_M)}]",
        "direction = [-1.0, 0.0, 0.0]            # parts travel from TL1 towards TL c",
        _c(f"pitch_m = {_num(d.pitch_m)}", f"the longest part plus {TL_GAP_M * 1000:.0f} mm"),
        "width_m = 0.12",
        "thickness_m = 0.04                      # belt box from the table top to its surface",
        "margin_m = 0.08                         # belt length beyond TL1 and TL c",
        "rgba = [0.15, 0.15, 0.15, 1.0]",
        "",
        "[station]",
        "# The product is built on the centre of its top face, arranged by its precedence rules",
        "# (on the direct predecessor, side by side with siblings, or covering several).",
        f"center_xyz_m = [{_num(d.station_xy_m[0])}, {_num(d.station_xy_m[1])}, 0.02]",
        _c(
            f"size_m = [{_num(d.station_size_m[0])}, {_num(d.station_size_m[1])}, 0.04]",
            "holds the row of parts standing on it",
        ),
        "rgba = [0.35, 0.40, 0.45, 1.0]",
        _c(f"sibling_gap_m = {_num(d.sibling_gap_m)}", "between parts side by side"),
        "",
        "[motion]",
        "approach_height_m = 0.10                # taught points above every grasp pose",
        "# TCP height above a part's bottom face when grasping: the Panda's finger pads reach",
        "# 9.5 mm below its TCP, so 14 mm keeps them 4.5 mm clear of the belt and the stack.",
        "grasp_height_m = 0.014",
        "grasp_yaw_rad = 0.0                     # TCP x axis along world x; fingers close along y",
        "# Minimum distance of the robot and the part it holds from everything else during",
        "# transit moves (grasp and place moves may come closer, without touching).",
        "clearance_m = 0.005",
        "approach_waypoints = 1                  # IK waypoint on each vertical approach",
        "",
        "[part_defaults]",
        f"size_m = [{_num(LEAF_M)}, {_num(LEAF_M)}, {_num(PART_H_M)}]",
        "",
        "# The parts: boxes for the simulation, sized so that none overhangs what it stands on",
        "# (x: along the row of its siblings, across the fingers; y: between the fingers).",
    ]
    for b in d.parts:
        lines += [
            "",
            "[[parts]]",
            _c(f"number = {b.number}", b.why),
            f"size_m = {_vec(b.size_m)}",
            f"rgba = {_vec(b.rgba)}",
        ]
    return "\n".join(lines) + "\n"


def table_rows(report: LayoutReport) -> list[str]:
    """Per taught point, one line of ``sbc layout check``'s table."""
    width = max(len(p.name) for p in report.points)
    rows = [f"{'taught point':<{width}}  reachable  clearance_mm  verdict"]
    for p in report.points:
        reach = "yes" if p.reachable else "no"
        clear = f"{p.clearance_m * 1000:.1f}" if p.reachable else "-"
        kind = " (grasp)" if p.near_surface and p.reachable else ""
        verdict = "ok" + kind if p.ok else p.reason
        rows.append(f"{p.name:<{width}}  {reach:<9}  {clear:>12}  {verdict}")
    return rows


def design_summary(design: LayoutDesign) -> dict[str, object]:
    """The figures ``sbc layout init`` prints."""
    r = design.report
    out: dict[str, object] = {
        "product": design.product,
        "robot": design.robot,
        "tls": design.tls,
        "pitch_m": design.pitch_m,
        "sibling_gap_m": design.sibling_gap_m,
        "candidates_rejected": design.tried,
    }
    if r is not None:
        out["taught_points"] = len(r.points)
        out["min_clearance_mm"] = round(r.min_clearance_m() * 1000, 1)
    out["largest_part_m"] = max(float(np.max(b.size_m[:2])) for b in design.parts)
    return out
