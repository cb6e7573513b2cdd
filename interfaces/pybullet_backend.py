"""The PyBullet backend: the stand-in for the RCV middleware.

The cell is built from its :class:`~sbc.kernel.contracts.CellSpec` (table, belt, TL markers,
assembly station) and the robot from the URDF of its :class:`~sbc.kernel.contracts.RobotSpec`. Parts are box bodies
with their layout geometry; the seeded :class:`~sbc.kernel.feed.PartFeed` puts a new random
part on TL 1 every belt cycle, parts move TL 1 -> ... -> TL c and are removed when they
leave. The robot follows each trajectory under ``POSITION_CONTROL``, sampled at every
fixed simulation step (120 Hz by default, 20 solver iterations). Observations are measured from body poses.

Decisions that keep it fast and reliable (the belt and contact dynamics are not what the
simulation is for):

- The robot collides with the cell (table, belt, station, obstacles) and with the parts
  like any body; parts collide with the belt, the table, the obstacles and the robot,
  not with each other or the station (placed parts are held by the fixture). Robot
  contacts are counted (:meth:`PyBulletInterface.collision_report`): every contact of
  the robot or its held part other than the grasp contacts, which are the gripper
  touching parts and the held part touching the belt during gripper commands and grasp
  and place moves (``sbc.kernel.contracts.is_contact_move``) and for as long as such a contact
  lasts, the held part touching the robot, and the robot's base standing on the table. During transit moves the
  smallest distance of the robot and its held part from every other body is measured
  every step.
- The belt transports by teleporting parts to the next TL, then lets them settle.
- Grasping is a fixed constraint to the TCP link, created when the gripper closes while
  the TCP lies inside a part's box (+5 mm); releasing removes it. The station fixture
  takes hold of a part released within 10 mm / 5 degrees of its mount pose by a fixed
  constraint at the pose where it was released, so placed parts stay where they were
  put (mounting is then *measured*: within 5 mm / 3 degrees of the mount pose).
- No sleeps in DIRECT mode; in GUI mode the loop is paced to real time.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from trimesh import transformations

from interfaces._cell import CellGeometry
from interfaces._quiet_pybullet import connect as quiet_connect
from interfaces._quiet_pybullet import pb
from sbc.kernel.contracts import (
    CAMERA_VIEWS,
    BoxSpec,
    Camera,
    CellObservation,
    CellSpec,
    CollisionReport,
    Interface,
    JointState,
    Renders,
    ReportsCollisions,
    ReportsPartPoses,
    RobotSpec,
    TrajectorySegment,
    check_segment,
    is_contact_move,
)
from sbc.kernel.errors import ConfigError, ConnectionLostError, InterfaceError
from sbc.kernel.feed import PartFeed
from sbc.kernel.product import Product

log = logging.getLogger("sbc.interfaces.pybullet")

#: After a segment, hold its end point until every joint is this close [rad] ...
SETTLE_TOL_RAD = 1e-4
#: ... or at most this long [s].
SETTLE_MAX_S = 0.25
#: A segment whose end point is still farther than this [rad] after settling has not been
#: reached (a blocked joint, too little force): an error, never success. Settled joints
#: end within ~3e-4 rad.
REACH_TOL_RAD = 5e-3
#: While the robot holds still (a None cycle, a gripper command's end), the cell is at
#: rest once every joint moves slower than this [rad/s] and every part's centre slower
#: than ``_REST_SPEED_M_S`` [m/s] and its turn than ``_REST_PART_RAD_S`` (a freshly
#: spawned part rocks at a few mrad/s for a second: < 0.5 mm/s at its edge) ...
_REST_JOINT_RAD_S = 1e-3
_REST_SPEED_M_S = 1e-3
_REST_PART_RAD_S = 2e-2
#: ... checked every this many steps of a hold; the rest of the hold then advances the
#: clock without stepping (nothing would move: a step of a cell at rest returns it).
_REST_CHECK_STEPS = 6

# Collision groups: environment (belt, table, obstacles), parts, the robot, the station
# (the robot's only: placed parts are held by the fixture, not by contacts).
_ENV, _PART, _ROBOT, _STATION = 1, 2, 4, 8
#: Distances [m] beyond this are not measured as clearance (nothing is that close).
_CLEARANCE_RANGE_M = 0.1
_PART_MASS_KG = 0.05


def _mat_from_quat(q: Any) -> np.ndarray:
    return np.array(pb.getMatrixFromQuaternion(q)).reshape(3, 3)


def _quat_from_mat(r: np.ndarray) -> tuple[float, float, float, float]:
    """PyBullet's quaternion (x, y, z, w) of a 3x3 rotation matrix."""
    m = np.eye(4)
    m[:3, :3] = r
    w, x, y, z = transformations.quaternion_from_matrix(m)
    return (float(x), float(y), float(z), float(w))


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


