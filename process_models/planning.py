"""What every task transformer shares: robot, layout, taught points, trajectory generator.

Taught points are the joint configurations of the poses the cell uses, solved once by IK
and cached, as an operator would teach them on a real robot: home, above each TL, at
each TL (per part height), above each mount pose and at each mount pose. Each "at"
point is seeded from its "above" point and each "above" point from home, so all of them
lie on the home configuration's branch (elbow up).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from process_models.ik import solve_ik
from process_models.layout import CellLayout
from process_models.robot import RobotModel
from process_models.trajectory import STILL_RAD, TrajectoryGenerator
from sbc.contracts import GripperCommand, TrajectorySegment
from sbc.errors import CellError, PlanningError

Step = TrajectorySegment | GripperCommand


class TaughtPoints:
    """Cache of IK solutions for the cell's named poses.

    Args:
        robot: The robot, mounted at the layout's base pose.
        layout: The cell layout.
        home_rad: The home configuration.
    """

    def __init__(self, robot: RobotModel, layout: CellLayout, home_rad: np.ndarray) -> None:
        self.robot = robot
        self.layout = layout
        self.home_rad = np.asarray(home_rad, dtype=float)
        self._cache: dict[tuple[str, int, int, int], np.ndarray] = {}

    def _solve(
        self, key: tuple[str, int, int, int], pose: np.ndarray, seed: np.ndarray
    ) -> np.ndarray:
        q = self._cache.get(key)
        if q is None:
            kind, a, b, via = key
            name = f"{kind}:{a}" + (f" (part {b})" if b else "") + (f" via {via}" if via else "")
            q = solve_ik(self.robot, pose, seed, name)
            q.flags.writeable = False
            self._cache[key] = q
        return q

    def __len__(self) -> int:
        """Number of taught points solved so far."""
        return len(self._cache)

    def tl_above(self, tl: int) -> np.ndarray:
        """Above transfer location ``tl`` (the target of ``move tl:K``)."""
        return self._solve(("above tl", tl, 0, 0), self.layout.tl_approach_pose(tl), self.home_rad)

    def tl_at(self, tl: int, part: int) -> np.ndarray:
        """Grasping ``part`` on transfer location ``tl``."""
        pose = self.layout.tl_pose(tl, part)
        return self._solve(("at tl", tl, part, 0), pose, self.tl_above(tl))

    def station_above(self, part: int) -> np.ndarray:
        """Above the mount pose of ``part`` (the target of ``move station:P``)."""
        pose = self.layout.mount_approach_pose(part)
        return self._solve(("above station", part, 0, 0), pose, self.home_rad)

    def station_at(self, part: int) -> np.ndarray:
        """Holding ``part`` at its mount pose."""
        pose = self.layout.mount_pose(part)
        return self._solve(("at station", part, 0, 0), pose, self.station_above(part))

    def tl_descent(self, tl: int, part: int) -> tuple[np.ndarray, ...]:
        """Waypoints from above ``tl`` (excluded) down to grasping ``part`` (included)."""
        above = self.tl_above(tl)
        top, bottom = self.layout.tl_approach_pose(tl), self.layout.tl_pose(tl, part)
        return self._descent(("tl", tl, part), above, top, bottom, self.tl_at(tl, part))

    def station_descent(self, part: int) -> tuple[np.ndarray, ...]:
        """Waypoints from above the mount pose (excluded) down to it (included)."""
        above = self.station_above(part)
        top, bottom = self.layout.mount_approach_pose(part), self.layout.mount_pose(part)
        return self._descent(("station", part, 0), above, top, bottom, self.station_at(part))

    def _descent(
        self,
        key: tuple[str, int, int],
        above: np.ndarray,
        top: np.ndarray,
        bottom: np.ndarray,
        at: np.ndarray,
    ) -> tuple[np.ndarray, ...]:
        # Waypoints on the straight vertical line, each seeded from the one above, so
        # the joint-space segments between them stay close to the Cartesian line.
        n = self.layout.approach_waypoints
        out = []
        q = above
        for i in range(1, n + 1):
            pose = top.copy()
            pose[:3, 3] = top[:3, 3] + (bottom[:3, 3] - top[:3, 3]) * (i / (n + 1))
            q = self._solve((f"{key[0]} approach", key[1], key[2], i), pose, q)
            out.append(q)
        out.append(at)
        return tuple(out)

    def target(self, name: str) -> np.ndarray:
        """Configuration of a ``move`` target: ``home``, ``tl:K`` or ``station:P``.

        Raises:
            CellError: for a malformed name or a TL or part the cell does not have.
        """
        if name == "home":
            return self.home_rad
        kind, _, num = name.partition(":")
        if kind in ("tl", "station") and num.isdigit():
            return self.tl_above(int(num)) if kind == "tl" else self.station_above(int(num))
        raise CellError(f"move target {name!r}: expected 'home', 'tl:K' or 'station:P'")

    def teach_all(self) -> int:
        """Solve every taught point of the cell now; returns how many are cached.

        Raises:
            UnreachablePoseError: naming the first pose the robot cannot reach.
        """
        n = len(self.layout.parts)
        for tl in range(1, self.layout.tls + 1):
            self.tl_above(tl)
            for part in range(1, n + 1):
                self.tl_descent(tl, part)
        for part in range(1, n + 1):
            self.station_descent(part)
        return len(self._cache)


class PlanningContext:
    """Shared state of the transformers of one process model.

    Attributes:
        robot: Robot mounted at the layout's base.
        layout: The cell layout.
        taught: The taught-point cache.
        generator: The ruckig segment generator.
    """

    def __init__(
        self,
        robot: RobotModel,
        layout: CellLayout,
        home_rad: np.ndarray,
        speed_scale: float = 1.0,
    ) -> None:
        self.robot = robot
        self.layout = layout
        self.taught = TaughtPoints(robot, layout, home_rad)
        self.generator = TrajectoryGenerator(robot, speed_scale)

    def start_configuration(self, joint_state: Sequence[float] | np.ndarray) -> np.ndarray:
        """Validate a start configuration (plans start at rest; velocities are not used).

        Raises:
            PlanningError: for a wrong length or non-finite values.
        """
        q = np.asarray(joint_state, dtype=float)
        if q.shape != (self.robot.dof,) or not np.all(np.isfinite(q)):
            raise PlanningError(
                f"joint state: expected {self.robot.dof} finite positions for "
                f"{self.robot.name!r}, got {np.asarray(joint_state).tolist()}"
            )
        return q

    def path(self, start: np.ndarray, *waypoints: np.ndarray) -> tuple[list[Step], np.ndarray]:
        """Segments through ``waypoints`` from ``start``, skipping moves of zero length.

        Returns:
            The segments and the final configuration.
        """
        steps: list[Step] = []
        q = start
        for wp in waypoints:
            if float(np.max(np.abs(wp - q))) > STILL_RAD:
                steps.append(self.generator.segment(q, wp))
            q = wp
        return steps, q

    def dip(
        self, start: np.ndarray, above: np.ndarray, via: tuple[np.ndarray, ...], grip: Step
    ) -> tuple[Step, ...]:
        """Go to ``above``, descend through ``via``, act with ``grip``, ascend the same
        straight line back to ``above`` (the shape of both pick and place)."""
        down, q = self.path(start, above, *via)
        up, _ = self.path(q, *via[-2::-1], above)
        return (*down, grip, *up)
