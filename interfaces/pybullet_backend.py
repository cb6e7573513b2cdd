"""The PyBullet backend: the stand-in for the RCV middleware.

The cell is built from its :class:`~sbc.kernel.contracts.CellSpec` (table, belt, TL markers,
assembly station) and the robot from the URDF of its :class:`~sbc.kernel.contracts.RobotSpec`. Parts are box bodies
with their layout geometry; the seeded :class:`~sbc.kernel.feed.PartFeed` puts a new random
part on TL 1 every belt cycle, parts move TL 1 -> ... -> TL c and are removed when they
leave. The robot follows each trajectory under ``POSITION_CONTROL``, sampled at every
fixed simulation step (120 Hz by default, 20 solver iterations). Observations are measured from body poses.

Decisions that keep it fast and reliable (the belt and contact dynamics are not what the
simulation is for):

- Every body collides with every other (the robot, the cell, the parts, the station).
  Contacts of the robot and its held part are accounted by the rules of
  :mod:`sbc.kernel.contacts` (:mod:`interfaces.pybullet_contacts`): one event per
  contact, and the clearance measured on every move.
- The belt transports by teleporting parts to the next TL, then lets them settle.
- Grasping is a fixed constraint to the TCP link, created when the gripper closes while
  the TCP lies inside a part's box (+5 mm) and, on a robot with finger joints, every
  finger stopped on the part (within 0.5 mm: ``grasp_report()`` counts them); releasing
  removes it. The station fixture
  takes hold of a part released within 10 mm / 5 degrees of its mount pose by a fixed
  constraint at the pose where it was released, so placed parts stay where they were
  put (mounting is then *measured*: within 5 mm / 3 degrees of the mount pose).
- No sleeps in DIRECT mode; in GUI mode the loop is paced to real time.
- A continuous belt (``CellSpec.belt_continuous``) runs on its own clock: before every
  physics step each part on it is put where the belt has carried it (its pose as it
  arrived, moved ``v (t - t_1)`` along the belt, at the belt's velocity, over a
  frictionless surface: the belt holds its parts as a fixture would, so a narrow part
  cannot tip over on it; the robot's contacts with a carried part are measured and
  counted, it cannot push it), and at every tick (every ``cycle_s``, an exact number
  of steps) a part from the seeded feed arrives on TL 1 and a part whose centre has
  reached the belt's end is removed. A plan runs on one timeline (every segment sampled
  at plan time, no settling between segments, gripper events of the robot's actuation
  time), so the moving grasp (:meth:`PyBulletInterface.grip_moving`: the fingers close
  while the arm follows the part) happens at the planned instant, and the runtime
  decides at the ticks (:meth:`PyBulletInterface.await_belt_tick`).

The backend is built in layers, one file each, on the shared state of
:mod:`interfaces.pybullet_state`: contacts and clearance
(:mod:`interfaces.pybullet_contacts`), stepping (:mod:`interfaces.pybullet_stepping`),
building the cell (:mod:`interfaces.pybullet_world`) and the camera
(:mod:`interfaces.pybullet_camera`); this module adds the contract itself: lifecycle,
robot, gripper and belt.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
from collections.abc import Callable, Iterable

import numpy as np

from interfaces._cell import CellGeometry
from interfaces._quiet_pybullet import connect as quiet_connect
from interfaces._quiet_pybullet import pb
from interfaces.pybullet_camera import _Camera, fit_camera
from interfaces.pybullet_state import FingerGrasp, _pose, _quat_from_mat
from interfaces.pybullet_world import _World
from sbc.kernel.contracts import (
    CellObservation,
    CellSpec,
    GripperCommand,
    Interface,
    JointState,
    MotionModel,
    MotionPlan,
    NotifiesSteps,
    Renders,
    ReportsCollisions,
    ReportsPartPoses,
    RobotSpec,
    RunsBeltClock,
    TrajectorySegment,
    check_segment,
)
from sbc.kernel.errors import ConfigError, ConnectionLostError, InterfaceError
from sbc.kernel.product import Product
from sbc.kernel.timing import next_tick

__all__ = ["REACH_TOL_RAD", "SETTLE_MAX_S", "SETTLE_TOL_RAD", "PyBulletInterface", "fit_camera"]

log = logging.getLogger("sbc.interfaces.pybullet")

#: After a segment, hold its end point until every joint is this close [rad] ...
SETTLE_TOL_RAD = 1e-4
#: ... or at most this long [s].
SETTLE_MAX_S = 0.25
#: A segment whose end point is still farther than this [rad] after settling has not been
#: reached (a blocked joint, too little force): an error, never success. Settled joints
#: end within ~3e-4 rad.
REACH_TOL_RAD = 5e-3


class PyBulletInterface(
    _World,
    _Camera,
    Interface,
    Renders,
    NotifiesSteps,
    ReportsPartPoses,
    ReportsCollisions,
    RunsBeltClock,
):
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
        solver_iterations: Constraint-solver iterations per step. The joint motors
            are constraints of one solve, coupled through the arm's dynamics: with 20
            the TCP strays up to 2.5 mm from the commanded path on the default cell's
            fastest moves, with 80 (default) 0.5 mm (``sbc run`` prints
            ``max_path_deviation_mm``), at no measurable cost in wall time.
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
        motion: MotionModel | None = None,
        gui: bool = False,
        rate_hz: float = 120.0,
        solver_iterations: int = 80,
        belt_cycle_s: float = 0.5,
        gripper_s: float = 0.2,
        position_gain: float = 1.0,
        force_scale: float = 2.0,
        skip_rest: bool = True,
    ) -> None:
        if motion is None:
            raise ConfigError(
                "pybullet interface: needs the process model's motion model (its forward "
                "kinematics: where the commanded path puts the TCP): pass "
                "motion=ProcessModel.motion_model()"
            )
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
        self.motion = motion
        self.home_rad = np.array(robot.home_rad, dtype=float)
        self.gui = bool(gui)
        self.dt = 1.0 / float(rate_hz)
        self.solver_iterations = int(solver_iterations)
        self.belt_cycle_s = float(belt_cycle_s)
        self.gripper_s = float(gripper_s)
        self.position_gain = float(position_gain)
        self.force_scale = float(force_scale)
        self.continuous = bool(cell.belt_continuous)
        # A continuous belt never rests, and its ticks must fall on physics steps.
        self.skip_rest = bool(skip_rest) and not self.gui and not self.continuous
        self._tick_steps = max(1, int(round(float(cell.belt_cycle_s) / self.dt)))
        if self.continuous:
            if abs(self._tick_steps * self.dt - float(cell.belt_cycle_s)) > 1e-9:
                raise ConfigError(
                    f"pybullet interface: belt.cycle_s = {cell.belt_cycle_s} s of {cell.source} "
                    f"is not a whole number of physics steps of {self.dt:g} s (rate_hz)"
                )
            if float(robot.gripper_actuation_s) > 0:
                self.gripper_s = float(robot.gripper_actuation_s)  # the plans' own
        self._clock: float | None = None  # plan time [s] of a plan on one timeline
        self._on_belt: dict[int, int] = {}  # body -> physics step it stood on TL 1
        # body -> its pose (position less the belt's travel, orientation) as it arrived
        self._belt_poses: dict[int, tuple[np.ndarray, tuple[float, ...]]] = {}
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
            self._start_belt()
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
        try:
            check_segment(segment, self.robot, self._q())
            self._begin_move(segment)
            duration = float(segment.duration_s)
            commanded, measured = [], []
            taus = self._plan_times(duration)
            for tau in taus:
                q, dq, _ = segment.sample(tau)
                # PyBullet's position motor drives a joint to the velocity
                # kp (q* - q) / dt + kd (v* - v) + v, so with kp = kd = 1 the step ends
                # at q* + dt v*: a target of q - dt dq with the feed-forward velocity dq
                # ends the step on the commanded q (not one step ahead of it).
                self._target = np.asarray(q, dtype=float) - self.dt * np.asarray(dq, dtype=float)
                self._target_vel = [float(x) for x in dq]
                self._command()
                self._step()
                commanded.append(np.asarray(self.motion.tcp_pose(q))[:3, 3])
                measured.append(self.tcp_pose()[:3, 3])
            self._tracking.add(np.array(commanded), np.array(measured))
            if self._clock is not None:
                # One timeline: the next step goes on at once (it starts where this one
                # ends, moving); judged against the point commanded last (the segment's
                # end up to the part of a step that the next segment's first step takes).
                q_end = self._q()
                if taus:
                    self._target = np.asarray(segment.sample(taus[-1])[0], dtype=float)
                k = int(np.argmax(np.abs(q_end - self._target)))
            else:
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
            self._end_move()
        off = abs(float(q_end[k] - self._target[k]))
        if not off <= REACH_TOL_RAD:
            raise InterfaceError(
                f"pybullet: segment end not reached: joint {self._names[k]} is at "
                f"{q_end[k]:.4f} rad, target {self._target[k]:.4f} rad (off by {off:.4f} > "
                f"{REACH_TOL_RAD} rad)"
            )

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
        self._c()
        try:
            if self._grasp is not None:
                self._hold_for(self.gripper_s)
                return
            found = self._part_under_tcp(b for b in self._parts if b not in self._fixed)
            self._close_fingers_on(found)
            self._hold_for(self.gripper_s)
            if found is None:
                if part:
                    log.warning("close_gripper(%d): no part under the TCP; closed empty", part)
                return
            self._take(found, part, "close_gripper")
        except pb.error as exc:
            raise InterfaceError(f"pybullet: close_gripper: {exc}") from None

    def _part_under_tcp(self, bodies: Iterable[int]) -> int | None:
        """The first of ``bodies`` whose box holds the TCP (None: none)."""
        tcp = self.tcp_pose()
        for body in bodies:
            if self.geometry.tcp_in_part(self._parts[body], self._body_pose(body), tcp):
                return body
        return None

    def _close_fingers_on(self, found: int | None) -> None:
        """Close the fingers onto the faces of ``found`` rather than through it (fully,
        with nothing to grasp)."""
        if not self._fingers:
            return
        lo, hi = self.robot.gripper_closed_positions, self.robot.gripper_open_positions
        if found is None:
            self._finger_target = list(lo)
            return
        width = float(min(self.geometry.sizes[self._parts[found]][:2]))
        self._finger_target = [
            float(min(max(width / 2, a), b)) for a, b in zip(lo, hi, strict=True)
        ]

    def _take(self, found: int, part: int, what: str) -> None:
        """Grasp ``found`` if the fingers are on it (the constraint stands in for their
        friction): a finger that stopped short leaves it where it is."""
        if part and self._parts[found] != part:
            log.warning("%s(%d): grasped part %d instead", what, part, self._parts[found])
        gaps = self._finger_gaps(found) if self._fingers else ()
        grasp = FingerGrasp(self._parts[found], gaps)
        self._grasp_gaps.append(grasp)
        if not grasp.taken:
            log.warning(
                "%s(%d): the fingers stopped %s mm from part %d; not grasped",
                what,
                part,
                ", ".join(f"{1000 * g:.1f}" for g in gaps),
                grasp.part,
            )
            return
        self._attach(found)

    def _attach(self, found: int) -> None:
        """Hold ``found`` by the gripper: the belt lets go of it."""
        c = self._cid
        self._release_from_belt(found)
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
            self._hold_for(self.gripper_s)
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
        if self.continuous:
            raise InterfaceError(
                "pybullet: the belt is continuous: it moves on its own clock "
                "(await_belt_tick), it cannot be indexed"
            )
        self._begin_move(None)  # a grasp's rules end before the belt moves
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
        self._ledger.advance_cycle()

    # -- the continuous belt -------------------------------------------------------------
    @property
    def belt_continuous(self) -> bool:
        return self.continuous

    def _start_belt(self) -> None:
        """A continuous belt: its parts (the feed's first allocation) move from now on,
        over a frictionless surface (the belt's motion is imposed, not dragged)."""
        self._on_belt = {}
        self._belt_poses = {}
        self._clock = None
        if not self.continuous:
            return
        c = self._cid
        pb.changeDynamics(self._belt_body, -1, lateralFriction=0.0, physicsClientId=c)
        for body, p in self._parts.items():
            k = self.geometry.tl_of(p, self._body_pose(body))
            self._carry(body, -(k - 1) * self._tick_steps)

    def _carry(self, body: int, since_step: int) -> None:
        """Let the belt carry ``body`` from now on, as it lies now (it stood on TL 1 at
        physics step ``since_step``)."""
        self._on_belt[body] = since_step
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=self._cid)
        base = (
            np.asarray(pos, dtype=float)
            - self._travel(body, self._steps) * self.geometry.belt_direction
        )
        self._belt_poses[body] = (base, tuple(orn))
        pb.changeDynamics(
            body, -1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
            physicsClientId=self._cid,
        )  # fmt: skip

    def _release_from_belt(self, body: int) -> None:
        self._on_belt.pop(body, None)
        self._belt_poses.pop(body, None)

    def _travel(self, body: int, step: int) -> float:
        return self.geometry.belt_speed_m_s * (step - self._on_belt[body]) * self.dt

    def _belt_before_step(self) -> None:
        if not self._on_belt:
            return
        c, d = self._cid, self.geometry.belt_direction
        w = (self.geometry.belt_speed_m_s * d).tolist()
        for body in self._on_belt:
            # The belt holds what it carries as it arrived, moved by the belt's travel,
            # at the belt's velocity. Left to physics on a frictionless surface with its
            # velocity reset every step, a part drifted and a narrow one (the 12 mm pins)
            # tipped over by up to 20 degrees within two pitches: the fingers then closed
            # on a tilted part and it was mounted 13 degrees off. The robot's contacts
            # with a carried part are still measured (and counted); it just cannot push it.
            base, orn = self._belt_poses[body]
            p = base + self._travel(body, self._steps) * d
            pb.resetBasePositionAndOrientation(body, p.tolist(), orn, physicsClientId=c)
            pb.resetBaseVelocity(body, w, [0.0, 0.0, 0.0], physicsClientId=c)

    def _belt_after_step(self) -> None:
        if not self.continuous or self._steps % self._tick_steps:
            return
        c = self._cid
        for body in [b for b in self._on_belt if self.geometry.past_belt_end(
                self._travel(b, self._steps))]:  # fmt: skip
            self._release_from_belt(body)
            pb.removeBody(body, physicsClientId=c)
            del self._parts[body]
        p = self._feed.next_part()
        if p:
            self._carry(self._spawn(p, 1), self._steps)
        self._ledger.advance_cycle()

    def _pose_after(self, body: int, seconds: float) -> np.ndarray:
        pose = self._body_pose(body)
        if body in self._on_belt:
            pose[:3, 3] += self.geometry.belt_speed_m_s * seconds * self.geometry.belt_direction
        return pose

    def _plan_times(self, duration: float) -> list[float]:
        """Sample times of a segment of ``duration``, one per physics step: from its own
        start (indexed belt), or on the plan's timeline (continuous belt)."""
        if self._clock is None:
            n = int(math.ceil(duration / self.dt - 1e-9))
            return [min(i * self.dt, duration) for i in range(1, n + 1)]
        t0 = self._clock
        self._clock = t0 + duration
        # The steps that end within the segment; the one across its end belongs to the
        # next step of the plan. Rounding up instead made that step sample this
        # segment's end point while the belt went on: the TCP lagged the moving part by
        # up to one step of belt travel (0.83 mm) at every segment end, and a moving
        # grasp froze that lag into the grasp.
        n = int(math.floor(self._clock / self.dt + 1e-9)) - self._steps
        return [min(max((self._steps + i) * self.dt - t0, 0.0), duration) for i in range(1, n + 1)]

    def _hold_for(self, duration: float) -> None:
        """Hold still for ``duration`` of plan time (a gripper event)."""
        if self._clock is None:
            self._hold(duration)
            return
        self._hold(len(self._plan_times(duration)) * self.dt)

    def execute(self, plan: MotionPlan) -> None:
        """Every step of ``plan``; on a continuous belt on one timeline from now."""
        self._c()
        self._clock = self._steps * self.dt if self.continuous else None
        try:
            super().execute(plan)
            if self._clock is not None:
                # The plan ends at its own end, within a step after it as before (each
                # step samples the segment it ends in, so the last one may be short of
                # it): a plan ending just past a belt tick ends past it, as the model
                # and the kinematic backend count it.
                rest = math.ceil(self._clock / self.dt - 1e-9) - self._steps
                if rest > 0:
                    self._hold(rest * self.dt)
        finally:
            self._clock = None

    def grip_moving(self, command: GripperCommand) -> None:
        """Close the gripper while the arm follows ``command.motion`` (a pick from the
        continuous belt): the fingers close on the moving part whose box holds the TCP
        as the motion starts, and the same fixed grasp as at rest holds it from the
        motion's end (the gripper has closed).

        Raises:
            InterfaceError: on an indexed belt or for an opening with motion.
        """
        self._c()
        if not self.continuous or not command.close or command.motion is None:
            super().grip_moving(command)
            return
        try:
            found = self._part_under_tcp(list(self._on_belt)) if self._grasp is None else None
            self._close_fingers_on(found)
            self.execute_segment(command.motion)
            if found is None:
                if command.part and self._grasp is None:
                    log.warning(
                        "grip_moving(%d): no part under the TCP; closed empty", command.part
                    )
                return
            self._take(found, command.part, "grip_moving")
        except pb.error as exc:
            raise InterfaceError(f"pybullet: grip_moving: {exc}") from None

    def await_belt_tick(self, decided_s: float) -> int:
        """Hold still until the belt's next tick (see :class:`RunsBeltClock`)."""
        self._c()
        if not self.continuous:
            raise InterfaceError("pybullet: the belt is indexed (advance_belt)")
        cycle = float(self.cell.belt_cycle_s)
        first, tick = next_tick(decided_s, self._steps * self.dt, cycle)
        self._begin_move(None)  # a grasp's rules end before the belt goes on
        try:
            self._hold((tick * self._tick_steps - self._steps) * self.dt)
        except pb.error as exc:
            raise InterfaceError(f"pybullet: await_belt_tick: {exc}") from None
        return tick - first

    def tracking_report(self) -> dict[str, float]:
        """The TCP's worst tracking error since ``reset``: from the commanded point at
        the same instant and from the commanded path (:mod:`interfaces.tracking`)."""
        self._c()
        return self._tracking.figures()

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
