"""Building the PyBullet backend's cell: a fresh simulation (fixed step, deterministic
pair order), the static boxes of the :class:`~sbc.kernel.contracts.CellSpec`, the robot
from its URDF with its joints, links and motors, the part shapes, and the parts of the
seeded feed's first allocation. A layer of
:class:`~interfaces.pybullet_backend.PyBulletInterface`.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from interfaces._quiet_pybullet import pb
from interfaces.pybullet_state import _quat_from_mat
from interfaces.pybullet_stepping import _Stepping
from interfaces.pybullet_visuals import (
    URDF_FLAGS_WITH_VISUALS,
    URDF_FLAGS_WITHOUT_VISUALS,
    hide_shapes,
)
from interfaces.tracking import Tracking
from sbc.kernel.contacts import ContactLedger
from sbc.kernel.contracts import BoxSpec
from sbc.kernel.errors import InterfaceError
from sbc.kernel.feed import PartFeed

# Collision groups: environment (belt, table, obstacles), parts, the robot, the station.
# Everything collides with everything (parts with each other and with the station too:
# a held part pushed into either is a contact like any other); placed parts are still
# held by the fixture constraint, which keeps them where they were put.
_ENV, _PART, _ROBOT, _STATION = 1, 2, 4, 8
_ALL = _ENV | _PART | _ROBOT | _STATION
_PART_MASS_KG = 0.05
#: Distances [m] beyond this are not measured as clearance (nothing is that close).
_CLEARANCE_RANGE_M = 0.1

log = logging.getLogger("sbc.interfaces.pybullet")


class _World(_Stepping):
    """Builds the cell and spawns parts."""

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
            flags=URDF_FLAGS_WITH_VISUALS if self.gui else URDF_FLAGS_WITHOUT_VISUALS,
            physicsClientId=c,
        )
        self._visuals = None  # built by the first picture (interfaces.pybullet_visuals)
        if not self.gui:
            hide_shapes(self._c(seeded=False), self._robot)
        joints: dict[str, int] = {}
        links: dict[str, int] = {}
        efforts: dict[str, float] = {}
        speeds: dict[str, float] = {}  # URDF velocity limits (none given: 1 m/s)
        robot_mask = _ENV | _PART | _STATION
        parent_of: dict[int, int] = {}
        fixed_joint: dict[int, bool] = {}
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
            speeds[info[1].decode()] = float(info[11]) if info[11] > 0 else 1.0
            parent_of[i] = int(info[16])
            fixed_joint[i] = info[2] == pb.JOINT_FIXED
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
        self._gripper_links, self._finger_links, self._finger_groups = _gripper_links(
            self._tcp_link, self._fingers, parent_of, fixed_joint
        )
        self._forces = [max(efforts[n], 1.0) * self.force_scale for n in self._names]
        self._finger_forces = [max(efforts[n], 1.0) for n in self.robot.gripper_joint_names]
        self._finger_speeds = [speeds[n] for n in self.robot.gripper_joint_names]
        self._target = self.home_rad.copy()
        self._target_vel = [0.0] * len(self._arm)
        self._finger_target = list(self.robot.gripper_open_positions)
        for j, q in zip(self._arm, self._target, strict=True):
            pb.resetJointState(self._robot, j, float(q), 0.0, physicsClientId=c)
        for j, q in zip(self._fingers, self._finger_target, strict=True):
            pb.resetJointState(self._robot, j, float(q), 0.0, physicsClientId=c)
        self._standing = self._standing_gaps()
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
        self._grasp_gaps = []  # every close on a part: its finger gaps (grasp_report)
        self._fixed: dict[int, int] = {}  # body -> fixture constraint at the station
        self._steps = 0
        self._physics_steps = 0
        self._ledger = ContactLedger(log)
        self._touching: set[tuple[str, str]] = set()
        self._handled: int | None = None
        self._support: set[int] = set()
        self._clearance = float("inf")
        self._contact_clearance = float("inf")
        self._tracking = Tracking()
        self._phase = "hold"  # "transit", "contact" (grasp/place move) or "hold"
        self._feed = PartFeed(self.product.n_parts, self.geometry.tls, seed)
        for k, p in enumerate(self._feed.initial(), start=1):
            if p:
                self._spawn(p, k)
        self._wall0 = time.perf_counter()

    def _standing_gaps(self) -> dict[int, float]:
        """Per robot link, its distance from the table at home (links farther than the
        clearance range are left out): the robot's standing pose decides it, not a task,
        so the clearance figure counts a link against the table only where a task
        brings it closer (:func:`process_models.meter.standing_gaps`, the same rule)."""
        out: dict[int, float] = {}
        for pt in pb.getClosestPoints(
            self._robot, self._table, _CLEARANCE_RANGE_M, physicsClientId=self._cid
        ):
            out[pt[3]] = min(out.get(pt[3], float("inf")), float(pt[8]))
        return out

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
        pb.setCollisionFilterGroupMask(body, -1, group, _PART | _ROBOT, physicsClientId=c)
        return body

    def _spawn(self, part: int, tl: int) -> int:
        c = self._cid
        col, vis = self._shapes[part]
        centre = self.geometry.tl_part_pose(tl, part)[:3, 3]
        body = pb.createMultiBody(_PART_MASS_KG, col, vis, centre.tolist(), physicsClientId=c)
        pb.setCollisionFilterGroupMask(body, -1, _PART, _ALL, physicsClientId=c)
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


def _gripper_links(
    tcp_link: int, fingers: list[int], parent_of: dict[int, int], fixed: dict[int, bool]
) -> tuple[set[int], set[int], list[set[int]]]:
    """The gripper (the links rigidly attached to the TCP link, and the finger links with
    everything fixed to them), its fingers (the gripper itself for a robot without
    finger joints) and each finger's links. Link ``i`` is the child of joint ``i``
    (PyBullet's numbering)."""
    root = tcp_link
    while root >= 0 and fixed.get(root, False):
        root = parent_of[root]

    def rigid_below(start: int) -> set[int]:
        out = {start}
        grew = True
        while grew:
            new = {i for i, p in parent_of.items() if p in out and fixed[i]} - out
            out |= new
            grew = bool(new)
        return out

    groups = [rigid_below(j) for j in fingers]
    finger_links: set[int] = set().union(*groups)
    gripper = rigid_below(root) | finger_links
    return gripper, finger_links or gripper, groups
