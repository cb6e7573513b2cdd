"""Checking a layout point by point: is every taught point reachable, and how much room
does it leave? (``sbc layout check``, ``sbc view``, ``sbc layout init``)

Building a :class:`~process_models.model.ProcessModel` stops at the first taught point
that fails. :func:`check_layout` goes on: it solves every taught point the cell uses
(home; above each TL, the approach waypoints and the grasp pose of each part on it;
the same for each part's mount pose at the station) by the same IK, seeded the same way,
and checks each one in the collision world of the empty cell with the margins the
planner uses. For each point it reports whether it is reachable, what it collides with,
and its clearance: the smallest distance of the robot from the cell and from itself.
A grasp or place pose (and its approach waypoints) comes close to the belt or the
stack by design; it is checked without the layout's clearance, like the planner's grasp
and place moves.

The margins are the planner's (:func:`applied_margins`): a point above the cell must be
``clearance_m + STEP_M / 2 + TRACKING_M + snap slack`` from everything (11.5 mm with the
default 5 mm clearance: the line checks keep ``clearance_m`` between samples 1 cm apart,
for a robot within :data:`~process_models.collision.TRACKING_M` of its commanded path,
from starts within :data:`~process_models.collision.SNAP_TOL_RAD` of the point), a grasp
or place pose ``CONTACT_STEP_M / 2 + snap slack``; messages and figures state those
numbers.

When every taught point is usable, :func:`check_layout` then plans every move a run can
need (:mod:`process_models.move_check`), so a layout that passes does not fail mid-run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from process_models.collision import (
    CONTACT_STEP_M,
    STEP_M,
    TRACKING_M,
    CollisionWorld,
    Scene,
    min_distance,
    pair_names,
    query,
)
from process_models.layout import CellLayout
from process_models.model import ProcessModel
from process_models.move_check import MoveReport, check_moves
from process_models.robot import RobotModel
from sbc.kernel.errors import PlanningError
from sbc.kernel.product import Product


@dataclass(frozen=True)
class PointReport:
    """One taught point of a layout.

    Attributes:
        name: Its name, as errors name it (``above TL 2``, ``at the station (part 3)``).
        pose: 4x4 world TCP pose it stands for.
        q: Its joint configuration (None: unreachable).
        near_surface: A grasp or place pose or one of its approach waypoints (checked
            without the layout's clearance).
        part: The part grasped or placed there (0: none).
        tl: The TL it serves (0: home or the station).
        collision: The colliding bodies (``panda_hand - belt``), or "".
        clearance_m: Smallest distance of the robot from the cell and from itself
            (``nan`` if unreachable).
        reason: Why it is not usable ("" if it is).
    """

    name: str
    pose: np.ndarray = field(repr=False)
    q: np.ndarray | None = field(repr=False)
    near_surface: bool
    part: int = 0
    tl: int = 0
    collision: str = ""
    clearance_m: float = math.nan
    reason: str = ""

    @property
    def reachable(self) -> bool:
        """Whether IK solved it."""
        return self.q is not None

    @property
    def ok(self) -> bool:
        """Reachable and free of collisions (within the planner's margins)."""
        return not self.reason


@dataclass(frozen=True)
class LayoutReport:
    """Every taught point of a layout (see :func:`check_layout`).

    Attributes:
        source: The layout file.
        robot: The robot's name.
        tls: Transfer locations c.
        clearance_m: The layout's ``motion.clearance_m``.
        points: Per taught point, in the order the cell teaches them.
    """

    source: str
    robot: str
    tls: int
    clearance_m: float
    points: tuple[PointReport, ...]
    margins_m: tuple[float, float] = (math.nan, math.nan)
    moves: tuple[MoveReport, ...] = ()

    @property
    def ok(self) -> bool:
        """Whether every taught point is usable and every checked move plans."""
        return all(p.ok for p in self.points) and all(m.ok for m in self.moves)

    @property
    def problems(self) -> tuple[PointReport, ...]:
        """The points that are not usable."""
        return tuple(p for p in self.points if not p.ok)

    def min_clearance_m(self, near_surface: bool = False) -> float:
        """Smallest clearance of the reachable points above the cell (``near_surface``:
        of the grasp and place poses instead); ``inf`` if there are none."""
        values = [
            p.clearance_m
            for p in self.points
            if p.reachable and p.near_surface == near_surface and math.isfinite(p.clearance_m)
        ]
        return min(values, default=math.inf)

    def summary(self) -> dict[str, object]:
        """The figures ``sbc layout check`` prints."""
        first = self.problems[0] if self.problems else None
        out: dict[str, object] = {
            "layout": self.source,
            "robot": self.robot,
            "tls": self.tls,
            "taught_points": len(self.points),
            "unreachable": sum(not p.reachable for p in self.points),
            "colliding": sum(p.reachable and not p.ok for p in self.points),
            "min_clearance_mm": _mm(self.min_clearance_m()),
            "min_grasp_clearance_mm": _mm(self.min_clearance_m(near_surface=True)),
            "layout_clearance_mm": round(1000 * self.clearance_m, 2),
            "taught_point_margin_mm": round(1000 * self.margins_m[0], 2),
            "grasp_point_margin_mm": round(1000 * self.margins_m[1], 2),
            "moves_planned": len(self.moves),
            "moves_with_detour": sum(m.detour > 0 for m in self.moves if m.ok),
            "moves_failing": sum(not m.ok for m in self.moves),
            "ok": self.ok,
        }
        failing = [m for m in self.moves if not m.ok]
        if first is not None:
            out["first_problem"] = f"{first.name}: {first.reason}"
        elif failing:
            out["first_problem"] = f"{failing[0].name}: {failing[0].reason}"
        return out


def _mm(value: float) -> float | str:
    return round(1000 * value, 1) if math.isfinite(value) else "n/a"


def check_layout(product: Product, layout: CellLayout, robot: RobotModel) -> LayoutReport:
    """Check every taught point of ``layout`` for ``product`` and ``robot``.

    Never raises for a point that fails: the report says which and why.

    Raises:
        CellError: if the layout does not fit the product, or the robot's home does not.
    """
    pm = ProcessModel(product, layout, robot, teach=False)
    report = check_process_model(pm)
    if not report.ok:
        return report
    return replace(report, moves=check_moves(pm))


def applied_margins(world: CollisionWorld) -> tuple[float, float]:
    """The margins [m] the planner keeps at a taught point above the cell and at a grasp
    or place pose (module docstring)."""
    slack = world.snap_slack_m
    return world.clearance_m + STEP_M / 2 + TRACKING_M + slack, CONTACT_STEP_M / 2 + slack


class _Points:
    """Solves and checks taught points one by one, collecting their reports."""

    def __init__(self, pm: ProcessModel) -> None:
        self.pm = pm
        self.empty = Scene((0,) * pm.layout.tls)
        self.transit = query(pm.context.world, self.empty, contact=False)
        self.points: list[PointReport] = []

    def add(
        self,
        name: str,
        pose: np.ndarray,
        solve: Callable[[], np.ndarray],
        near: bool,
        part: int = 0,
        needs: str = "",
        tl: int = 0,
    ) -> PointReport:
        """Solve ``name`` (unless the point it is seeded from failed: ``needs`` says
        which) and check it in the empty cell."""
        if needs:
            return self._keep(
                PointReport(name, pose, None, near, part, tl, reason=f"not solved: {needs}")
            )
        try:
            q = np.asarray(solve(), dtype=float)
        except PlanningError as exc:
            return self._keep(
                PointReport(name, pose, None, near, part, tl, reason=_why(exc, self.pm, pose))
            )
        ctx, lay = self.pm.context, self.pm.layout
        hit = ctx.checker.configuration(q, self.empty, near)
        distance, k = min_distance(ctx.world, ctx.checker.data, q, self.transit)
        reason = ""
        if hit is not None:
            closest = pair_names(ctx.world, k) if k >= 0 else (hit.first, hit.second)
            if distance <= 0:
                depth = f"{-distance * 1000:.1f} mm deep"
                reason = f"collides with {hit} ({closest[0]} - {closest[1]} {depth})"
            else:
                margin = applied_margins(ctx.world)[1 if near else 0]
                why = (
                    "the grasp/place margin: half the 4 mm check step"
                    if near
                    else f"clearance_m {lay.clearance_m * 1000:g} mm + half the 10 mm check step "
                    f"+ {TRACKING_M * 1000:g} mm tracking allowance"
                )
                reason = (
                    f"too close to {hit} ({closest[0]} - {closest[1]} "
                    f"{distance * 1000:.1f} mm apart; the planner keeps {margin * 1000:.1f} mm "
                    f"here: {why} + {ctx.world.snap_slack_m * 1000:.1f} mm start slack)"
                )
        return self._keep(
            PointReport(
                name,
                self.pm.robot.fk(q),
                q,
                near,
                part,
                tl,
                str(hit or ""),
                float(distance),
                reason,
            )
        )

    def _keep(self, report: PointReport) -> PointReport:
        self.points.append(report)
        return report

    def descent(self, tl: int, part: int, needs: str) -> None:
        """The grasp pose (``tl`` 0: the mount pose) of ``part`` and its approach
        waypoints."""
        lay, taught = self.pm.layout, self.pm.context.taught
        if tl:
            top, bottom = lay.tl_approach_pose(tl), lay.tl_pose(tl, part)
            at_name, label = f"at TL {tl} (part {part})", f"of TL {tl} (part {part})"
            at = self.add(at_name, bottom, lambda: taught.tl_at(tl, part), True, part, needs, tl)

            def descent() -> tuple[np.ndarray, ...]:
                return taught.tl_descent(tl, part)

        else:
            top, bottom = lay.mount_approach_pose(part), lay.mount_pose(part)
            at_name, label = f"at the station (part {part})", f"of the station (part {part})"
            at = self.add(at_name, bottom, lambda: taught.station_at(part), True, part, needs)

            def descent() -> tuple[np.ndarray, ...]:
                return taught.station_descent(part)

        waypoint_needs = needs or (
            "" if at.reachable else f"its grasp pose {at_name!r} is unreachable"
        )
        k = lay.approach_waypoints
        for i in range(1, k + 1):
            pose = top.copy()
            pose[:3, 3] = top[:3, 3] + (bottom[:3, 3] - top[:3, 3]) * (i / (k + 1))
            solve = lambda i=i: descent()[i - 1]  # noqa: E731
            self.add(f"approach waypoint {i} {label}", pose, solve, True, part, waypoint_needs, tl)


def check_process_model(pm: ProcessModel) -> LayoutReport:
    """:func:`check_layout` of a process model built with ``teach=False``."""
    lay, taught = pm.layout, pm.context.taught
    pts = _Points(pm)
    pts.add("home", pm.robot.fk(taught.home_rad), lambda: taught.home_rad, False)
    n = len(lay.parts)
    for tl in range(1, lay.tls + 1):
        name = f"above TL {tl}"
        above = pts.add(name, lay.tl_approach_pose(tl), partial(taught.tl_above, tl), False, tl=tl)
        for part in range(1, n + 1):
            pts.descent(
                tl, part, "" if above.reachable else f"its approach point {name!r} is unreachable"
            )
    for part in range(1, n + 1):
        name = f"above the station (part {part})"
        pose = lay.mount_approach_pose(part)
        above = pts.add(name, pose, partial(taught.station_above, part), False, part)
        pts.descent(
            0, part, "" if above.reachable else f"its approach point {name!r} is unreachable"
        )
    return LayoutReport(
        str(lay.source),
        pm.robot.name,
        lay.tls,
        float(lay.clearance_m),
        tuple(pts.points),
        applied_margins(pm.context.world),
    )


def _why(exc: PlanningError, pm: ProcessModel, pose: np.ndarray) -> str:
    """The IK failure in words: how far the pose is from the robot base, and how close
    IK came."""
    base = np.asarray(pm.robot.base_pose)[:3, 3]
    distance = float(np.linalg.norm(np.asarray(pose)[:3, 3] - base))
    message = str(exc)
    best = message[message.find("(best error") :] if "(best error" in message else ""
    return (
        f"unreachable: no joint configuration within the limits puts the TCP there, tool "
        f"down {best} -- the pose is {distance:.3f} m from the robot base"
    )
