"""Reference: the hand-written chain kinematics that pinocchio replaced (kept for tests).

yourdfpy parses the URDF once; its own forward kinematics walks a scene graph and is
too slow for inverse kinematics in a loop, so we extract the chain from the URDF root
to the TCP link into fixed 4x4 transforms and revolute axes and multiply them in numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import yourdfpy

from sbc.kernel.errors import CellError

_REVOLUTE = ("revolute", "continuous")


@dataclass(frozen=True, eq=False)
class JointChain:
    """A serial chain ``T_pre[0] R(q0) T_pre[1] R(q1) ... R(q_{m-1}) T_tip``.

    Attributes:
        joint_names: The actuated (revolute) joints along the chain, root to tip.
        pre: Fixed transforms before each joint, shape (m, 4, 4); ``pre[0]`` includes
            the robot base pose.
        axes: Unit rotation axes in each joint's frame, shape (m, 3).
        tip: Fixed transform from the last joint frame to the TCP.
    """

    joint_names: tuple[str, ...]
    pre: np.ndarray
    axes: np.ndarray
    tip: np.ndarray

    def with_base(self, base: np.ndarray, old_base: np.ndarray) -> JointChain:
        """The same chain mounted at ``base`` instead of ``old_base``."""
        pre = self.pre.copy()
        pre[0] = base @ np.linalg.inv(old_base) @ pre[0]
        return JointChain(self.joint_names, pre, self.axes, self.tip)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """TCP pose (4x4) for joint positions ``q``."""
        t = np.eye(4)
        for i in range(len(self.joint_names)):
            t = t @ self.pre[i] @ _rot4(self.axes[i], q[i])
        return t @ self.tip

    def fk_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP pose and the 6 x m geometric Jacobian (linear rows first, world frame)."""
        m = len(self.joint_names)
        origins = np.empty((m, 3))
        axes = np.empty((m, 3))
        t = np.eye(4)
        for i in range(m):
            t = t @ self.pre[i]
            origins[i] = t[:3, 3]
            axes[i] = t[:3, :3] @ self.axes[i]
            t = t @ _rot4(self.axes[i], q[i])
        t = t @ self.tip
        jac = np.empty((6, m))
        jac[:3] = np.cross(axes, t[:3, 3] - origins).T
        jac[3:] = axes.T
        return t, jac


def _rot4(axis: np.ndarray, angle: float) -> np.ndarray:
    """Homogeneous rotation about a unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    v = 1.0 - c
    return np.array(
        [
            [c + x * x * v, x * y * v - z * s, x * z * v + y * s, 0.0],
            [y * x * v + z * s, c + y * y * v, y * z * v - x * s, 0.0],
            [z * x * v - y * s, z * y * v + x * s, c + z * z * v, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def pose_from_xyz_rpy(xyz: tuple[float, ...], rpy: tuple[float, ...]) -> np.ndarray:
    """4x4 pose from a position [m] and URDF roll-pitch-yaw angles [rad] (R = Rz Ry Rx)."""
    r, p, y = rpy
    t = _rot4(np.array([0.0, 0.0, 1.0]), y) @ _rot4(np.array([0.0, 1.0, 0.0]), p)
    t = t @ _rot4(np.array([1.0, 0.0, 0.0]), r)
    t[:3, 3] = xyz
    return t


def root_link(urdf: yourdfpy.URDF) -> str:
    """The link that is no joint's child."""
    children = {j.child for j in urdf.robot.joints}
    roots = [link.name for link in urdf.robot.links if link.name not in children]
    if len(roots) != 1:
        raise CellError(f"URDF {urdf.robot.name!r}: expected one root link, found {roots}")
    return roots[0]


def extract_chain(
    urdf: yourdfpy.URDF,
    tcp_link: str,
    arm_joints: tuple[str, ...],
    base: np.ndarray,
    tcp_offset: np.ndarray,
    source: str,
) -> JointChain:
    """Build the chain from the URDF root to ``tcp_link``.

    Args:
        urdf: The parsed URDF.
        tcp_link: Link whose frame (times ``tcp_offset``) is the tool centre point.
        arm_joints: The joints the configuration declares as the arm, root to tip.
        base: Pose of the URDF root in the world.
        tcp_offset: Fixed transform from ``tcp_link`` to the TCP.
        source: Config file name for error messages.

    Raises:
        CellError: for an unknown link, a joint not on the chain, or a moving joint on
            the chain that is not declared as an arm joint.
    """
    if tcp_link not in urdf.link_map:
        raise CellError(f"{source}: field 'robot.tcp_link': link {tcp_link!r} not in the URDF")
    by_child = {j.child: j for j in urdf.robot.joints}
    path = []
    link = tcp_link
    while link in by_child:
        joint = by_child[link]
        path.append(joint)
        link = joint.parent
    path.reverse()
    moving = [j.name for j in path if j.type != "fixed"]
    if tuple(moving) != tuple(arm_joints):
        raise CellError(
            f"{source}: field 'robot.arm_joints': the chain to {tcp_link!r} has moving "
            f"joints {moving}, configured {list(arm_joints)}"
        )
    pre: list[np.ndarray] = []
    axes: list[np.ndarray] = []
    acc = base.copy()
    for joint in path:
        origin = joint.origin if joint.origin is not None else np.eye(4)
        acc = acc @ origin
        if joint.type == "fixed":
            continue
        if joint.type not in _REVOLUTE:
            raise CellError(
                f"{source}: arm joint {joint.name!r} is {joint.type}; only revolute arms are supported"
            )
        axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), float)
        pre.append(acc)
        axes.append(axis / np.linalg.norm(axis))
        acc = np.eye(4)
    return JointChain(tuple(moving), np.array(pre), np.array(axes), acc @ tcp_offset)
