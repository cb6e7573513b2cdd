"""The kinematic backend: the interface contract without physics.

Joint states follow every commanded segment exactly; parts move by bookkeeping, but by
the same geometric rules as in the simulation: the gripper takes the part whose box
contains the TCP (forward kinematics of the commanded joints), a released part stays at
the pose the TCP carried it to, and it counts as mounted only within 5 mm / 3 degrees of
its mount pose. Contacts and clearance come from the process model's collision world
(``MotionModel.check_motion``), measured on every segment in the cell's state while it
runs, so a dry run reports the same collisions a simulation would. It is therefore a
fast but honest dry run of a process model's plans.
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
    Interface,
    JointState,
    MotionModel,
    ReportsCollisions,
    ReportsPartPoses,
    RobotSpec,
    TrajectorySegment,
    check_segment,
    is_contact_move,
)
from sbc.kernel.errors import ConfigError, InterfaceError
from sbc.kernel.feed import PartFeed, shift_belt
from sbc.kernel.product import Product

log = logging.getLogger("sbc.interfaces.kinematic")


class KinematicInterface(Interface, ReportsPartPoses, ReportsCollisions):
    """Kinematic cell: exact joint tracking, bookkeeping of parts, contacts measured in
    the process model's collision world (when the robot spec carries one).

    Args:
        product: The product.
        cell: The cell description.
        robot: The robot, mounted in the cell.
        motion: The process model's forward kinematics (locates the gripper) and
            collision world (measures contacts and clearance); required.
        belt_cycle_s: Simulated duration of one belt advance.
        gripper_s: Simulated duration of one gripper command.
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
        self._t += float(segment.duration_s)

    def _measure(self, segment: TrajectorySegment) -> None:
        """Contacts and clearance of ``segment`` in the cell as it is now: one event per
        contact (a pair still touching at the end of the last segment continues its
        event), the clearance into the transit or the grasp/place figure."""
        report = self.motion.check_motion(segment, self.observe())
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

    def open_gripper(self) -> None:
        self._check()
        self._t += self.gripper_s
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
        self._belt = shift_belt(self._belt, self._feed.next_part())
        self._t += self.belt_cycle_s
        self._ledger.end_move()  # the cell changed: contacts are measured afresh
        self._ledger.advance_cycle()

    @property
    def sim_time_s(self) -> float:
        self._check()
        return float(self._t)
