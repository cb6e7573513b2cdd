"""What a run measured, as ``sbc run`` prints it: mount accuracy, contacts and
clearance, and the task log."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sbc.kernel.contracts import CellSpec, Interface


def accuracy_report(iface: Interface, cell: CellSpec, n_parts: int) -> dict[str, Any]:
    """Worst mount error of the placed parts, if the backend measures part poses."""
    from interfaces._cell import CellGeometry
    from sbc.kernel.contracts import ReportsPartPoses

    poses = iface.part_poses() if isinstance(iface, ReportsPartPoses) else None
    if not poses:
        return {}
    geometry = CellGeometry(cell, n_parts)
    errors = [geometry.mount_error(p, t) for p, t in poses.items()]
    return {
        "max_mount_error_mm": round(1000 * max(e[0] for e in errors), 3),
        "max_mount_error_deg": round(math.degrees(max(e[1] for e in errors)), 3),
    }


def collision_report(iface: Interface, cell: CellSpec) -> dict[str, Any]:
    """Robot contacts and the clearance kept, if the backend measures them."""
    from sbc.kernel.contracts import ReportsCollisions

    if not isinstance(iface, ReportsCollisions):
        return {}
    report = iface.collision_report()
    out: dict[str, Any] = {"collisions": report.collisions}
    if report.events:
        # Pair, depth, cycle and move of the first few (the log has every one).
        out["collision_pairs"] = "; ".join(str(e) for e in report.events[:5])
    elif report.pairs:
        out["collision_pairs"] = "; ".join(f"{a} - {b}" for a, b in report.pairs)
    measured = report.min_clearance_m
    out["min_clearance_mm"] = round(1000 * measured, 2) if math.isfinite(measured) else "n/a"
    out["layout_clearance_mm"] = round(1000 * float(cell.clearance_m), 2)
    grasp = report.min_contact_clearance_m
    if math.isfinite(grasp):
        # Grasp and place moves, against every body their rules do not allow.
        out["min_grasp_clearance_mm"] = round(1000 * grasp, 2)
    return out


def tracking_report(iface: Interface) -> dict[str, Any]:
    """How closely the robot followed its commanded motion, if the backend measures it
    (a backend with physics: ``tracking_report()``, see :mod:`interfaces.tracking`)."""
    report = getattr(iface, "tracking_report", None)
    return dict(report()) if callable(report) else {}


def grasp_report(iface: Interface) -> dict[str, Any]:
    """How many grasps took a part and on how many the fingers touched it, if the
    backend measures it (``grasp_report()``: PyBullet)."""
    report = getattr(iface, "grasp_report", None)
    return dict(report()) if callable(report) else {}


def task_log_text(records: Sequence[Any]) -> str:
    """A run's task log as JSON lines: cycle, state, action, task, simulated time."""
    lines = [
        json.dumps(
            {
                "cycle": r.cycle,
                "state": list(r.state),
                "action": r.action,
                "task": r.task.to_dict(),
                "sim_time_s": round(r.sim_time_s, 6),
            }
        )
        for r in records
    ]
    return "\n".join(lines) + "\n"
