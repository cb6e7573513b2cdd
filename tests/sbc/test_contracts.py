"""The kernel's one segment check (:func:`sbc.kernel.contracts.check_segment`): joints,
duration, position and velocity limits of the robot, then the start."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sbc.kernel.contracts import (
    MAX_SEGMENT_S,
    RobotSpec,
    SampledSegment,
    check_segment,
    check_segment_limits,
)
from sbc.kernel.errors import InterfaceError, SegmentError

NAMES = ("j1", "j2")


def _robot() -> RobotSpec:
    return RobotSpec(
        name="two",
        urdf_path="",
        joint_names=NAMES,
        lower_rad=(-1.0, -2.0),
        upper_rad=(1.0, 2.0),
        max_velocity_rad_s=(1.0, 3.0),
        tcp_link="tcp",
        tcp_offset=np.eye(4),
        gripper_joint_names=(),
        gripper_open_positions=(),
        gripper_closed_positions=(),
        base_pose=np.eye(4),
        home_rad=(0.0, 0.0),
    )


def _seg(times, q, dq=None, names=NAMES) -> SampledSegment:
    q = np.asarray(q, dtype=float)
    return SampledSegment(
        names, np.asarray(times, float), q, np.zeros_like(q) if dq is None else np.asarray(dq)
    )


class _Smooth:
    """A segment that is not a SampledSegment (like the process model's ruckig ones)."""

    joint_names = NAMES
    duration_s = 10.0

    def __init__(self, peak: float) -> None:
        self.peak = peak

    def sample(self, t):
        s = np.pi * min(max(t, 0.0), self.duration_s) / self.duration_s
        q = np.array([self.peak * np.sin(s), 0.0])
        dq = np.array([self.peak * np.pi / self.duration_s * np.cos(s), 0.0])
        return q, dq, np.zeros(2)


def test_a_segment_within_the_limits_passes():
    check_segment(_seg([0, 1], [[0, 0], [0.9, 1.9]], [[0, 0], [0.5, 2.9]]), _robot(), (0, 0))
    check_segment(_Smooth(0.99), _robot(), (0, 0))


@pytest.mark.parametrize(
    ("segment", "field", "needle"),
    [
        (_seg([0, 1], [[0, 0], [0, 0]], names=("a", "b")), "joint_names", "do not match"),
        (_seg([0, MAX_SEGMENT_S * 2], [[0, 0], [0, 0]]), "times", "expected 0..600 s"),
        (_seg([0, 1], [[0, 0], [1e300, 0]]), "positions", "j1 at t=1 s is 1e\\+300 rad, outside"),
        (_seg([0, 10], [[0, 0], [0, -2.5]]), "positions", r"j2 .* outside its limits \[-2, 2\]"),
        (
            _seg([0, 1], [[0, 0], [0, 0]], [[0, 0], [0, 3.5]]),
            "velocities",
            "j2 .*beyond its limit 3",
        ),
        # Samples with zero velocities that jump: the interpolation moves 0.9 rad in 0.1 s.
        (_seg([0, 0.1], [[0, 0], [0.9, 0]]), "positions", r"moves joint j1 by 0.9 rad.*9 rad/s"),
        (_Smooth(1.5), "positions", "j1 .* outside its limits"),
    ],
)
def test_segments_outside_the_robots_limits_are_refused(segment, field, needle):
    with pytest.raises(SegmentError, match=needle) as info:
        check_segment_limits(segment, _robot())
    assert info.value.field == field
    assert "\n" not in str(info.value)


def test_the_start_is_checked_after_the_limits():
    seg = _seg([0, 1], [[0.5, 0], [0.5, 0]])
    with pytest.raises(InterfaceError, match="away from the measured joint state") as info:
        check_segment(seg, _robot(), (0.0, 0.0))
    assert not isinstance(info.value, SegmentError)  # a state error, not a limit error


def test_the_limits_come_from_the_robot_spec():
    wide = dataclasses.replace(_robot(), upper_rad=(3.0, 2.0), max_velocity_rad_s=(10.0, 3.0))
    check_segment_limits(_seg([0, 0.1], [[0, 0], [0.9, 0]]), wide)
    check_segment_limits(_Smooth(1.5), wide)
