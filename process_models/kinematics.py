"""Robot kinematics on pinocchio: forward kinematics, frame Jacobians, the mounted model.

pinocchio builds the kinematic tree and the collision geometry from the URDF (the meshes
of example-robot-data are found through ``package_dirs``), and computes frame placements
and Jacobians in C++. We follow its model/data split: :class:`Kinematics` is constant
(built once per robot and base pose) and the :class:`pinocchio.Data` workspaces are
separate, used by the free functions :func:`tcp_pose` and :func:`tcp_pose_jacobian`.

The model is *mounted*: the base pose is folded into the placements of the joints, frames
and geometries attached to the universe, so every placement pinocchio computes is already
in the world frame. Finger joints stay in the model (the collision world needs them) and
are held at the positions a caller gives; the arm joints are the configured ones, in
their configured order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from sbc.kernel.errors import CellError

#: Name of the frame pinocchio computes as the tool centre point.
TCP_FRAME = "sbc_tcp"


@dataclass(frozen=True, eq=False)
class Kinematics:
    """The constant kinematic model of one robot, mounted in the world.

    Attributes:
        model: pinocchio model of the whole URDF (arm and finger joints), mounted.
        geometry: pinocchio collision geometry of the robot (meshes as in the URDF),
            mounted like ``model``.
        joint_names: The arm joints, root to tip (the order of every arm vector).
        arm_q: Index of each arm joint in pinocchio's configuration vector.
        arm_v: Index of each arm joint in pinocchio's velocity vector.
        finger_q: Index of each gripper joint in the configuration vector.
        tcp_frame: Frame id of the TCP (``tcp_link`` times ``tcp_offset``).
        last_joint: pinocchio joint id that carries the TCP (the last arm joint).
        q_template: Full configuration used for the joints that are not arm joints
            (fingers open), read-only.
    """

    model: pin.Model = field(repr=False)
    geometry: pin.GeometryModel = field(repr=False)
    joint_names: tuple[str, ...]
    arm_q: np.ndarray
    arm_v: np.ndarray
    finger_q: np.ndarray
    tcp_frame: int
    last_joint: int
    q_template: np.ndarray

    @property
    def dof(self) -> int:
        """Number of arm joints."""
        return len(self.joint_names)

    def full_configuration(
        self, q_arm: np.ndarray, fingers: np.ndarray | None = None
    ) -> np.ndarray:
        """pinocchio's configuration vector for arm positions ``q_arm`` (fingers at
        ``fingers``, default as in ``q_template``)."""
        q = self.q_template.copy()
        q[self.arm_q] = q_arm
        if fingers is not None and len(self.finger_q):
            q[self.finger_q] = fingers
        return q

    def create_data(self) -> pin.Data:
        """A fresh workspace for the free functions."""
        return self.model.createData()

    def mounted(self, base: np.ndarray, old_base: np.ndarray) -> Kinematics:
        """The same robot mounted at ``base`` instead of ``old_base`` (4x4 world poses)."""
        delta = pin.SE3(np.asarray(base) @ np.linalg.inv(np.asarray(old_base)))
        model = pin.Model(self.model)
        geometry = self.geometry.copy()
        _mount(model, geometry, delta)
        return Kinematics(
            model,
            geometry,
            self.joint_names,
            self.arm_q,
            self.arm_v,
            self.finger_q,
            self.tcp_frame,
            self.last_joint,
            self.q_template,
        )


def _mount(model: pin.Model, geometry: pin.GeometryModel, base: pin.SE3) -> None:
    """Fold the base pose into everything attached to the universe (joint 0)."""
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = base * model.jointPlacements[j]
    for frame in model.frames:
        if frame.parentJoint == 0:
            frame.placement = base * frame.placement
    for obj in geometry.geometryObjects:
        if obj.parentJoint == 0:
            obj.placement = base * obj.placement


def build_kinematics(
    urdf_path: Path,
    package_dir: Path,
    arm_joints: tuple[str, ...],
    gripper_joints: tuple[str, ...],
    gripper_open: tuple[float, ...],
    tcp_link: str,
    tcp_offset: np.ndarray,
    base: np.ndarray,
    source: str,
) -> Kinematics:
    """Load the URDF with pinocchio and check it against the robot configuration.

    Args:
        urdf_path: The URDF (``package://`` mesh URIs are resolved in ``package_dir``).
        package_dir: Directory that holds the URDF's packages (example-robot-data's
            ``cmeel.prefix/share``).
        arm_joints: The configured arm joints, root to tip.
        gripper_joints: The configured finger joints.
        gripper_open: Their open positions (used while nothing is held).
        tcp_link: Link whose frame (times ``tcp_offset``) is the TCP.
        tcp_offset: Fixed 4x4 transform from ``tcp_link`` to the TCP.
        base: 4x4 world pose of the URDF root.
        source: Config file name for error messages.

    Raises:
        CellError: for a URDF pinocchio cannot load, an unknown link, a moving joint on
            the chain that is not declared as an arm joint, or a non-revolute arm joint.
    """
    try:
        model, geometry = pin.buildModelsFromUrdf(
            str(urdf_path),
            package_dirs=[str(package_dir)],
            geometry_types=pin.GeometryType.COLLISION,
        )
    except (ValueError, RuntimeError, OSError) as exc:
        raise CellError(f"{urdf_path}: pinocchio cannot load the URDF ({exc})") from None
    if not model.existFrame(tcp_link):
        raise CellError(f"{source}: field 'robot.tcp_link': link {tcp_link!r} not in the URDF")
    link_frame = model.frames[model.getFrameId(tcp_link)]
    parent = int(link_frame.parentJoint)
    chain = [model.names[j] for j in model.supports[parent][1:]]
    if tuple(chain) != tuple(arm_joints):
        raise CellError(
            f"{source}: field 'robot.arm_joints': the chain to {tcp_link!r} has moving "
            f"joints {chain}, configured {list(arm_joints)}"
        )
    arm_q, arm_v = [], []
    for name in arm_joints:
        joint = model.joints[model.getJointId(name)]
        if joint.nq != 1 or joint.nv != 1 or "Prismatic" in joint.shortname():
            raise CellError(
                f"{source}: arm joint {name!r} is {joint.shortname()}; only revolute arms "
                "are supported"
            )
        arm_q.append(joint.idx_q)
        arm_v.append(joint.idx_v)
    finger_q = []
    for name in gripper_joints:
        if not model.existJointName(name):
            raise CellError(f"{source}: field 'gripper.joints': joint {name!r} not in the URDF")
        finger_q.append(model.joints[model.getJointId(name)].idx_q)
    placement = link_frame.placement * pin.SE3(np.asarray(tcp_offset, dtype=float))
    tcp_frame = model.addFrame(
        pin.Frame(TCP_FRAME, parent, model.getFrameId(tcp_link), placement, pin.OP_FRAME)
    )
    _mount(model, geometry, pin.SE3(np.asarray(base, dtype=float)))
    q_template = pin.neutral(model)
    if finger_q:
        q_template[finger_q] = gripper_open
    q_template.flags.writeable = False
    return Kinematics(
        model,
        geometry,
        tuple(arm_joints),
        np.array(arm_q, dtype=int),
        np.array(arm_v, dtype=int),
        np.array(finger_q, dtype=int),
        int(tcp_frame),
        parent,
        q_template,
    )


def tcp_pose(kin: Kinematics, data: pin.Data, q_arm: np.ndarray) -> np.ndarray:
    """World pose (4x4) of the TCP for arm positions ``q_arm``."""
    q = kin.full_configuration(q_arm)
    pin.forwardKinematics(kin.model, data, q)
    return pin.updateFramePlacement(kin.model, data, kin.tcp_frame).homogeneous


def tcp_pose_jacobian(
    kin: Kinematics, data: pin.Data, q_arm: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """TCP pose and its 6 x m geometric Jacobian over the arm joints (linear rows
    first, world-aligned axes at the TCP: the convention of the old chain code)."""
    q = kin.full_configuration(q_arm)
    jac = pin.computeFrameJacobian(kin.model, data, q, kin.tcp_frame, pin.LOCAL_WORLD_ALIGNED)
    # computeFrameJacobian ran the forward kinematics; the placement is one call away.
    pose = pin.updateFramePlacement(kin.model, data, kin.tcp_frame).homogeneous
    return pose, jac[:, kin.arm_v]


def pose_from_xyz_rpy(xyz: tuple[float, ...], rpy: tuple[float, ...]) -> np.ndarray:
    """4x4 pose from a position [m] and URDF roll-pitch-yaw angles [rad] (R = Rz Ry Rx)."""
    t = np.eye(4)
    t[:3, :3] = pin.rpy.rpyToMatrix(*(float(a) for a in rpy))
    t[:3, 3] = xyz
    return t
