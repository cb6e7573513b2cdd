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

from process_models.collision import NO_ALLOWANCE, SNAP_TOL_RAD, Allowance, Scene, build_world
from process_models.detour import DetourPlanner
from process_models.ik import solve_ik
from process_models.layout import CellLayout
from process_models.motion import PathChecker
from process_models.robot import RobotModel
from process_models.trajectory import STILL_RAD, TrajectoryGenerator
from sbc.kernel.contracts import GripperCommand, TrajectorySegment
from sbc.kernel.errors import CellError, PlanningError
from sbc.kernel.tasks import Pick, Place, Task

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
        self._points: np.ndarray | None = None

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

    def points(self) -> np.ndarray:
        """Every taught point solved so far (and home), one per row."""
        if self._points is None or len(self._points) != len(self._cache) + 1:
            self._points = np.array([self.home_rad, *self._cache.values()])
        return self._points

    def named_points(self) -> list[tuple[str, np.ndarray, bool]]:
        """``(name, configuration, near a surface)`` of every taught point solved so
        far; grasp poses and their approach waypoints are near a surface."""
        out = [("home", self.home_rad, False)]
        for (kind, a, b, via), q in self._cache.items():
            if kind == "above tl":
                name = f"above TL {a}"
            elif kind == "at tl":
                name = f"at TL {a} (part {b})"
            elif kind == "above station":
                name = f"above the station (part {a})"
            elif kind == "at station":
                name = f"at the station (part {a})"
            elif kind == "tl approach":
                name = f"approach waypoint {via} of TL {a} (part {b})"
            else:
                name = f"approach waypoint {via} of the station (part {a})"
            out.append((name, q, not kind.startswith("above")))
        return out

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


def scene_before(task: Task, scene: Scene) -> Scene:
    """The scene ``task`` is planned in: a ``pick`` finds its part on its TL and an
    empty gripper, a ``place`` holds its part (whatever ``scene`` said)."""
    if isinstance(task, Pick):
        belt = tuple(task.part if k == task.tl else p for k, p in enumerate(scene.belt, start=1))
        return Scene(belt, scene.mounted, 0, scene.without_tl(task.tl).crowd)
    if isinstance(task, Place):
        return Scene(scene.belt, scene.mounted - {task.part}, task.part, scene.crowd)
    return scene


def scene_after(task: Task, scene: Scene) -> Scene:
    """The cell's movable contents after ``task`` (what the next task is checked in)."""
    if isinstance(task, Pick):
        belt = tuple(0 if k == task.tl else p for k, p in enumerate(scene.belt, start=1))
        return Scene(belt, scene.mounted, task.part, scene.without_tl(task.tl).crowd)
    if isinstance(task, Place):
        return Scene(scene.belt, scene.mounted | {task.part}, 0, scene.crowd)
    return scene


