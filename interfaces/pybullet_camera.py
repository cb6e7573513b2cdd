"""Pictures of the PyBullet backend's cell: the named camera views placed from the cell's
geometry (:func:`fit_camera` fits the points a view must show), explicit cameras, and
TinyRenderer images. A layer of :class:`~interfaces.pybullet_backend.PyBulletInterface`.
"""

from __future__ import annotations

import math

import numpy as np

from interfaces._quiet_pybullet import pb
from interfaces.pybullet_state import _PyBulletState
from interfaces.pybullet_visuals import RobotVisuals
from sbc.kernel.contracts import CAMERA_VIEWS, Camera
from sbc.kernel.errors import ConfigError, InterfaceError


def fit_camera(
    points: np.ndarray,
    back: np.ndarray,
    vfov_deg: float,
    aspect: float,
    margin: float = 0.06,
    top: float = 0.12,
) -> tuple[np.ndarray, np.ndarray]:
    """Eye and target of a camera looking along ``-back`` (z up) that shows every point
    of ``points`` with ``margin`` of the picture's half-size to spare (and ``top`` more
    at the top, where a recording's overlay goes), as close as it can.

    A pinhole camera: the distance is bisected until the points just fit, the target
    moved so that their picture is centred.
    """
    back = np.asarray(back, dtype=float) / np.linalg.norm(back)
    fwd = -back
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    tan_v = math.tan(math.radians(vfov_deg) / 2)
    target = (points.min(axis=0) + points.max(axis=0)) / 2

    def extent(eye: np.ndarray) -> tuple[float, float, float, float]:
        rel = points - eye
        z = rel @ fwd
        x = (rel @ right) / (z * tan_v * aspect)
        y = (rel @ up) / (z * tan_v)
        return float(x.min()), float(x.max()), float(y.min()), float(y.max())

    for _ in range(3):
        lo, hi = 0.05, 10.0
        for _ in range(40):
            d = (lo + hi) / 2
            x0, x1, y0, y1 = extent(target + back * d)
            if min(x0, y0) >= -1 + margin and x1 <= 1 - margin and y1 <= 1 - margin - top:
                hi = d
            else:
                lo = d
        eye = target + back * hi
        x0, x1, y0, y1 = extent(eye)
        # Centre the picture: move the target by the offset's share at its distance.
        z = float((target - eye) @ fwd)
        target = (
            target + right * (x0 + x1) / 2 * z * tan_v * aspect + up * (y0 + y1) / 2 * z * tan_v
        )
    return target + back * hi, target


class _Camera(_PyBulletState):
    """Camera views and rendering."""

    def camera(
        self, view: str | Camera = "cell", aspect: float = 4 / 3
    ) -> tuple[list[float], list[float], float]:
        """Eye, target and vertical field of view [deg] of a camera: one of
        :data:`~sbc.kernel.contracts.CAMERA_VIEWS`, placed from the cell's geometry (``work``
        fits the belt and the station into a picture of width/height ``aspect``), or an
        explicit :class:`~sbc.kernel.contracts.Camera`.

        Raises:
            ConfigError: for an unknown view name.
        """
        if isinstance(view, Camera):
            return list(view.eye_m), list(view.target_m), float(view.fov_deg)
        st = np.asarray(self.cell.station.center_xyz_m, dtype=float)
        tls = np.asarray(self.geometry.tl_surface)
        base = np.asarray(self.robot.base_pose)[:3, 3]
        if view == "station":
            target = st + np.array([0.0, 0.0, 0.05])
            return (target + np.array([0.25, -0.25, 0.2])).tolist(), target.tolist(), 50.0
        if view == "belt":
            target = tls.mean(axis=0) + np.array([0.0, 0.0, 0.02])
            span = float(np.ptp(tls[:, 0])) + float(np.ptp(tls[:, 1])) + 0.25
            return (target + np.array([0.9, 0.3, 0.6]) * span).tolist(), target.tolist(), 40.0
        if view == "work":
            # Belt and station from in front of the robot, as close as fits them: the
            # parts are what this view is for.
            half = np.asarray(self.cell.station.size_m) / 2
            corners = [st + half * np.array([sx, sy, 1.0]) for sx in (-1, 1) for sy in (-1, 1)]
            ends = [tls[0] - self._belt_step(), tls[-1] + self._belt_step()]
            pts = np.vstack([tls, *ends, *corners, *(p + [0, 0, 0.06] for p in tls)])
            eye, target = fit_camera(pts, np.array([0.45, -0.25, 0.86]), 40.0, aspect)
            return eye.tolist(), target.tolist(), 40.0
        if view == "top":
            pts = np.vstack([tls, st, base])
            target = pts.mean(axis=0)
            return (target + np.array([0.001, 0.0, 1.6])).tolist(), target.tolist(), 45.0
        if view != "cell":
            raise ConfigError(
                f"camera view {view!r}: expected one of {', '.join(CAMERA_VIEWS)} or an eye and "
                "a target"
            )
        bodies = [base, st, *tls]
        target = np.mean(bodies, axis=0) + np.array([-0.05, 0.0, 0.2])
        return (target + np.array([1.15, -0.3, 0.7])).tolist(), target.tolist(), 50.0

    def _belt_step(self) -> np.ndarray:
        """Half a part's length along the belt, at its ends (what the work view shows)."""
        if self.geometry.tls > 1:
            d = self.geometry.tl_surface[-1] - self.geometry.tl_surface[0]
            return d / np.linalg.norm(d) * 0.06
        return np.array([0.06, 0.0, 0.0])

    def render_rgb(self, width: int, height: int, view: str | Camera = "cell") -> np.ndarray:
        """An RGB image (h, w, 3) from a camera (see :meth:`camera`), rendered with
        TinyRenderer."""
        c = self._c()
        if not self.gui:
            if self._visuals is None:
                self._visuals = RobotVisuals(c, self._robot, self._urdf)
            self._visuals.follow()
        eye, target, fov = self.camera(view, width / height)
        up = [0, 0, 1] if abs(eye[0] - target[0]) + abs(eye[1] - target[1]) > 1e-2 else [1, 0, 0]
        vm = pb.computeViewMatrix(eye, target, up, physicsClientId=c)
        pm = pb.computeProjectionMatrixFOV(fov, width / height, 0.05, 6.0, physicsClientId=c)
        try:
            _, _, rgba, _, _ = pb.getCameraImage(
                width,
                height,
                vm,
                pm,
                renderer=pb.ER_TINY_RENDERER,
                flags=pb.ER_NO_SEGMENTATION_MASK,
                shadow=0,
                lightDirection=[0.4, -0.6, 1.0],
                physicsClientId=c,
            )
        except pb.error as exc:
            raise InterfaceError(f"pybullet: render: {exc}") from None
        return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3]
