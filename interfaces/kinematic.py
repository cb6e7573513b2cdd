"""The kinematic backend: the interface contract without physics.

Joint states follow every commanded segment exactly; parts move by bookkeeping, but by
the same geometric rules as in the simulation: the gripper takes the part whose box
contains the TCP (forward kinematics of the commanded joints), a released part stays at
the pose the TCP carried it to, and it counts as mounted only within 5 mm / 3 degrees of
its mount pose. Contacts and clearance come from the process model's collision world
(``MotionModel.check_motion``), measured on every segment in the cell's state while it
runs, so a dry run reports the same collisions a simulation would. It is therefore a
fast but honest dry run of a process model's plans.

On a continuous belt (``CellSpec.belt_continuous``) the parts move with the belt's clock
while the robot works: a part that arrived on TL 1 at tick ``j`` lies ``v (t - j
cycle_s)`` along the belt at time ``t``; at every tick a part from the seeded feed
arrives on TL 1 and a part whose centre has reached the belt's end is removed. A moving
grasp (:meth:`grip_moving`) takes the part whose moving box holds the TCP when the
gripper starts to close, follows the command's motion and attaches the part where it
then is; gripper events last the robot's actuation time, so the clock stays on the
plan's and the runtime decides at the belt's ticks (:meth:`await_belt_tick`). Contacts
are measured against the static cell, the mounted and the held part; parts on the
moving belt are not in the process model's (static) collision world, so their contacts
with the robot are measured by the PyBullet backend only.
"""

from __future__ import annotations

import logging

import numpy as np

from interfaces._cell import CellGeometry
from sbc.kernel.contacts import ContactLedger
from sbc.kernel.contracts import (
    CellObservation,
    CellSpec,
    CollisionReport,
    GripperCommand,
    Interface,
    JointState,
    MotionModel,
    ReportsCollisions,
    ReportsPartPoses,
    RobotSpec,
    RunsBeltClock,
    TrajectorySegment,
    check_segment,
    is_contact_move,
)
from sbc.kernel.errors import ConfigError, InterfaceError
from sbc.kernel.feed import PartFeed, shift_belt
from sbc.kernel.product import Product
from sbc.kernel.timing import TICK_TOL_S, next_tick

log = logging.getLogger("sbc.interfaces.kinematic")