class PlanningContext:
    """Shared state of the transformers of one process model.

    Every move is checked against the collision world before it becomes a segment (see
    :mod:`process_models.collision` for the guarantee); a transit move that collides is
    planned around the obstacle (:class:`process_models.detour.DetourPlanner`), a grasp or
    place move that collides is an error.

    Attributes:
        robot: Robot mounted at the layout's base.
        layout: The cell layout.
        taught: The taught-point cache.
        generator: The ruckig segment generator.
        world: The collision world of the cell.
        checker: Cached collision checks of joint-space lines.
        empty_scene: The cell with nothing on the belt, mounted or held (the scene of
            a plan that is given none).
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
        offsets = {
            p: np.linalg.solve(layout.tl_pose(1, p), _translation(layout.tl_part_center_m(1, p)))
            for p in range(1, len(layout.parts) + 1)
        }
        self.world = build_world(
            robot.kinematics,
            robot.srdf_path,
            layout,
            robot.gripper_open_positions,
            robot.gripper_closed_positions,
            offsets,
        )
        self.checker = PathChecker(self.world)
        self.empty_scene = Scene((0,) * layout.tls)
        self.detours = DetourPlanner(
            self.world,
            self.checker,
            self.taught.home_rad,
            self.endpoints,
            {},
            len(layout.parts),
            layout.tls,
            np.asarray(robot.lower_rad),
            np.asarray(robot.upper_rad),
            layout.planning_iterations,
            lambda a, b: float(self.generator.segment(a, b).duration_s),
            lambda q: np.asarray(robot.fk(q)[:3, 3], dtype=float),
        )

    def endpoints(self) -> list[tuple[object, np.ndarray]]:
        """The taught points a transit move starts or ends at, by name."""
        t = self.taught
        out: list[tuple[object, np.ndarray]] = [("home", t.home_rad)]
        out += [(("tl", k), t.tl_above(k)) for k in range(1, self.layout.tls + 1)]
        out += [(("station", p), t.station_above(p)) for p in range(1, len(self.layout.parts) + 1)]
        return out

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

    def _snap(self, q: np.ndarray) -> np.ndarray:
        """The taught point within :data:`SNAP_TOL_RAD` of ``q`` (a measured joint state
        at a taught point), else ``q``; the collision margins carry the difference."""
        known = self.taught.points()
        if len(known):
            err = np.max(np.abs(known - q), axis=1)
            i = int(np.argmin(err))
            if err[i] <= SNAP_TOL_RAD:
                return known[i]
        return q

    def path(
        self,
        start: np.ndarray,
        *waypoints: np.ndarray,
        what: str = "move",
        scene: Scene | None = None,
        contact: bool = False,
        allowance: Allowance = NO_ALLOWANCE,
    ) -> tuple[list[Step], np.ndarray]:
        """Collision-checked segments through ``waypoints`` from ``start``, skipping moves
        of zero length.

        Args:
            start: Where the robot is.
            *waypoints: Configurations to pass, at rest, in order.
            what: The task and move, for error messages.
            scene: The cell's movable contents (default: :attr:`scene`).
            contact: A grasp or place move (finer checks, no clearance, no detours).
            allowance: The contacts a grasp or place move is for.

        Returns:
            The segments and the final configuration.

        Raises:
            PlanningError: naming ``what`` and the colliding bodies, if a grasp or place
                move collides or no detour around a collision is found in the budget.
        """
        scene = self.empty_scene if scene is None else scene
        steps: list[Step] = []
        q = start
        for wp in waypoints:
            if float(np.max(np.abs(wp - q))) > STILL_RAD:
                for a, b in self._checked(q, wp, what, scene, contact, allowance):
                    steps.append(self.generator.segment(a, b, contact=contact))
            q = wp
        return steps, q

    def _checked(
        self,
        q: np.ndarray,
        goal: np.ndarray,
        what: str,
        scene: Scene,
        contact: bool,
        allowance: Allowance,
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """The collision-free lines from ``q`` to ``goal`` (one, or a detour)."""
        start = self._snap(q)
        hit = self.checker.line(start, goal, scene, contact, allowance)
        if hit is None:
            return [(q, goal)]
        if contact or hit.fraction == 0.0 or hit.fraction == 1.0:
            where = (
                "starts in" if hit.fraction == 0.0 else "ends in" if hit.fraction == 1.0 else "hits"
            )
            raise PlanningError(
                f"{what}: the move {where} a collision ({hit}; layout {self.layout.source})"
            )
        detour = self.detours.plan(start, goal, scene)
        if detour is None:
            raise PlanningError(
                f"{what}: the direct move hits {hit} and no collision-free detour was found "
                f"in {self.layout.planning_iterations} RRT-Connect iterations "
                f"(layout {self.layout.source})"
            )
        out = []
        a = q
        for b in detour:
            out.append((a, b))
            a = b
        return out

    def dip(
        self,
        start: np.ndarray,
        above: np.ndarray,
        via: tuple[np.ndarray, ...],
        grip: GripperCommand,
        what: str,
        before: Scene,
        after: Scene,
        down: Allowance,
        up: Allowance,
    ) -> tuple[Step, ...]:
        """Go to ``above``, descend through ``via``, act with ``grip``, ascend the same
        straight line back to ``above`` (the shape of both pick and place).

        The descent is checked in ``before`` allowing ``down``, the ascent in ``after``
        allowing ``up``: the contacts of the grasp itself.
        """
        to_above, q = self.path(start, above, what=f"{what}: move above", scene=before)
        down_steps, q = self.path(
            q, *via, what=f"{what}: descent", scene=before, contact=True, allowance=down
        )
        up_steps, _ = self.path(
            q, *via[-2::-1], above, what=f"{what}: ascent", scene=after, contact=True, allowance=up
        )
        return (*to_above, *down_steps, grip, *up_steps)

    def check_taught_points(self) -> None:
        """Check every taught point against the static cell (no parts) now, so an
        obstacle in the way of a TL or the station fails before anything moves.

        Raises:
            PlanningError: naming the taught point and the colliding bodies.
        """
        empty = Scene((0,) * self.layout.tls)
        for name, q, contact in self.taught.named_points():
            hit = self.checker.configuration(q, empty, contact)
            if hit is not None:
                raise PlanningError(
                    f"taught point {name!r} collides: {hit} (layout {self.layout.source})"
                )


def _translation(xyz: Sequence[float]) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = xyz
    return t
