"""Jerk-limited, time-optimal joint trajectories between configurations at rest (ruckig).

Every segment starts and ends at rest. Segments are phase-synchronised, so all joints
start and stop together and move along the straight line in joint space between the two
configurations; for the short vertical approach and retreat moves between IK waypoints
that keeps the TCP close to the straight Cartesian line.
"""

from __future__ import annotations

import numpy as np
import ruckig

from process_models.robot import RobotModel
from sbc.errors import TrajectoryError

#: Joint distances below this [rad] need no motion.
STILL_RAD = 1e-9


class RuckigSegment:
    """A ruckig trajectory satisfying :class:`sbc.contracts.TrajectorySegment`.

    Args:
        joint_names: Joint order of every vector.
        trajectory: A calculated ``ruckig.Trajectory``.
        start_rad: Start configuration (kept exact for sampling at t = 0).
        goal_rad: Goal configuration (returned exactly at the end).
    """

    __slots__ = ("joint_names", "_trajectory", "_duration", "start_rad", "goal_rad")

    def __init__(
        self,
        joint_names: tuple[str, ...],
        trajectory: ruckig.Trajectory,
        start_rad: np.ndarray,
        goal_rad: np.ndarray,
    ) -> None:
        self.joint_names = joint_names
        self._trajectory = trajectory
        self._duration = float(trajectory.duration)
        self.start_rad = start_rad
        self.goal_rad = goal_rad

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
        q, dq, ddq = self._trajectory.at_time(time_s)
        return np.array(q), np.array(dq), np.array(ddq)

    def __repr__(self) -> str:
        return f"RuckigSegment({len(self.joint_names)} joints, {self._duration:.3f} s)"


class TrajectoryGenerator:
    """Builds :class:`RuckigSegment` objects within a robot's limits.

    One ruckig instance and input parameter are reused (calculation is ~tens of µs);
    each segment owns its own ``ruckig.Trajectory``.

    Args:
        robot: Supplies joint names and velocity, acceleration and jerk limits.
        speed_scale: Fraction (0, 1] of the velocity limits to plan with.
    """

    def __init__(self, robot: RobotModel, speed_scale: float = 1.0) -> None:
        if not 0.0 < speed_scale <= 1.0:
            raise TrajectoryError(f"speed_scale must lie in (0, 1], got {speed_scale}")
        self.robot = robot
        self._dof = robot.dof
        self._otg = ruckig.Ruckig(self._dof)
        inp = ruckig.InputParameter(self._dof)
        inp.max_velocity = list(np.asarray(robot.max_velocity_rad_s) * speed_scale)
        inp.max_acceleration = list(robot.max_acceleration_rad_s2)
        inp.max_jerk = list(robot.max_jerk_rad_s3)
        inp.current_velocity = [0.0] * self._dof
        inp.current_acceleration = [0.0] * self._dof
        inp.target_velocity = [0.0] * self._dof
        inp.target_acceleration = [0.0] * self._dof
        inp.synchronization = ruckig.Synchronization.Phase
        self._inp = inp

    def segment(self, start_rad: np.ndarray, goal_rad: np.ndarray) -> RuckigSegment:
        """A time-optimal segment from ``start_rad`` to ``goal_rad``, both at rest.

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
        self._inp.current_position = start.tolist()
        self._inp.target_position = goal.tolist()
        traj = ruckig.Trajectory(self._dof)
        try:
            result = self._otg.calculate(self._inp, traj)
        except (ruckig.RuckigError, RuntimeError) as exc:
            raise TrajectoryError(f"trajectory: ruckig rejected the input ({exc})") from None
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise TrajectoryError(f"trajectory: ruckig failed with {result.name}")
        return RuckigSegment(self.robot.joint_names, traj, start.copy(), goal.copy())
