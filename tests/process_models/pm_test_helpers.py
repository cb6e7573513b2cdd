"""Checks shared by the process-model tests."""

from __future__ import annotations

import numpy as np

from process_models.robot import RobotModel
from sbc.kernel.contracts import GripperCommand, MotionPlan


def segments(plan: MotionPlan) -> list:
    return [s for s in plan.steps if not isinstance(s, GripperCommand)]


def assert_segment_ok(seg, robot: RobotModel, n: int = 200) -> None:
    """At rest at both ends; within position, velocity, acceleration and jerk limits."""
    dur = seg.duration_s
    assert dur > 0
    for t in (0.0, dur):
        _, dq, ddq = seg.sample(t)
        assert np.max(np.abs(dq)) < 1e-9 and np.max(np.abs(ddq)) < 1e-9
    times = np.linspace(0.0, dur, n + 1)
    samples = [seg.sample(float(t)) for t in times]
    q = np.array([s[0] for s in samples])
    dq = np.array([s[1] for s in samples])
    ddq = np.array([s[2] for s in samples])
    eps = 1e-6
    assert np.all(q >= robot.lower_rad - 1e-9) and np.all(q <= robot.upper_rad + 1e-9)
    assert np.all(np.abs(dq) <= robot.max_velocity_rad_s * (1 + eps))
    assert np.all(np.abs(ddq) <= robot.max_acceleration_rad_s2 * (1 + eps))
    jerk = np.abs(np.diff(ddq, axis=0)) / (dur / n)
    assert np.all(jerk <= robot.max_jerk_rad_s3 * (1 + eps) + 1e-6)


def assert_plan_continuous(plan: MotionPlan, start: np.ndarray) -> np.ndarray:
    """Each segment starts where the previous ended; returns the final configuration."""
    q = np.asarray(start, dtype=float)
    for seg in segments(plan):
        np.testing.assert_allclose(seg.sample(0.0)[0], q, atol=1e-9)
        q = seg.sample(seg.duration_s)[0]
    return q
