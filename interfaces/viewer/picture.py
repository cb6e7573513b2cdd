"""What the viewer shows: the robot's joints and gripper, and every part where it is.

The picture is kept by the same geometric rules as the kinematic backend
(:mod:`interfaces._cell`), but from what an observer is told, not from commands it
gives: an observation places the parts on the belt, at the station and in the gripper;
between observations, the joints of the plan being played move the robot, a closing
gripper takes the part lying under the tool centre point, and an opening one releases
it where it is (onto its mount pose if it is that close). The next observation, which
is measured, overrides whatever the picture assumed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from interfaces._cell import CAPTURE_TOL_M, CellGeometry, pose
from sbc.kernel.contracts import CellObservation, CellSpec, MotionModel, RobotSpec

#: A closing gripper takes a part whose centre lies this close (horizontally) to the TCP.
GRASP_REACH_M = 0.03


@dataclass(frozen=True)
class ShownPart:
    """One part instance on screen.

    Attributes:
        key: Stable name of its place (``tl2``, ``mount5``, ``held``, ``loose0``).
        part: Part number 1..n.
        pose: 4x4 world pose of its box centre.
    """

    key: str
    part: int
    pose: np.ndarray = field(repr=False)


class CellPicture:
    """The cell as the viewer shows it (see the module docstring).

    Args:
        cell: The cell.
        robot: The robot.
        n_parts: Parts n of the product.
        motion: The process model's motion model (its forward kinematics places the
            held part).
    """

    def __init__(self, cell: CellSpec, robot: RobotSpec, n_parts: int, motion: MotionModel) -> None:
        self.cell = cell
        self.robot = robot
        self.motion = motion
        self.geometry = CellGeometry(cell, n_parts)
        self.reset()

    def reset(self) -> None:
        """Robot at home, gripper open, the cell empty."""
        self.q = np.array(self.robot.home_rad, dtype=float)
        self.closed = False
        self.belt: tuple[int, ...] = (0,) * self.geometry.tls
        self.mounted: tuple[int, ...] = ()
        self.held = 0
        self.held_offset = np.eye(4)  # part pose in the TCP frame
        self.loose: list[tuple[int, np.ndarray]] = []  # released away from a fixture
        self.sliding: tuple[tuple[int, ...], int, float] | None = None  # (belt, new, f)

    def slide(self, new_part: int, fraction: float) -> None:
        """Show the belt advancing: every part ``fraction`` of the way to the next TL,
        the part on TL c leaving, ``new_part`` arriving on TL 1 (0: none); None ends."""
        self.sliding = (self.belt, int(new_part), float(fraction))

    def tcp(self) -> np.ndarray:
        """World TCP pose at the shown joints."""
        return np.asarray(self.motion.tcp_pose(self.q), dtype=float)

    def set_joints(self, q: np.ndarray | tuple[float, ...]) -> None:
        """Show the arm at ``q``."""
        self.q = np.array(q, dtype=float)

    def observe(self, obs: CellObservation, q: tuple[float, ...] | None = None) -> None:
        """Take a measured observation (and joint state) as the truth."""
        self.sliding = None
        if q is not None:
            self.set_joints(q)
        self.belt = tuple(max(0, int(p)) for p in obs.tl_parts)
        self.mounted = tuple(int(p) for p in obs.mounted_parts)
        held = int(obs.held_part)
        if held != self.held:
            # Held since before anything we saw: in the fingers, centred under the TCP.
            self.held_offset = pose((0.0, 0.0, 0.0))
        self.held = held
        self.closed = held > 0

    def grip(self, close: bool, part: int = 0) -> None:
        """A gripper command at the shown joints."""
        self.closed = close
        if close:
            if self.held:
                return
            tcp = self.tcp()
            best, best_d = 0, GRASP_REACH_M
            for k, p in enumerate(self.belt, start=1):
                if p and (not part or p == part):
                    c = np.asarray(self.cell.tl_part_center_m(k, p))
                    d = float(np.hypot(*(c[:2] - tcp[:2, 3])))
                    if d <= best_d:
                        best, best_d = k, d
            if best:
                p = self.belt[best - 1]
                self.held = p
                self.held_offset = np.linalg.inv(tcp) @ self.geometry.tl_part_pose(best, p)
                self.belt = self.belt[: best - 1] + (0,) + self.belt[best:]
            return
        if not self.held:
            return
        p, self.held = self.held, 0
        at = self.tcp() @ self.held_offset
        mount = self.geometry.mount_centres[p]
        if float(np.linalg.norm(at[:3, 3] - mount)) <= CAPTURE_TOL_M:
            self.mounted = tuple(sorted({*self.mounted, p}))
        else:
            self.loose.append((p, at))

    def parts(self) -> list[ShownPart]:
        """Every part to draw, with a stable key per place."""
        out = [
            ShownPart(f"tl{k}", p, self.geometry.tl_part_pose(k, p))
            for k, p in enumerate(self.belt, start=1)
            if p
        ]
        out += [
            ShownPart(f"mount{p}", p, pose(self.geometry.mount_centres[p])) for p in self.mounted
        ]
        if self.held:
            out.append(ShownPart("held", self.held, self.tcp() @ self.held_offset))
        out += [ShownPart(f"loose{i}", p, t) for i, (p, t) in enumerate(self.loose)]
        return out

    def gripper_positions(self) -> tuple[float, ...]:
        """Finger joint positions to draw: open, or closed onto the held part's width."""
        names = self.robot.gripper_joint_names
        if not names:
            return ()
        opened = np.asarray(self.robot.gripper_open_positions, dtype=float)
        shut = np.asarray(self.robot.gripper_closed_positions, dtype=float)
        if not self.closed:
            return tuple(opened)
        if not self.held:
            return tuple(shut)
        # Fingers on the part's sides: half its narrow width each (prismatic fingers),
        # never beyond the open position.
        width = float(min(self.geometry.sizes[self.held][:2]))
        span = np.abs(opened - shut)
        frac = np.clip((width / 2) / np.where(span > 0, span, 1.0), 0.0, 1.0)
        return tuple(shut + (opened - shut) * frac)