def _pose(pos: Any, quat: Any) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _mat_from_quat(quat)
    t[:3, 3] = pos
    return t


class PyBulletInterface(Interface, Renders, ReportsPartPoses, ReportsCollisions):
    """The cell simulated in PyBullet.

    Args:
        product: The product.
        cell: The cell description.
        robot: The robot, mounted in the cell.
        gui: Open the PyBullet GUI instead of DIRECT mode (needs a display).
        rate_hz: Simulation rate; trajectories are sampled at every step. 120 Hz with
            20 solver iterations settles the arm as fast (in simulated time) as 240 Hz
            with 10 and costs 40 % less wall time per simulated second
            (``benchmarks/bench_runtime.py --rate-hz``); the physics step is most of it.
        solver_iterations: Constraint-solver iterations per step (fewer: the joints
            settle more slowly on a segment's end point).
        belt_cycle_s: Simulated duration of one belt advance (parts settle meanwhile).
        gripper_s: Simulated duration of one gripper command.
        position_gain: POSITION_CONTROL gain of the arm joints.
        force_scale: Motor force limit as a multiple of the URDF effort limits.
        skip_rest: While the robot holds still and the whole cell is at rest (joints
            slower than 1 mrad/s, parts than 1 mm/s and 20 mrad/s), let the rest of the hold pass
            without physics steps (step listeners still see every step's time). A None
            cycle is mostly rest; ``False`` steps through it (``bench_runtime.py
            --no-skip-rest`` compares). Never in GUI mode, which paces real time.
    """

    name = "pybullet"

    def __init__(
        self,
        *,
        product: Product,
        cell: CellSpec,
        robot: RobotSpec,
        gui: bool = False,
        rate_hz: float = 120.0,
        solver_iterations: int = 20,
        belt_cycle_s: float = 0.5,
        gripper_s: float = 0.2,
        position_gain: float = 1.0,
        force_scale: float = 2.0,
        skip_rest: bool = True,
    ) -> None:
        if not 30.0 <= rate_hz <= 10000.0:
            raise ConfigError(f"pybullet interface: rate_hz must lie in 30..10000, got {rate_hz}")
        if not 1 <= solver_iterations <= 1000:
            raise ConfigError(
                f"pybullet interface: solver_iterations must lie in 1..1000, got {solver_iterations}"
            )
        if not belt_cycle_s > 0 or not gripper_s >= 0:
            raise ConfigError("pybullet interface: belt_cycle_s must be > 0 and gripper_s >= 0")
        self.product = product
        self.cell = cell
        self.geometry = CellGeometry(cell, product.n_parts)
        self.robot = robot
        self.home_rad = np.array(robot.home_rad, dtype=float)
        self.gui = bool(gui)
        self.dt = 1.0 / float(rate_hz)
        self.solver_iterations = int(solver_iterations)
        self.belt_cycle_s = float(belt_cycle_s)
        self.gripper_s = float(gripper_s)
        self.position_gain = float(position_gain)
        self.force_scale = float(force_scale)
        self.skip_rest = bool(skip_rest) and not self.gui
        self._names = tuple(robot.joint_names)
        self._cid: int | None = None
        self._listeners: list[Callable[[float], None]] = []
        self._urdf = str(robot.urdf_path)
        self._seeded = False

    # -- lifecycle -----------------------------------------------------------------------
    def connect(self) -> None:
        """Start PyBullet (idempotent while connected)."""
        if self._cid is not None:
            return
        if self.gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
            # PyBullet's GUI calls exit() without an X server; fail cleanly instead.
            raise ConnectionLostError("pybullet: the GUI needs a display (DISPLAY is not set)")
        try:
            cid = quiet_connect(pb.GUI if self.gui else pb.DIRECT)
        except pb.error as exc:
            raise ConnectionLostError(f"pybullet: cannot connect ({exc})") from None
        if cid < 0:
            mode = "GUI (is there a display?)" if self.gui else "DIRECT"
            raise ConnectionLostError(f"pybullet: cannot connect in {mode} mode")
        self._cid = cid

    def reset(self, seed: int) -> None:
        """Build the cell afresh (a new simulation: runs never share physics state) for a
        run fed by ``PartFeed(n, c, seed)``."""
        self._c(seeded=False)
        self._seeded = False
        try:
            self._build(seed)
        except pb.error as exc:
            self.close()
            raise InterfaceError(f"pybullet: cannot build the cell: {exc}") from None
        except BaseException:
            self.close()  # no half-built cell keeps its physics client
            raise
        self._seeded = True

    def close(self) -> None:
        """Disconnect PyBullet (idempotent)."""
        self._seeded = False
        if self._cid is None:
            return
        cid, self._cid = self._cid, None
        with contextlib.suppress(pb.error):  # already gone (e.g. the GUI window was closed)
            pb.disconnect(physicsClientId=cid)

    def _c(self, seeded: bool = True) -> int:
        if self._cid is None:
            raise InterfaceError("pybullet interface: not connected (call connect() first)")
        if not pb.isConnected(physicsClientId=self._cid):
            raise ConnectionLostError("pybullet: the physics server is gone")
        if seeded and not self._seeded:
            raise InterfaceError("pybullet interface: no run started (call reset(seed) first)")
        return self._cid

    def _build(self, seed: int) -> None:
        c = self._cid
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        # Fixed step, deterministic pair order; same commands give the same run.
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.dt,
            numSubSteps=0,
            numSolverIterations=self.solver_iterations,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        if self.gui:
            pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=c)
        cell = self.cell
        self._table = self._static_box(cell.table, group=_ENV)
        self._belt_body = self._static_box(cell.belt, group=_ENV)
        self._station = self._static_box(cell.station, group=_STATION)
        self._names_of: dict[int, str] = {
            self._table: "table",
            self._belt_body: "belt",
            self._station: "station",
        }
        for i, box in enumerate(cell.obstacles):
            body = self._static_box(box, group=_ENV)
            self._names_of[body] = f"obstacle {box.name or i + 1!r}"
        for k in range(1, self.geometry.tls + 1):
            # Thin visual markers on the belt surface (no collision).
            x, y, z = self.geometry.tl_surface[k - 1]
            vis = pb.createVisualShape(
                pb.GEOM_BOX,
                halfExtents=[0.025, 0.025, 0.0005],
                rgbaColor=[0.95, 0.95, 0.95, 1.0],
                physicsClientId=c,
            )
            pb.createMultiBody(0, -1, vis, [x, y, z + 0.0005], physicsClientId=c)
        # The robot.
        base = np.asarray(self.robot.base_pose)
        self._robot = pb.loadURDF(
            self._urdf,
            basePosition=base[:3, 3].tolist(),
            baseOrientation=_quat_from_mat(base[:3, :3]),
            useFixedBase=True,
            flags=pb.URDF_ENABLE_CACHED_GRAPHICS_SHAPES,
            physicsClientId=c,
        )
        joints: dict[str, int] = {}
        links: dict[str, int] = {}
        efforts: dict[str, float] = {}
        robot_mask = _ENV | _PART | _STATION
        # Links fixed to the base (no moving joint in between) stand on the table.
        self._mount_links = {-1}
        self._link_names = {-1: pb.getBodyInfo(self._robot, physicsClientId=c)[0].decode()}
        for i in range(pb.getNumJoints(self._robot, physicsClientId=c)):
            info = pb.getJointInfo(self._robot, i, physicsClientId=c)
            joints[info[1].decode()] = i
            links[info[12].decode()] = i
            self._link_names[i] = info[12].decode()
            if info[2] == pb.JOINT_FIXED and info[16] in self._mount_links:
                self._mount_links.add(i)
            efforts[info[1].decode()] = float(info[10])
            pb.setCollisionFilterGroupMask(self._robot, i, _ROBOT, robot_mask, physicsClientId=c)
            pb.changeDynamics(
                self._robot, i, linearDamping=0.0, angularDamping=0.0, physicsClientId=c
            )
        pb.setCollisionFilterGroupMask(self._robot, -1, _ROBOT, robot_mask, physicsClientId=c)
        missing = [n for n in (*self._names, *self.robot.gripper_joint_names) if n not in joints]
        if missing:
            raise InterfaceError(f"pybullet: joints {missing} not in {self._urdf}")
        if self.robot.tcp_link not in links:
            raise InterfaceError(f"pybullet: TCP link {self.robot.tcp_link!r} not in {self._urdf}")
        self._arm = [joints[n] for n in self._names]
        self._fingers = [joints[n] for n in self.robot.gripper_joint_names]
        self._tcp_link = links[self.robot.tcp_link]
        self._tcp_offset = np.asarray(self.robot.tcp_offset, dtype=float)
        self._forces = [max(efforts[n], 1.0) * self.force_scale for n in self._names]
        self._finger_forces = [max(efforts[n], 1.0) for n in self.robot.gripper_joint_names]
        self._target = self.home_rad.copy()
        self._target_vel = [0.0] * len(self._arm)
        self._finger_target = list(self.robot.gripper_open_positions)
        for j, q in zip(self._arm, self._target, strict=True):
            pb.resetJointState(self._robot, j, float(q), 0.0, physicsClientId=c)
        for j, q in zip(self._fingers, self._finger_target, strict=True):
            pb.resetJointState(self._robot, j, float(q), 0.0, physicsClientId=c)
        self._command()
        for link in self._mount_links:
            # The base stands on the table: a contact that never ends and never counts, but
            # costs a fifth of every physics step if the pair stays on.
            pb.setCollisionFilterPair(self._robot, self._table, link, -1, 0, physicsClientId=c)
        # Part shapes, one per part number; bodies are created as parts arrive.
        self._shapes: dict[int, tuple[int, int]] = {}
        for p in range(1, self.product.n_parts + 1):
            half = (self.geometry.sizes[p] / 2).tolist()
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
            vis = pb.createVisualShape(
                pb.GEOM_BOX,
                halfExtents=half,
                rgbaColor=list(self.geometry.colours[p]),
                physicsClientId=c,
            )
            self._shapes[p] = (col, vis)
        self._parts: dict[int, int] = {}  # body id -> part number
        self._grasp: tuple[int, int] | None = None  # (body, constraint) while holding
        self._fixed: dict[int, int] = {}  # body -> fixture constraint at the station
        self._steps = 0
        self._physics_steps = 0
        self._collisions = 0
        self._collision_pairs: list[tuple[str, str]] = []
        self._touching: set[tuple[int, int, int]] = set()
        self._grasp_contacts: set[tuple[int, int, int]] = set()
        self._clearance = float("inf")
        self._phase = "hold"  # "transit", "contact" (grasp/place move) or "hold"
        self._feed = PartFeed(self.product.n_parts, self.geometry.tls, seed)
        for k, p in enumerate(self._feed.initial(), start=1):
            if p:
                self._spawn(p, k)
        self._wall0 = time.perf_counter()

    def _static_box(self, box: BoxSpec, *, group: int) -> int:
        c = self._cid
        half = [s / 2 for s in box.size_m]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half, rgbaColor=list(box.rgba), physicsClientId=c
        )
        body = pb.createMultiBody(
            0,
            col,
            vis,
            list(box.center_xyz_m),
            pb.getQuaternionFromEuler(list(box.rpy_rad)),
            physicsClientId=c,
        )
        mask = _ROBOT if group == _STATION else _PART | _ROBOT
        pb.setCollisionFilterGroupMask(body, -1, group, mask, physicsClientId=c)
        return body

    def _spawn(self, part: int, tl: int) -> int:
        c = self._cid
        col, vis = self._shapes[part]
        centre = self.geometry.tl_part_pose(tl, part)[:3, 3]
        body = pb.createMultiBody(_PART_MASS_KG, col, vis, centre.tolist(), physicsClientId=c)
        pb.setCollisionFilterGroupMask(body, -1, _PART, _ENV | _ROBOT, physicsClientId=c)
        # Resting parts may sleep: a part asleep on the belt costs (almost) nothing per step.
        pb.changeDynamics(
            body,
            -1,
            lateralFriction=0.8,
            activationState=pb.ACTIVATION_STATE_ENABLE_SLEEPING,
            physicsClientId=c,
        )
        self._parts[body] = part
        return body

    def _wake(self, body: int) -> None:
        pb.changeDynamics(
            body, -1, activationState=pb.ACTIVATION_STATE_WAKE_UP, physicsClientId=self._cid
        )

    # -- stepping -------------------------------------------------------------------------
    def _command(self) -> None:
        c = self._cid
        pb.setJointMotorControlArray(
            self._robot,
            self._arm,
            pb.POSITION_CONTROL,
            targetPositions=self._target.tolist(),
            targetVelocities=self._target_vel,
            forces=self._forces,
            positionGains=[self.position_gain] * len(self._arm),
            velocityGains=[1.0] * len(self._arm),
            physicsClientId=c,
        )
        if self._fingers:
            pb.setJointMotorControlArray(
                self._robot,
                self._fingers,
                pb.POSITION_CONTROL,
                targetPositions=self._finger_target,
                forces=self._finger_forces,
                physicsClientId=c,
            )

    def _step(self) -> None:
        pb.stepSimulation(physicsClientId=self._cid)
        self._steps += 1
        self._physics_steps += 1
        self._count_contacts()
        if self._phase == "transit":
            self._measure_clearance()
        t = self._steps * self.dt
        for fn in tuple(self._listeners):
            fn(t)
        if self.gui:
            # Pace the GUI to real time; DIRECT mode never sleeps.
            lag = t - (time.perf_counter() - self._wall0)
            if lag > 0:
                time.sleep(lag)

    def _hold(self, duration_s: float) -> None:
        """Step for ``duration_s`` holding the current targets."""
        self._target_vel = [0.0] * len(self._arm)
        self._command()
        n = max(0, int(round(duration_s / self.dt)))
        for i in range(1, n + 1):
            self._step()
            if self.skip_rest and i % _REST_CHECK_STEPS == 0 and i < n and self._at_rest():
                self._pass_time(n - i)
                return

    def _at_rest(self) -> bool:
        """Whether every joint of the robot and every part is (nearly) still."""
        c = self._cid
        joints = [*self._arm, *self._fingers]
        for state in pb.getJointStates(self._robot, joints, physicsClientId=c):
            if abs(state[1]) > _REST_JOINT_RAD_S:
                return False
        for body in self._parts:
            lin, ang = pb.getBaseVelocity(body, physicsClientId=c)
            if max(map(abs, lin)) > _REST_SPEED_M_S or max(map(abs, ang)) > _REST_PART_RAD_S:
                return False
        return True

    def _pass_time(self, steps: int) -> None:
        """Advance the clock by ``steps`` physics steps of a cell at rest."""
        for _ in range(steps):
            self._steps += 1
            t = self._steps * self.dt
            for fn in tuple(self._listeners):
                fn(t)

    def add_step_listener(self, fn: Callable[[float], None]) -> None:
        """Call ``fn(sim_time_s)`` after every simulation step (recordings)."""
        self._listeners.append(fn)

    def remove_step_listener(self, fn: Callable[[float], None]) -> None:
        """Undo :meth:`add_step_listener`."""
        if fn in self._listeners:
            self._listeners.remove(fn)

    # -- robot ----------------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._names

    def read_joint_state(self) -> JointState:
        c = self._c()
        try:
            states = pb.getJointStates(self._robot, self._arm, physicsClientId=c)
        except pb.error as exc:
            raise InterfaceError(f"pybullet: read_joint_state: {exc}") from None
        return JointState(tuple(float(s[0]) for s in states), tuple(float(s[1]) for s in states))

    def _q(self) -> np.ndarray:
        states = pb.getJointStates(self._robot, self._arm, physicsClientId=self._cid)
        return np.array([s[0] for s in states])

    def execute_segment(self, segment: TrajectorySegment) -> None:
        self._c()
        self._phase = "contact" if is_contact_move(segment) else "transit"
        try:
            check_segment(segment, self.robot, self._q())
            duration = float(segment.duration_s)
            n = int(math.ceil(duration / self.dt - 1e-9))
            for i in range(1, n + 1):
                q, dq, _ = segment.sample(min(i * self.dt, duration))
                self._target = np.asarray(q, dtype=float)
                self._target_vel = [float(x) for x in dq]
                self._command()
                self._step()
            # Hold the end point until the joints have settled on it.
            self._target_vel = [0.0] * len(self._arm)
            self._command()
            for _ in range(int(SETTLE_MAX_S / self.dt)):
                if float(np.max(np.abs(self._q() - self._target))) <= SETTLE_TOL_RAD:
                    break
                self._step()
            # Report what was measured, not what was commanded.
            q_end = self._q()
            k = int(np.argmax(np.abs(q_end - self._target)))
        except pb.error as exc:
            raise InterfaceError(f"pybullet: execute_segment: {exc}") from None
        finally:
            self._phase = "hold"
        off = abs(float(q_end[k] - self._target[k]))
        if not off <= REACH_TOL_RAD:
            raise InterfaceError(
                f"pybullet: segment end not reached: joint {self._names[k]} is at "
                f"{q_end[k]:.4f} rad, target {self._target[k]:.4f} rad (off by {off:.4f} > "
                f"{REACH_TOL_RAD} rad)"
            )

    # -- contacts and clearance -------------------------------------------------------------
    def _body_name(self, body: int, link: int = -1) -> str:
        if body == self._robot:
            return self._link_names.get(link, f"link {link}")
        if body in self._parts:
            held = self._grasp is not None and self._grasp[0] == body
            return f"part {self._parts[body]}" + (" (held)" if held else "")
        return self._names_of.get(body, f"body {body}")

    def _allowed(self, body: int, link: int, other: int) -> bool:
        """Whether a contact of the robot's ``link`` (or of the held part ``body``) with
        ``other`` is a grasp contact (module docstring)."""
        held = self._grasp[0] if self._grasp is not None else None
        grasping = self._phase != "transit"
        if body == self._robot:
            if other == held:
                return True
            if other == self._table and link in self._mount_links:
                return True
            return grasping and other in self._parts
        # The held part: lifted off (or set down on) the belt while grasping.
        return other == self._robot or (grasping and other in (self._belt_body, self._table))

    def _count_contacts(self) -> None:
        c = self._cid
        now: set[tuple[int, int, int]] = set()
        kept: set[tuple[int, int, int]] = set()
        sources = [self._robot]
        if self._grasp is not None:
            sources.append(self._grasp[0])
        for body in sources:
            for pt in pb.getContactPoints(bodyA=body, physicsClientId=c):
                other, link, dist = pt[2], pt[3], pt[8]
                if dist >= 0.0:
                    continue
                key = (body, link, other)
                # A grasp contact stays one until it ends (a part lifted off the belt
                # touches it for the first steps of the ascent, whatever the segment says).
                if key in self._grasp_contacts or self._allowed(body, link, other):
                    if self._phase != "transit" or key in self._grasp_contacts:
                        kept.add(key)
                    continue
                now.add(key)
                if key not in self._touching:
                    self._collisions += 1
                    names = (self._body_name(body, link), self._body_name(other, pt[4]))
                    if len(self._collision_pairs) < 5:
                        self._collision_pairs.append(names)
                    log.warning("collision: %s - %s (%.1f mm)", *names, -1000 * dist)
        self._touching = now
        self._grasp_contacts = kept

    def _measure_clearance(self) -> None:
        c = self._cid
        held = self._grasp[0] if self._grasp is not None else None
        # The cell's static bodies (table, belt, station, obstacles) and every other part.
        others = [*self._names_of, *(b for b in self._parts if b != held)]
        best = self._clearance
        for body in (self._robot, held):
            if body is None:
                continue
            for other in others:
                for pt in pb.getClosestPoints(body, other, _CLEARANCE_RANGE_M, physicsClientId=c):
                    if body == self._robot and other == self._table and pt[3] in self._mount_links:
                        continue
                    best = min(best, float(pt[8]))
        self._clearance = best

    def collision_report(self) -> CollisionReport:
        """Robot contacts and clearance since ``reset`` (module docstring)."""
        self._c()
        return CollisionReport(self._collisions, tuple(self._collision_pairs), self._clearance)

    def tcp_pose(self) -> np.ndarray:
        """Measured world pose of the TCP."""
        st = pb.getLinkState(
            self._robot, self._tcp_link, computeForwardKinematics=True, physicsClientId=self._c()
        )
        return _pose(st[4], st[5]) @ self._tcp_offset

    def _body_pose(self, body: int) -> np.ndarray:
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=self._cid)
        return _pose(pos, orn)

    def close_gripper(self, part: int) -> None:
        c = self._c()
        try:
            if self._grasp is not None:
                self._hold(self.gripper_s)
                return
            tcp = self.tcp_pose()
            found = None
            for body, p in self._parts.items():
                if body in self._fixed:
                    continue
                if self.geometry.tcp_in_part(p, self._body_pose(body), tcp):
                    found = body
                    break
            if found is not None and self._fingers:
                # Close the fingers onto the part's faces rather than through it.
                width = float(min(self.geometry.sizes[self._parts[found]][:2]))
                lo, hi = self.robot.gripper_closed_positions, self.robot.gripper_open_positions
                self._finger_target = [
                    float(min(max(width / 2, a), b)) for a, b in zip(lo, hi, strict=True)
                ]
            elif self._fingers:
                self._finger_target = list(self.robot.gripper_closed_positions)
            self._hold(self.gripper_s)
            if found is None:
                if part:
                    log.warning("close_gripper(%d): no part under the TCP; closed empty", part)
                return
            if part and self._parts[found] != part:
                log.warning("close_gripper(%d): grasped part %d instead", part, self._parts[found])
            # Fixed constraint in the TCP link's inertial frame, at the current relative pose.
            st = pb.getLinkState(
                self._robot, self._tcp_link, computeForwardKinematics=True, physicsClientId=c
            )
            link = _pose(st[0], st[1])
            rel = np.linalg.inv(link) @ self._body_pose(found)
            cons = pb.createConstraint(
                self._robot,
                self._tcp_link,
                found,
                -1,
                pb.JOINT_FIXED,
                [0, 0, 0],
                rel[:3, 3].tolist(),
                [0, 0, 0],
                parentFrameOrientation=_quat_from_mat(rel[:3, :3]),
                physicsClientId=c,
            )
            pb.changeConstraint(cons, maxForce=1000.0, physicsClientId=c)
            self._wake(found)
            self._grasp = (found, cons)
        except pb.error as exc:
            raise InterfaceError(f"pybullet: close_gripper: {exc}") from None

    def open_gripper(self) -> None:
        c = self._c()
        try:
            if self._fingers:
                self._finger_target = list(self.robot.gripper_open_positions)
            if self._grasp is not None:
                body, cons = self._grasp
                self._grasp = None
                part_pose = self._body_pose(body)
                pb.removeConstraint(cons, physicsClientId=c)
                part = self._parts[body]
                mounted_already = any(self._parts[b] == part for b in self._fixed)
                if not mounted_already and self.geometry.is_captured(part, part_pose):
                    pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=c)
                    fix = pb.createConstraint(
                        body,
                        -1,
                        -1,
                        -1,
                        pb.JOINT_FIXED,
                        [0, 0, 0],
                        [0, 0, 0],
                        list(pos),
                        childFrameOrientation=orn,
                        physicsClientId=c,
                    )
                    pb.changeConstraint(fix, maxForce=1000.0, physicsClientId=c)
                    pb.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
                    self._fixed[body] = fix
                else:
                    log.warning("open_gripper: part %d released away from its mount pose", part)
            self._hold(self.gripper_s)
        except pb.error as exc:
            raise InterfaceError(f"pybullet: open_gripper: {exc}") from None

    # -- cell -----------------------------------------------------------------------------
    def _free_parts_on_tls(self) -> dict[int, list[int]]:
        """TL k -> bodies of free parts lying on it (measured)."""
        held = self._grasp[0] if self._grasp else None
        out: dict[int, list[int]] = {}
        for body, p in self._parts.items():
            if body == held or body in self._fixed:
                continue
            k = self.geometry.tl_of(p, self._body_pose(body))
            if k:
                out.setdefault(k, []).append(body)
        return out

    def observe(self) -> CellObservation:
        self._c()
        try:
            on_tl = self._free_parts_on_tls()
            tl_parts = tuple(
                self._parts[on_tl[k][0]] if k in on_tl else 0
                for k in range(1, self.geometry.tls + 1)
            )
            held = self._grasp[0] if self._grasp else None
            mounted = sorted(
                {
                    p
                    for body, p in self._parts.items()
                    if body != held and self.geometry.is_mounted(p, self._body_pose(body))
                }
            )
            held_part = 0
            if held is not None:
                # Measured: the constrained part must still be at the gripper.
                d = np.linalg.norm(self._body_pose(held)[:3, 3] - self.tcp_pose()[:3, 3])
                held_part = self._parts[held] if d < 0.05 else 0
        except pb.error as exc:
            raise InterfaceError(f"pybullet: observe: {exc}") from None
        return CellObservation(tl_parts, tuple(mounted), held_part)

    def part_poses(self) -> dict[int, np.ndarray]:
        """Measured pose of every part held by the station fixture."""
        self._c()
        return {self._parts[b]: self._body_pose(b) for b in self._fixed}

    def loose_parts(self) -> list[tuple[int, np.ndarray]]:
        """Parts neither on a TL, nor held, nor fixed at the station (dropped)."""
        self._c()
        held = self._grasp[0] if self._grasp else None
        out = []
        for body, p in self._parts.items():
            if body == held or body in self._fixed:
                continue
            t = self._body_pose(body)
            if not self.geometry.tl_of(p, t):
                out.append((p, t))
        return out

    def advance_belt(self) -> None:
        c = self._c()
        try:
            on_tl = self._free_parts_on_tls()
            tls = self.geometry.tls
            for body in on_tl.get(tls, []):
                # The part on TL c leaves the cell.
                pb.removeBody(body, physicsClientId=c)
                del self._parts[body]
            for k in range(tls - 1, 0, -1):
                # Teleport keeping the offset from the TL: the belt carries what lies on it.
                shift = self.geometry.tl_surface[k] - self.geometry.tl_surface[k - 1]
                for body in on_tl.get(k, []):
                    pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=c)
                    pb.resetBasePositionAndOrientation(
                        body, (np.asarray(pos) + shift).tolist(), orn, physicsClientId=c
                    )
                    pb.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
                    self._wake(body)
            p = self._feed.next_part()
            if p:
                self._spawn(p, 1)
            self._hold(self.belt_cycle_s)
        except pb.error as exc:
            raise InterfaceError(f"pybullet: advance_belt: {exc}") from None

    @property
    def physics_steps(self) -> int:
        """Physics steps taken since ``reset`` (fewer than ``sim_time_s`` / step when
        ``skip_rest`` let a cell at rest pass its time)."""
        self._c()
        return self._physics_steps

    @property
    def sim_time_s(self) -> float:
        self._c()
        return float(self._steps * self.dt)

    # -- rendering ------------------------------------------------------------------------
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
        pts = [base, st, *tls]
        target = np.mean(pts, axis=0) + np.array([-0.05, 0.0, 0.2])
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
