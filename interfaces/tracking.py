"""How closely a backend's robot followed the commanded motion: the TCP's largest
distance from where it was commanded to be at the same instant (lag included), and from
the commanded TCP path as a curve (what the clearance depends on: a TCP that lags but
stays on the path sweeps the checked volume)."""

from __future__ import annotations

from typing import Any

import numpy as np


class Tracking:
    """The worst tracking error over the segments :meth:`add` was given."""

    def __init__(self) -> None:
        self.max_error_m = 0.0
        self.max_path_deviation_m = 0.0

    def add(self, commanded: np.ndarray, measured: np.ndarray) -> None:
        """One segment: the commanded and the measured TCP positions (n, 3) per step."""
        if len(commanded) == 0:
            return
        self.max_error_m = max(
            self.max_error_m, float(np.max(np.linalg.norm(measured - commanded, axis=1)))
        )
        self.max_path_deviation_m = max(
            self.max_path_deviation_m, float(np.max(path_distances(commanded, measured)))
        )

    def figures(self) -> dict[str, Any]:
        """What ``sbc run`` prints."""
        return {
            "max_tracking_error_mm": round(1000 * self.max_error_m, 2),
            "max_path_deviation_mm": round(1000 * self.max_path_deviation_m, 2),
        }


def path_distances(path: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance of each of ``points`` (m, 3) from the polyline ``path`` (n, 3)."""
    if len(path) == 1:
        return np.linalg.norm(points - path[0], axis=1)
    a, b = path[:-1], path[1:]
    ab = b - a
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    # (m, n-1): the projection of every point on every piece, clamped to the piece.
    t = np.einsum("mij,ij->mi", points[:, None, :] - a[None], ab) / denom
    t = np.clip(t, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - closest, axis=2), axis=1)
