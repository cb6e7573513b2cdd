"""Jerk-limited, time-optimal joint trajectories between configurations at rest (ruckig).

Every segment starts and ends at rest and moves along the straight line in joint space
between its two configurations (ruckig times the line's parameter), so all joints start
and stop together, the collision checks of that line cover the motion exactly, and for
the short vertical approach and retreat moves between IK waypoints the TCP stays close
to the straight Cartesian line.
"""

from __future__ import annotations

import numpy as np
import ruckig

from process_models.robot import RobotModel
from sbc.kernel.errors import TrajectoryError

#: Joint distances below this [rad] need no motion.
STILL_RAD = 1e-9


class RuckigSegment:
    """A ruckig trajectory along a joint-space line, satisfying
    :class:`sbc.kernel.contracts.TrajectorySegment`.

    ruckig times the path parameter ``s`` (radians along the line's largest joint
    distance): ``q(t) = start + s(t) * direction``, so the robot stays exactly on the
    line the collision checks covered.

    Args:
        joint_names: Joint order of every vector.
        trajectory: A calculated one-DoF ``ruckig.Trajectory`` of ``s``.
        start_rad: Start configuration (kept exact for sampling at t = 0).
        goal_rad: Goal configuration (returned exactly at the end).
        contact_move: A grasp or place move (see :func:`sbc.kernel.contracts.is_contact_move`).
    """

    __slots__ = (
        "joint_names",
        "_trajectory",
        "_duration",
        "_direction",
        "start_rad",
        "goal_rad",
        "contact_move",
    )

    def __init__(
        self,
        joint_names: tuple[str, ...],
        trajectory: ruckig.Trajectory,
        start_rad: np.ndarray,
        goal_rad: np.ndarray,
        contact_move: bool = False,
    ) -> None:
        self.joint_names = joint_names
        self._trajectory = trajectory
        self._duration = float(trajectory.duration)
        span = float(np.max(np.abs(goal_rad - start_rad)))
        self._direction = (goal_rad - start_rad) / span if span > 0 else np.zeros_like(start_rad)
        self.start_rad = start_rad
        self.goal_rad = goal_rad
        self.contact_move = contact_move

    @property
    def duration_s(self) -> float:
        """Duration in seconds."""
        return self._duration

    def sample(self, time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations at ``time_s`` (clamped to the segment)."""
        if time_s >= self._duration:
            # At and after the end: exactly the goal, at rest (no round-off drift).
            zero = np.zeros_like(self.goal_rad)
            return self.goal_rad.copy(), zero, zero.copy()
        if time_s <= 0.0:
            zero = np.zeros_like(self.start_rad)
            return self.start_rad.copy(), zero, zero.copy()
        s, ds, dds = self._trajectory.at_time(time_s)
        u = self._direction
        return self.start_rad + s[0] * u, ds[0] * u, dds[0] * u

    def __repr__(self) -> str:
        return f"RuckigSegment({len(self.joint_names)} joints, {self._duration:.3f} s)"


class TrajectoryGenerator:
    """Builds :class:`RuckigSegment` objects within a robot's limits.

    One one-DoF ruckig instance and input parameter are reused (calculation is ~tens of
    µs); each segment owns its own ``ruckig.Trajectory``.

    Decision: ruckig's phase synchronisation would keep a multi-DoF motion on the line
    too, but it falls back to time synchronisation (off the line, by up to ~0.08 rad
    between the Panda's home and a TL) when the joints' limit ratios differ; timing the
    line's parameter is exact and as fast as any motion on that line can be.

    Args:
        robot: Supplies joint names and velocity, acceleration and jerk limits.
        speed_scale: Fraction (0, 1] of the velocity limits to plan with.
    """

    def __init__(self, robot: RobotModel, speed_scale: float = 1.0) -> None:
        if not 0.0 < speed_scale <= 1.0:
            raise TrajectoryError(f"speed_scale must lie in (0, 1], got {speed_scale}")
        self.robot = robot
        self._dof = robot.dof
        self._otg = ruckig.Ruckig(1)
        self._vel = np.asarray(robot.max_velocity_rad_s, dtype=float) * speed_scale
        self._acc = np.asarray(robot.max_acceleration_rad_s2, dtype=float)
        self._jerk = np.asarray(robot.max_jerk_rad_s3, dtype=float)
        inp = ruckig.InputParameter(1)
        inp.current_position = [0.0]
        inp.current_velocity = [0.0]
        inp.current_acceleration = [0.0]
        inp.target_velocity = [0.0]
        inp.target_acceleration = [0.0]
        self._inp = inp

    def segment(
        self, start_rad: np.ndarray, goal_rad: np.ndarray, contact: bool = False
    ) -> RuckigSegment:
        """A time-optimal segment from ``start_rad`` to ``goal_rad``, both at rest, on
        the joint-space line between them.

        Args:
            start_rad: Start configuration.
            goal_rad: Goal configuration.
            contact: Mark the segment as a grasp or place move.

        Raises:
            TrajectoryError: if ruckig rejects the input (wrong size, non-finite values)
                or fails to calculate.
        """
        start = np.asarray(start_rad, dtype=float)
        goal = np.asarray(goal_rad, dtype=float)
        if start.shape != (self._dof,) or goal.shape != (self._dof,):
            raise TrajectoryError(
                f"trajectory: expected {self._dof} joint positions, got shapes "
                f"{start.shape} and {goal.shape}"
            )
        if not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
            raise TrajectoryError("trajectory: joint positions must be finite")
        delta = goal - start
        span = float(np.max(np.abs(delta)))
        if not span > 0.0:
            raise TrajectoryError("trajectory: start and goal are the same configuration")
        # Limits of s: each joint moves |u_j| per unit of s, so s may go as fast as the
        # most constrained joint allows.
        u = np.abs(delta) / span
        moving = u > 1e-12
        inp = self._inp
        inp.target_position = [span]
        inp.max_velocity = [float(np.min(self._vel[moving] / u[moving]))]
        inp.max_acceleration = [float(np.min(self._acc[moving] / u[moving]))]
        inp.max_jerk = [float(np.min(self._jerk[moving] / u[moving]))]
        traj = ruckig.Trajectory(1)
        try:
            result = self._otg.calculate(inp, traj)
        except (ruckig.RuckigError, RuntimeError) as exc:
            raise TrajectoryError(f"trajectory: ruckig rejected the input ({exc})") from None
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise TrajectoryError(f"trajectory: ruckig failed with {result.name}")
        return RuckigSegment(self.robot.joint_names, traj, start.copy(), goal.copy(), contact)
