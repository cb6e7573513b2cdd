"""What every part of the PyBullet backend shares: pose conversions between PyBullet and
4x4 matrices, and :class:`_PyBulletState`, the base of
:class:`~interfaces.pybullet_backend.PyBulletInterface`'s layers (contacts, stepping,
the world, the camera), which declares the state they share and checks the connection.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from interfaces._cell import CellGeometry
from interfaces._quiet_pybullet import pb
from interfaces.tracking import Tracking
from sbc.kernel.contacts import ContactLedger
from sbc.kernel.contracts import CellSpec, MotionModel, RobotSpec
from sbc.kernel.errors import ConnectionLostError, InterfaceError
from sbc.kernel.feed import PartFeed
from sbc.kernel.product import Product

if TYPE_CHECKING:
    from interfaces.pybullet_visuals import RobotVisuals


def _mat_from_quat(q: Any) -> np.ndarray:
    return np.array(pb.getMatrixFromQuaternion(q)).reshape(3, 3)


def _quat_from_mat(r: np.ndarray) -> tuple[float, float, float, float]:
    """PyBullet's quaternion (x, y, z, w) of a 3x3 rotation matrix.

    Bar-Itzhack's method: the unit quaternion is the eigenvector of the largest
    eigenvalue of a symmetric 4x4 matrix of ``r``'s entries, which holds also for a
    matrix that is orthonormal only to rounding (a product of poses); w >= 0.
    """
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(r, dtype=float)[:3, :3]
    # The lower triangle (eigh reads no other), scaled by 1/3: eigenvalues in [-1, 1].
    k = np.array(
        [
            [a - e - i, 0.0, 0.0, 0.0],
            [b + d, e - a - i, 0.0, 0.0],
            [c + g, f + h, i - a - e, 0.0],
            [h - f, c - g, d - b, a + e + i],
        ]
    )
    k /= 3.0
    values, vectors = np.linalg.eigh(k)
    x, y, z, w = vectors[:, int(np.argmax(values))]
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    return (float(x), float(y), float(z), float(w))


def _pose(pos: Any, quat: Any) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _mat_from_quat(quat)
    t[:3, 3] = pos
    return t


#: A finger touches the part it closed on when at most this far from it [m]: the
#: fingers stop on the part's faces (PyBullet leaves resting bodies 0..0.1 mm apart).
FINGER_TOUCH_M = 5e-4


@dataclass(frozen=True)
class FingerGrasp:
    """One close of the gripper on a part: each finger's distance from it [m] once the
    fingers stopped (empty for a robot without finger joints) and whether the part was
    taken (a robot with fingers takes it only if every finger touches it)."""

    part: int
    gaps: tuple[float, ...]

    @property
    def touching(self) -> bool:
        """Whether every finger touches the part (False without fingers)."""
        return bool(self.gaps) and max(self.gaps) <= FINGER_TOUCH_M

    @property
    def taken(self) -> bool:
        """Whether the part was taken: a robot without fingers always takes it."""
        return not self.gaps or self.touching


class _PyBulletState:
    """The state of a :class:`~interfaces.pybullet_backend.PyBulletInterface`: its
    options (set by ``__init__``) and the simulated cell (set by ``_build``)."""

    product: Product
    cell: CellSpec
    geometry: CellGeometry
    robot: RobotSpec
    motion: MotionModel
    home_rad: np.ndarray
    gui: bool
    dt: float
    solver_iterations: int
    belt_cycle_s: float
    gripper_s: float
    position_gain: float
    force_scale: float
    skip_rest: bool
    _names: tuple[str, ...]
    _cid: int | None
    _listeners: list[Callable[[float], None]]
    _urdf: str
    _seeded: bool
    # The cell, built by _build.
    _table: int
    _belt_body: int
    _station: int
    _names_of: dict[int, str]
    _robot: int
    _visuals: RobotVisuals | None  # the robot's looks, once a picture was taken
    _mount_links: set[int]
    _link_names: dict[int, str]
    _arm: list[int]
    _fingers: list[int]
    _tcp_link: int
    _tcp_offset: np.ndarray
    _forces: list[float]
    _finger_forces: list[float]
    _finger_speeds: list[float]
    _target: np.ndarray
    _target_vel: list[float]
    _finger_target: list[float]
    _shapes: dict[int, tuple[int, int]]
    _parts: dict[int, int]  # body id -> part number
    _grasp: tuple[int, int] | None  # (body, constraint) while holding
    _fixed: dict[int, int]  # body -> fixture constraint at the station
    _body_pose: Callable[[int], np.ndarray]
    tcp_pose: Callable[[], np.ndarray]
    _steps: int
    _physics_steps: int
    _gripper_links: set[int]  # links rigidly attached to the TCP link, and the fingers
    _finger_links: set[int]
    _finger_groups: list[set[int]]  # per finger joint: its link and the links fixed to it
    _standing: dict[int, float]  # robot link -> its distance from the table at home
    _grasp_gaps: list[FingerGrasp]  # every close on a part since reset
    _ledger: ContactLedger
    _touching: set[tuple[str, str]]  # pairs in a counted contact at the last step
    _handled: int | None  # the part the current grasp/place move handles
    _support: set[int]  # bodies the held part may touch during this move
    _clearance: float
    _contact_clearance: float
    _tracking: Tracking
    _phase: str  # "transit", "contact" (grasp/place move) or "hold"
    _feed: PartFeed
    _wall0: float

    # A continuous belt (interfaces.pybullet_backend) moves its parts around every
    # physics step; an indexed one does nothing here.
    def _belt_before_step(self) -> None:
        """Before a physics step: the belt carries its parts (continuous belt)."""

    def _belt_after_step(self) -> None:
        """After a physics step: the belt's tick, if it is one (continuous belt)."""

    def _pose_after(self, body: int, seconds: float) -> np.ndarray:
        """Where ``body`` will be after ``seconds`` if nothing but the belt moves it."""
        return self._body_pose(body)

    def _c(self, seeded: bool = True) -> int:
        if self._cid is None:
            raise InterfaceError("pybullet interface: not connected (call connect() first)")
        if not pb.isConnected(physicsClientId=self._cid):
            raise ConnectionLostError("pybullet: the physics server is gone")
        if seeded and not self._seeded:
            raise InterfaceError("pybullet interface: no run started (call reset(seed) first)")
        return self._cid