class KinematicInterface(Interface, ReportsPartPoses, ReportsCollisions, RunsBeltClock):
    """Kinematic cell: exact joint tracking, bookkeeping of parts, contacts measured in
    the process model's collision world (when the robot spec carries one).

    Args:
        product: The product.
        cell: The cell description.
        robot: The robot, mounted in the cell.
        motion: The process model's forward kinematics (locates the gripper) and
            collision world (measures contacts and clearance); required.
        belt_cycle_s: Simulated duration of one belt advance.
        gripper_s: Simulated duration of one gripper command (on a continuous belt the
            robot's ``gripper_actuation_s``, the plans' own, when it is > 0).
    """

    name = "kinematic"

    def __init__(
        self,
        *,
        product: Product,
        cell: CellSpec,
        robot: RobotSpec,
        motion: MotionModel | None = None,
        belt_cycle_s: float = 0.5,
        gripper_s: float = 0.2,
    ) -> None:
        if motion is None:
            raise ConfigError(
                "kinematic interface: needs the process model's motion model (its forward "
                "kinematics and collision world): pass motion=ProcessModel.motion_model()"
            )
        if not belt_cycle_s > 0 or not gripper_s >= 0:
            raise ConfigError("kinematic interface: belt_cycle_s must be > 0 and gripper_s >= 0")
        self.product = product
        self.geometry = CellGeometry(cell, product.n_parts)
        self.robot = robot
        self.motion = motion
        self.home_rad = np.array(robot.home_rad, dtype=float)
        self.belt_cycle_s = float(belt_cycle_s)
        self.gripper_s = float(gripper_s)
        self.continuous = bool(cell.belt_continuous)
        if self.continuous and float(robot.gripper_actuation_s) > 0:
            self.gripper_s = float(robot.gripper_actuation_s)
        self._names = tuple(robot.joint_names)
        self._connected = False
        self._seeded = False

    # -- lifecycle -----------------------------------------------------------------------
    def connect(self) -> None:
        """Nothing to open: a kinematic cell lives in this process."""
        self._connected = True

    def reset(self, seed: int) -> None:
        """Build the cell afresh for a run fed by ``PartFeed(n, c, seed)``."""
        self._check(seeded=False)
        self._q = self.home_rad.copy()
        self._t = 0.0
        self._feed = PartFeed(self.product.n_parts, self.geometry.tls, seed)
        self._belt: tuple[int, ...] = self._feed.initial()
        # Continuous belt: (part, tick at which it stood on TL 1), and the last tick.
        self._moving: list[tuple[int, int]] = [
            (p, 1 - k) for k, p in enumerate(self._belt, start=1) if p
        ]
        self._tick = 0
        self._held = 0
        self._held_offset = np.eye(4)  # part pose in the TCP frame while held
        self._placed: dict[int, np.ndarray] = {}  # part -> pose where released and fixed
        self.dropped: list[tuple[int, np.ndarray]] = []  # parts released outside a fixture
        self._ledger = ContactLedger(log)
        self._clearance = float("inf")
        self._contact_clearance = float("inf")
        self._seeded = True

    def close(self) -> None:
        """Disconnect (idempotent)."""
        self._connected = False
        self._seeded = False

    def _check(self, seeded: bool = True) -> None:
        if not self._connected:
            raise InterfaceError(f"{self.name} interface: not connected (call connect() first)")
        if seeded and not self._seeded:
            raise InterfaceError(f"{self.name} interface: no run started (call reset(seed) first)")

    # -- robot ----------------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._names

    def read_joint_state(self) -> JointState:
        self._check()
        return JointState(tuple(float(x) for x in self._q), (0.0,) * len(self._q))

    def execute_segment(self, segment: TrajectorySegment) -> None:
        self._check()
        check_segment(segment, self.robot, self._q)
        self._measure(segment)
        q1, _, _ = segment.sample(segment.duration_s)
        self._q = np.asarray(q1, dtype=float).copy()
        self._pass(float(segment.duration_s))

    def _measure(self, segment: TrajectorySegment) -> None:
        """Contacts and clearance of ``segment`` in the cell as it is now: one event per
        contact (a pair still touching at the end of the last segment continues its
        event), the clearance into the transit or the grasp/place figure."""
        cell = self.observe()
        if self.continuous:
            # The collision world's belt parts stand at the TLs; these ones move.
            cell = CellObservation((0,) * self.geometry.tls, cell.mounted_parts, cell.held_part)
        report = self.motion.check_motion(segment, cell)
        contact = is_contact_move(segment)
        self._ledger.begin_move("grasp/place" if contact else "transit")
        depths = report.depths_m or (0.0,) * len(report.contacts)
        for (a, b), depth in zip(report.contacts, depths, strict=True):
            self._ledger.touch(a, b, depth)
        self._ledger.end_move(set(report.at_end))
        if contact:
            self._contact_clearance = min(self._contact_clearance, report.min_clearance_m)
        else:
            self._clearance = min(self._clearance, report.min_clearance_m)

    def collision_report(self) -> CollisionReport:
        """Contacts and clearance since ``reset``."""
        self._check()
        events = tuple(self._ledger.events)
        return CollisionReport(
            len(events), self._ledger.pairs(), self._clearance, events, self._contact_clearance
        )

    def tcp_pose(self) -> np.ndarray:
        """World pose of the TCP at the current joint state."""
        return np.asarray(self.motion.tcp_pose(self._q))

    def close_gripper(self, part: int) -> None:
        self._check()
        if self.continuous:
            self._grasp_moving(part)
            self._pass(self.gripper_s)
            return
        self._t += self.gripper_s
        if self._held:
            return
        tcp = self.tcp_pose()
        for k, p in enumerate(self._belt, start=1):
            if p and self.geometry.tcp_in_part(p, self.geometry.tl_part_pose(k, p), tcp):
                if part and p != part:
                    log.warning("close_gripper(%d): grasped part %d on TL %d instead", part, p, k)
                self._held = p
                self._held_offset = np.linalg.inv(tcp) @ self.geometry.tl_part_pose(k, p)
                self._belt = self._belt[: k - 1] + (0,) + self._belt[k:]
                return
        if part:
            log.warning("close_gripper(%d): no part under the TCP; gripper closed empty", part)

    def grip_moving(self, command: GripperCommand) -> None:
        """Close the gripper while following ``command.motion`` (a pick from the
        continuous belt): the part whose moving box holds the TCP as the gripper starts
        to close is taken, and held from where it is when the motion ends.

        Raises:
            InterfaceError: on an indexed belt, for an opening with motion, or for a
                motion that does not start at the current joint state.
        """
        self._check()
        if not self.continuous or not command.close or command.motion is None:
            super().grip_moving(command)
            return
        seg = command.motion
        check_segment(seg, self.robot, self._q)
        found, since = (None if self._held else self._pop_moving_under(self.tcp_pose())) or (0, 0)
        if not found and command.part and not self._held:
            log.warning(
                "grip_moving(%d): no part under the TCP; gripper closed empty", command.part
            )
        elif found and command.part and found != command.part:
            log.warning("grip_moving(%d): grasped part %d instead", command.part, found)
        self.execute_segment(seg)
        if found:
            # The part moved with the belt until the fingers closed on it (and the TCP
            # moved with it): it is held from where both are now.
            self._held = found
            self._held_offset = np.linalg.inv(self.tcp_pose()) @ self._moving_pose(found, since)

    def _grasp_moving(self, part: int) -> None:
        """A close at rest on a continuous belt: the moving part under the TCP now."""
        if self._held:
            return
        tcp = self.tcp_pose()
        under = self._pop_moving_under(tcp)
        if under is not None:
            p, j = under
            self._held, self._held_offset = p, np.linalg.inv(tcp) @ self._moving_pose(p, j)
            return
        if part:
            log.warning("close_gripper(%d): no part under the TCP; gripper closed empty", part)

    def _pop_moving_under(self, tcp: np.ndarray) -> tuple[int, int] | None:
        """The moving part ``(part, tick it arrived)`` whose box holds ``tcp``, taken off
        the belt (None: none)."""
        for i, (p, j) in enumerate(self._moving):
            if self.geometry.tcp_in_part(p, self._moving_pose(p, j), tcp):
                del self._moving[i]
                return p, j
        return None

    def _moving_pose(self, part: int, tick: int) -> np.ndarray:
        return self.geometry.moving_part_pose(part, self._travel(tick))

    def _travel(self, tick: int, at_s: float | None = None) -> float:
        """How far a part that stood on TL 1 at ``tick`` has moved at ``at_s`` (now)."""
        t = self._t if at_s is None else at_s
        return self.geometry.belt_speed_m_s * (t - tick * self.geometry.cell.belt_cycle_s)

    def _pass(self, seconds: float) -> None:
        """Let ``seconds`` pass; on a continuous belt every tick on the way happens."""
        end = self._t + seconds
        if self.continuous:
            cycle = float(self.geometry.cell.belt_cycle_s)
            while (self._tick + 1) * cycle <= end + TICK_TOL_S:
                self._tick += 1
                at = self._tick * cycle
                self._moving = [
                    (p, j) for p, j in self._moving
                    if not self.geometry.past_belt_end(self._travel(j, at))
                ]  # fmt: skip
                p = self._feed.next_part()
                if p:
                    self._moving.append((p, self._tick))
                self._ledger.advance_cycle()
                if abs(end - at) <= TICK_TOL_S:
                    end = at  # on the tick itself (no drift from summed durations)
        self._t = end

    @property
    def belt_continuous(self) -> bool:
        return self.continuous

    def await_belt_tick(self, decided_s: float) -> int:
        """Hold still until the belt's next tick (see :class:`RunsBeltClock`)."""
        self._check()
        if not self.continuous:
            raise InterfaceError(f"{self.name} interface: the belt is indexed (advance_belt)")
        cycle = float(self.geometry.cell.belt_cycle_s)
        first, tick = next_tick(decided_s, self._t, cycle)
        self._ledger.end_move()
        self._pass(max(0.0, tick * cycle - self._t))
        self._t = tick * cycle
        return tick - first

    def open_gripper(self) -> None:
        self._check()
        self._pass(self.gripper_s)
        if not self._held:
            return
        part, self._held = self._held, 0
        part_pose = self.tcp_pose() @ self._held_offset
        if part not in self._placed and self.geometry.is_captured(part, part_pose):
            self._placed[part] = part_pose
        else:
            log.warning("open_gripper: part %d released away from its mount pose", part)
            self.dropped.append((part, part_pose))

    # -- cell -----------------------------------------------------------------------------
    def observe(self) -> CellObservation:
        self._check()
        mounted = tuple(
            sorted(p for p, t in self._placed.items() if self.geometry.is_mounted(p, t))
        )
        if self.continuous:
            belt = [0] * self.geometry.tls
            for p, j in self._moving:
                k = self.geometry.tl_at(self._travel(j))
                if k and not belt[k - 1]:
                    belt[k - 1] = p
            return CellObservation(tuple(belt), mounted, self._held)
        return CellObservation(tuple(self._belt), mounted, self._held)

    def part_poses(self) -> dict[int, np.ndarray]:
        """Pose of every part placed at the station (for accuracy checks)."""
        self._check()
        return {p: t.copy() for p, t in self._placed.items()}

    def loose_parts(self) -> list[tuple[int, np.ndarray]]:
        """Parts released away from a fixture (dropped), with the pose they were let go at."""
        self._check()
        return [(p, t.copy()) for p, t in self.dropped]

    def advance_belt(self) -> None:
        self._check()
        if self.continuous:
            raise InterfaceError(
                f"{self.name} interface: the belt is continuous: it moves on its own clock "
                "(await_belt_tick), it cannot be indexed"
            )
        self._belt = shift_belt(self._belt, self._feed.next_part())
        self._t += self.belt_cycle_s
        self._ledger.end_move()  # the cell changed: contacts are measured afresh
        self._ledger.advance_cycle()

    @property
    def sim_time_s(self) -> float:
        self._check()
        return float(self._t)
