"""Every built-in backend passes the interface conformance check; broken ones fail it
with a message naming the violated clause."""

from __future__ import annotations

import numpy as np
import pytest

from interfaces import ConformanceError, check_interface, create_interface
from interfaces.kinematic import KinematicInterface


@pytest.mark.parametrize("backend", ["kinematic", "pybullet"])
@pytest.mark.parametrize("robot_name", ["panda", "ur5"])
def test_builtin_backends_conform(backend, robot_name, product, cell, request):
    robot = request.getfixturevalue(robot_name)
    motion = request.getfixturevalue(robot_name + "_motion")
    for seed in (0, 7):
        iface = create_interface(backend, product=product, cell=cell, robot=robot, motion=motion)
        check_interface(iface, product, tls=3, seed=seed, home_rad=robot.home_rad)


class _NoShift(KinematicInterface):
    def advance_belt(self) -> None:  # forgets to shift: only draws the new part
        self._check()
        self._belt = (self._feed.next_part(), *self._belt[1:])
        self._t += self.belt_cycle_s


class _WrongFeed(KinematicInterface):
    def reset(self, seed: int) -> None:
        super().reset(seed + 1)


class _NotFresh(KinematicInterface):
    def reset(self, seed: int) -> None:  # keeps the clock of the run before
        t = getattr(self, "_t", 0.0)
        super().reset(seed)
        self._t = t


class _NoStartCheck(KinematicInterface):
    def execute_segment(self, segment) -> None:  # teleports wherever the segment starts
        self._check()
        self._q = np.asarray(segment.sample(segment.duration_s)[0], dtype=float)
        self._t += float(segment.duration_s)


class _CellBeforeReset(KinematicInterface):
    def connect(self) -> None:
        super().connect()
        super().reset(0)


class _Lagging(KinematicInterface):
    def execute_segment(self, segment) -> None:  # stops short of the end point
        super().execute_segment(segment)
        self._q = self._q - 0.01


class _NoClock(KinematicInterface):
    def execute_segment(self, segment) -> None:
        t = self._t
        super().execute_segment(segment)
        self._t = t


class _ShortJoints(KinematicInterface):
    def read_joint_state(self):
        js = super().read_joint_state()
        return type(js)(js.positions_rad[:-1], js.velocities_rad_s[:-1])


class _CloseTwiceFails(KinematicInterface):
    def close(self) -> None:
        if not self._connected:
            raise RuntimeError("already closed")
        super().close()


@pytest.mark.parametrize(
    ("cls", "message"),
    [
        (_NoShift, "advance_belt #1"),
        (_WrongFeed, "initial belt must be PartFeed|advance_belt #"),
        (_Lagging, "end of a segment"),
        (_NoClock, "advance the clock"),
        (_ShortJoints, "one per joint name"),
        (_CloseTwiceFails, "close"),
        (_NotFresh, "after reset must be 0"),
        (_NoStartCheck, "does not start at the joint state"),
        (_CellBeforeReset, "before reset"),
    ],
)
def test_broken_backends_fail_with_a_clear_message(
    cls, message, product, cell, panda, panda_motion
):
    iface = cls(product=product, cell=cell, robot=panda, motion=panda_motion)
    with pytest.raises(ConformanceError, match=message):
        check_interface(iface, product, tls=3, seed=5)
