"""Every built-in backend passes the interface conformance check; broken ones fail it
with a message naming the violated clause."""

from __future__ import annotations

import pytest

from interfaces import ConformanceError, check_interface, create_interface
from interfaces.kinematic import KinematicInterface
from sbc.feed import PartFeed


@pytest.mark.parametrize("backend", ["kinematic", "pybullet"])
@pytest.mark.parametrize("robot_name", ["panda", "ur5"])
def test_builtin_backends_conform(backend, robot_name, product, layout, request):
    robot = request.getfixturevalue(robot_name)
    for seed in (0, 7):
        iface = create_interface(backend, product=product, layout=layout, robot=robot, seed=seed)
        check_interface(iface, product, tls=3, seed=seed, home_rad=robot.home_rad)


class _NoShift(KinematicInterface):
    def advance_belt(self) -> None:  # forgets to shift: only draws the new part
        self._check()
        self._belt = (self._feed.next_part(), *self._belt[1:])
        self._t += self.belt_cycle_s


class _WrongFeed(KinematicInterface):
    def _reset(self) -> None:
        super()._reset()
        self._feed = PartFeed(self.product.n_parts, self.geometry.tls, self.seed + 1)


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
    ],
)
def test_broken_backends_fail_with_a_clear_message(cls, message, product, layout, panda):
    iface = cls(product=product, layout=layout, robot=panda, seed=5)
    with pytest.raises(ConformanceError, match=message):
        check_interface(iface, product, tls=3, seed=5)
