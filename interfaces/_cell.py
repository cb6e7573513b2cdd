"""Cell geometry shared by the built-in backends: where parts lie, when they count as
grasped or mounted.

The :class:`~sbc.kernel.contracts.CellSpec` gives the positions; this module fixes the
*measurement* rules, so the kinematic and the PyBullet backends report the same
observation for the same physical situation.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sbc.kernel.contracts import CellSpec
from sbc.kernel.errors import CellError

#: A mounted part must lie within this distance of its mount position (acceptance).
MOUNT_TOL_M = 0.005
#: ... and within this rotation of its mount orientation.
MOUNT_TOL_RAD = math.radians(3.0)
#: The station fixture takes hold of a released part within this distance of its mount
#: position (it then stays exactly where it was released).
CAPTURE_TOL_M = 0.010
#: ... and within this rotation.
CAPTURE_TOL_RAD = math.radians(5.0)
#: The gripper grasps a part when the TCP lies inside the part's box grown by this margin.
GRASP_MARGIN_M = 0.005


def rotation_angle(r: np.ndarray) -> float:
    """Angle [rad] of the rotation matrix ``r`` (0 = identity)."""
    c = (float(np.trace(r[:3, :3])) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


def pose(position: Any, rotation: Any | None = None) -> np.ndarray:
    """A 4x4 pose from a position and an optional 3x3 rotation."""
    t = np.eye(4)
    t[:3, 3] = np.asarray(position, dtype=float)
    if rotation is not None:
        t[:3, :3] = np.asarray(rotation, dtype=float)
    return t


class CellGeometry:
    """Positions and measurement rules of one cell.

    Part poses are the poses of a part's box centre, axis-aligned with the world when it
    lies on the belt or sits at the station (identity orientation).

    Args:
        cell: The cell description.
        n_parts: Number of parts n of the product.

    Raises:
        CellError: if the cell does not describe every part.
    """

    def __init__(self, cell: CellSpec, n_parts: int) -> None:
        self.cell = cell
        self.tls = int(cell.tls)
        self.n_parts = n_parts
        if cell.n_parts < n_parts or len(cell.mount_centers_m) < n_parts:
            raise CellError(f"layout {cell.source}: describes {cell.n_parts} parts, need {n_parts}")
        self.sizes = {p: np.asarray(cell.part_sizes_m[p - 1], float) for p in range(1, n_parts + 1)}
        self.colours = {p: tuple(cell.part_rgba[p - 1]) for p in range(1, n_parts + 1)}
        self.tl_surface = [np.asarray(x, dtype=float) for x in cell.tl_positions_m]
        self.mount_centres = {
            p: np.asarray(cell.mount_centers_m[p - 1], float) for p in range(1, n_parts + 1)
        }
        pitch = (
            float(np.linalg.norm(self.tl_surface[1] - self.tl_surface[0])) if self.tls > 1 else 0.1
        )
        #: A part lies on TL k when its centre is this close (horizontally) to TL k.
        self.tl_radius_m = min(0.4 * pitch, 0.03)
        # The belt's own clock (used only when cell.belt_continuous).
        d = np.asarray(cell.belt_direction, dtype=float)
        self.belt_direction = d / float(np.linalg.norm(d))
        self.belt_pitch_m = float(cell.belt_pitch_m) if self.tls == 1 else pitch
        self.belt_speed_m_s = self.belt_pitch_m / float(cell.belt_cycle_s)
        # The belt box spans the TLs and the same margin beyond TL 1 and TL c
        # (process_models.layout), so its end lies half the rest of its length past TL c.
        span = (self.tls - 1) * self.belt_pitch_m
        self.belt_end_m = span + 0.5 * (float(cell.belt.size_m[0]) - span)

    def moving_part_pose(self, part: int, travel_m: float) -> np.ndarray:
        """Pose of ``part`` on a continuous belt, ``travel_m`` along it from TL 1."""
        t = self.tl_part_pose(1, part)
        t[:3, 3] += travel_m * self.belt_direction
        return t

    def past_belt_end(self, travel_m: float) -> bool:
        """Whether a part ``travel_m`` along the belt from TL 1 has its centre at or past
        the belt's end (it would tip off there: the belt removes it)."""
        return travel_m >= self.belt_end_m - 1e-9

    def over_belt(self, part: int, part_pose: np.ndarray) -> bool:
        """Whether ``part``'s centre lies over the belt's surface, at most 0.1 m above
        where it rests on it (what a continuous belt supports, anywhere along it); 5 mm
        below it too, where a simulated contact presses it in."""
        belt = self.cell.belt
        yaw = float(belt.yaw_rad)
        rel = np.asarray(part_pose[:3, 3], float) - np.asarray(belt.center_xyz_m, float)
        along = math.cos(yaw) * rel[0] + math.sin(yaw) * rel[1]
        across = -math.sin(yaw) * rel[0] + math.cos(yaw) * rel[1]
        rest = float(self.tl_part_pose(1, part)[2, 3])
        flat = abs(along) <= belt.size_m[0] / 2 and abs(across) <= belt.size_m[1] / 2
        return bool(flat and -0.005 <= rel[2] + belt.center_xyz_m[2] - rest <= 0.1)

    def tl_at(self, travel_m: float) -> int:
        """The TL (1-based) a part ``travel_m`` along a continuous belt lies on, or 0."""
        k = int(round(travel_m / self.belt_pitch_m))
        near = abs(travel_m - k * self.belt_pitch_m) <= self.tl_radius_m
        return k + 1 if near and 0 <= k < self.tls else 0

    def tl_part_pose(self, tl: int, part: int) -> np.ndarray:
        """Pose of ``part`` lying on transfer location ``tl`` (1-based)."""
        return pose(self.cell.tl_part_center_m(tl, part))

    def tl_of(self, part: int, part_pose: np.ndarray) -> int:
        """The TL (1-based) a free part at ``part_pose`` lies on, or 0 if none."""
        c = part_pose[:3, 3]
        for k, s in enumerate(self.tl_surface, start=1):
            dz = c[2] - s[2]
            if np.hypot(c[0] - s[0], c[1] - s[1]) <= self.tl_radius_m and 0.0 <= dz <= 0.1:
                return k
        return 0

    def mount_error(self, part: int, part_pose: np.ndarray) -> tuple[float, float]:
        """Position [m] and rotation [rad] error of ``part`` against its mount pose."""
        dist = float(np.linalg.norm(part_pose[:3, 3] - self.mount_centres[part]))
        return dist, rotation_angle(part_pose[:3, :3])

    def is_mounted(self, part: int, part_pose: np.ndarray) -> bool:
        """Whether ``part`` at ``part_pose`` counts as mounted (5 mm, 3 degrees)."""
        d, a = self.mount_error(part, part_pose)
        return d <= MOUNT_TOL_M and a <= MOUNT_TOL_RAD

    def is_captured(self, part: int, part_pose: np.ndarray) -> bool:
        """Whether the station fixture takes hold of ``part`` released at ``part_pose``."""
        d, a = self.mount_error(part, part_pose)
        return d <= CAPTURE_TOL_M and a <= CAPTURE_TOL_RAD

    def tcp_in_part(self, part: int, part_pose: np.ndarray, tcp: np.ndarray) -> bool:
        """Whether the TCP position lies inside the part's box grown by the grasp margin."""
        local = part_pose[:3, :3].T @ (np.asarray(tcp[:3, 3]) - part_pose[:3, 3])
        return bool(np.all(np.abs(local) <= self.sizes[part] / 2 + GRASP_MARGIN_M))

    def supports(self, part: int) -> tuple[object, ...]:
        """What ``part`` rests on at its mount pose: ``"station"`` and/or ``("mount", q)``
        for each mounted part ``q`` whose top it sits on (overlapping it in x and y)."""
        tol = 1e-4  # layouts stack parts exactly; this only absorbs rounding
        centre, size = self.mount_centres[part], self.sizes[part]
        bottom = centre[2] - size[2] / 2
        out: list[object] = []
        for q in range(1, self.n_parts + 1):
            cq, sq = self.mount_centres[q], self.sizes[q]
            overlap = all(abs(centre[i] - cq[i]) < (size[i] + sq[i]) / 2 - 1e-9 for i in (0, 1))
            if q != part and overlap and abs(cq[2] + sq[2] / 2 - bottom) < tol:
                out.append(("mount", q))
        station = self.cell.station
        if abs(station.center_xyz_m[2] + station.size_m[2] / 2 - bottom) < tol:
            out.append("station")
        return tuple(out)
