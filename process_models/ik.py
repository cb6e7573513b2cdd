"""Inverse kinematics of TCP poses: damped least squares on pinocchio's frame Jacobians.

The solver iterates ``dq = J^T (J J^T + lambda^2 I)^-1 e`` on the 6-D pose error, clamps
to the joint limits every step, and (for redundant arms) pulls the null space towards the
seed, so a seed from the home configuration or a nearby taught point yields the same
branch (elbow up) every time.
"""

from __future__ import annotations

import numpy as np

from process_models.kinematics import tcp_pose, tcp_pose_jacobian
from process_models.robot import RobotModel
from sbc.kernel.errors import UnreachablePoseError

#: Acceptance tolerances of an IK solution: 1 mm, 0.5 degrees.
POSITION_TOL_M = 1e-3
ORIENTATION_TOL_RAD = np.deg2rad(0.5)
# The iteration aims far tighter than acceptance, so accepted solutions are exact in
# practice and the final check only fails for genuinely unreachable poses.
_AIM_POS_M = 1e-9
_AIM_ROT_RAD = 1e-9


def rotation_error(r_target: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Rotation vector (world frame) that turns ``r`` into ``r_target``."""
    dr = r_target @ r.T
    cos = np.clip((np.trace(dr) - 1.0) / 2.0, -1.0, 1.0)
    vec = np.array([dr[2, 1] - dr[1, 2], dr[0, 2] - dr[2, 0], dr[1, 0] - dr[0, 1]])
    angle = np.arccos(cos)
    if angle < 1e-9:
        return vec / 2.0
    if np.pi - angle < 1e-6:
        # Near 180 degrees the antisymmetric part vanishes; take the axis from dr + I.
        k = int(np.argmax(np.diag(dr)))
        axis = (dr[:, k] + np.eye(3)[:, k]) / np.sqrt(2.0 * (1.0 + dr[k, k]))
        return axis * angle
    return vec * (angle / (2.0 * np.sin(angle)))


def pose_error(target: np.ndarray, pose: np.ndarray) -> tuple[float, float]:
    """Position error [m] and orientation error [rad] of ``pose`` against ``target``."""
    pos = float(np.linalg.norm(target[:3, 3] - pose[:3, 3]))
    rot = float(np.linalg.norm(rotation_error(target[:3, :3], pose[:3, :3])))
    return pos, rot


def _dls(
    robot: RobotModel, target: np.ndarray, seed: np.ndarray, max_iter: int
) -> tuple[np.ndarray, float, float]:
    lo = np.asarray(robot.lower_rad)
    hi = np.asarray(robot.upper_rad)
    q = np.clip(seed.astype(float), lo, hi)
    kin = robot.kinematics
    data = kin.create_data()  # a workspace of our own: callers may hold robot's FK data
    eye6 = np.eye(6)
    m = robot.dof
    damping = 1e-2
    for _ in range(max_iter):
        pose, jac = tcp_pose_jacobian(kin, data, q)
        err = np.concatenate(
            [target[:3, 3] - pose[:3, 3], rotation_error(target[:3, :3], pose[:3, :3])]
        )
        pos, rot = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
        if pos < _AIM_POS_M and rot < _AIM_ROT_RAD:
            return q, pos, rot
        jjt = jac @ jac.T + (damping**2) * eye6
        jpinv = jac.T @ np.linalg.solve(jjt, eye6)
        dq = jpinv @ err
        if m > 6 and pos > 1e-3:
            # Redundancy: drift towards the seed without disturbing the TCP; switched
            # off near the goal so the final iterations converge undisturbed.
            dq += (np.eye(m) - jpinv @ jac) @ (0.1 * (seed - q))
        step = float(np.max(np.abs(dq)))
        if step > 0.3:
            dq *= 0.3 / step
        q = np.clip(q + dq, lo, hi)
    pose = tcp_pose(kin, data, q)
    pos, rot = pose_error(target, pose)
    return q, pos, rot


def solve_ik(
    robot: RobotModel,
    target: np.ndarray,
    seed: np.ndarray,
    name: str = "pose",
    max_iter: int = 200,
    turn: bool = True,
) -> np.ndarray:
    """Joint positions within the limits that put the TCP at ``target``.

    Args:
        robot: The robot (its base pose included).
        target: 4x4 world pose of the TCP.
        seed: Start configuration; the solution stays on its branch.
        name: Name of the pose for the error message.
        max_iter: Iterations per seed.
        turn: Try the seed turned to face the target first (a taught point); False
            starts from the seed alone (a path of nearby poses solved one after
            another, which must not jump between the 7-DoF arm's solutions).

    Returns:
        The configuration, position error <= 1 mm, orientation error <= 0.5 degrees.

    Raises:
        UnreachablePoseError: naming ``name`` when no seed converges.
    """
    seed = np.asarray(seed, dtype=float)
    # First try the seed turned about the first (vertical) axis to face the target, the
    # last joint turned back by the same angle to keep the tool's yaw: that is how an
    # operator would teach the point, and it keeps the seed's elbow branch. Then the
    # seed itself.
    base = np.asarray(robot.base_pose)
    rel = np.linalg.solve(base, target)[:3, 3]
    seed_xy = np.linalg.solve(base, robot.fk(seed))[:3, 3]
    delta = float(np.arctan2(rel[1], rel[0]) - np.arctan2(seed_xy[1], seed_xy[0]))
    delta = (delta + np.pi) % (2 * np.pi) - np.pi
    turned = seed.copy()
    turned[0] += delta
    turned[-1] += delta
    seeds = [np.clip(turned, robot.lower_rad, robot.upper_rad), seed] if turn else [seed]
    best = (np.inf, np.inf)
    for s in seeds:
        q, pos, rot = _dls(robot, target, s, max_iter)
        if pos <= POSITION_TOL_M and rot <= ORIENTATION_TOL_RAD:
            return q
        best = min(best, (pos, rot))
    xyz = ", ".join(f"{v:.3f}" for v in target[:3, 3])
    raise UnreachablePoseError(
        f"pose {name!r} at ({xyz}) m is unreachable for robot {robot.name!r} within its "
        f"joint limits (best error {best[0] * 1000:.1f} mm, {np.rad2deg(best[1]):.2f} deg)"
    )
