"""The one check of a trajectory segment that every backend (and a controller serving
one) makes before following it: :func:`check_segment`, made of
:func:`check_segment_limits` (the robot alone) and :func:`check_segment_start` (the
measured joint state). ``from sbc.kernel.contracts import X`` works for every name
defined here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from sbc.kernel.errors import InterfaceError, SegmentError
from sbc.kernel.specs import RobotSpec, SampledSegment, TrajectorySegment

#: A segment must start within this distance [rad] of the measured joint state.
SEGMENT_START_TOL_RAD = 0.05
#: Longest segment any backend follows [s]. No rest-to-rest move of a cell robot takes
#: this long; the bound keeps a typo (``Times = [0, 1e9]``) from occupying a robot for ever.
MAX_SEGMENT_S = 600.0
#: Positions may pass a joint limit by this much [rad]: round-off of IK and ruckig, never
#: a motion anybody could see.
LIMIT_TOL_RAD = 1e-6
#: Velocities may exceed their limit by this fraction (round-off, as above).
VELOCITY_TOL = 1e-6
#: Rate [Hz] at which :func:`check_segment_limits` samples a segment that is not a
#: :class:`SampledSegment` (whose samples are checked one by one); end points always.
CHECK_RATE_HZ = 20.0


def check_segment_start(
    segment: TrajectorySegment,
    joint_names: Sequence[str],
    q_now: Sequence[float] | NDArray[np.floating],
) -> None:
    """The check every backend makes before following a segment: same joints, and a
    start within :data:`SEGMENT_START_TOL_RAD` of the joint state ``q_now``.

    Raises:
        InterfaceError: naming what does not fit.
    """
    if tuple(segment.joint_names) != tuple(joint_names):
        raise InterfaceError(
            f"segment joints {tuple(segment.joint_names)} do not match the robot's "
            f"{tuple(joint_names)}"
        )
    q0, _, _ = segment.sample(0.0)
    err = float(np.max(np.abs(np.asarray(q0, dtype=float) - np.asarray(q_now, dtype=float))))
    if not err <= SEGMENT_START_TOL_RAD:
        raise InterfaceError(
            f"segment starts {err:.3f} rad away from the measured joint state "
            f"(limit {SEGMENT_START_TOL_RAD} rad)"
        )


def check_segment_limits(segment: TrajectorySegment, robot: RobotSpec) -> None:
    """Check ``segment`` against the robot alone (no joint state): its joints, a duration
    in ``[0, MAX_SEGMENT_S]``, every position within ``[lower_rad, upper_rad]`` and every
    velocity within ``max_velocity_rad_s``.

    A :class:`SampledSegment` is checked at every sample, and between samples through the
    velocity its linear interpolation implies (``dq / dt``), so nothing it can produce
    escapes the check; any other segment at :data:`CHECK_RATE_HZ` plus its end points.

    Raises:
        SegmentError: naming the joint, the sample time, the value and the limit.
    """
    names = tuple(robot.joint_names)
    if tuple(segment.joint_names) != names:
        raise SegmentError(
            f"segment joints {tuple(segment.joint_names)} do not match the robot's {names}",
            "joint_names",
        )
    duration = float(segment.duration_s)
    if not 0.0 <= duration <= MAX_SEGMENT_S:
        raise SegmentError(
            f"segment lasts {duration:.6g} s; expected 0..{MAX_SEGMENT_S:g} s", "times"
        )
    if isinstance(segment, SampledSegment):
        times = np.asarray(segment.times_s, dtype=float)
        q = np.asarray(segment.positions_rad, dtype=float)
        dq = np.asarray(segment.velocities_rad_s, dtype=float)
    else:
        n = max(2, int(np.ceil(duration * CHECK_RATE_HZ)) + 1)
        times = np.linspace(0.0, duration, n)
        samples = [segment.sample(float(t)) for t in times]
        q = np.array([np.asarray(s[0], dtype=float) for s in samples])
        dq = np.array([np.asarray(s[1], dtype=float) for s in samples])
    j = len(names)
    if q.shape != (len(times), j) or dq.shape != (len(times), j):
        raise SegmentError(
            f"segment samples have shape {q.shape}, expected ({len(times)}, {j})", "positions"
        )
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
        raise SegmentError(
            "segment positions and velocities must be finite",
            "positions" if not np.all(np.isfinite(q)) else "velocities",
        )
    lower = np.asarray(robot.lower_rad, dtype=float) - LIMIT_TOL_RAD
    upper = np.asarray(robot.upper_rad, dtype=float) + LIMIT_TOL_RAD
    vmax = np.asarray(robot.max_velocity_rad_s, dtype=float) * (1.0 + VELOCITY_TOL)

    below, above = q < lower, q > upper
    if below.any() or above.any():
        i, k = (int(x) for x in np.argwhere(below | above)[0])
        raise SegmentError(
            f"segment position of joint {names[k]} at t={times[i]:.4g} s is {q[i, k]:.6g} "
            f"rad, outside its limits [{robot.lower_rad[k]:.6g}, {robot.upper_rad[k]:.6g}] rad",
            "positions",
        )
    fast = np.abs(dq) > vmax
    if len(times) >= 2:
        # The velocity the interpolation between two samples implies.
        implied = np.abs(np.diff(q, axis=0)) / np.diff(times)[:, None]
        too_fast = implied > vmax
    else:
        implied, too_fast = np.zeros((0, j)), np.zeros((0, j), dtype=bool)
    if fast.any():
        i, k = (int(x) for x in np.argwhere(fast)[0])
        raise SegmentError(
            f"segment velocity of joint {names[k]} at t={times[i]:.4g} s is {dq[i, k]:.6g} "
            f"rad/s, beyond its limit {robot.max_velocity_rad_s[k]:.6g} rad/s",
            "velocities",
        )
    if too_fast.any():
        i, k = (int(x) for x in np.argwhere(too_fast)[0])
        raise SegmentError(
            f"segment moves joint {names[k]} by {q[i + 1, k] - q[i, k]:.6g} rad between "
            f"t={times[i]:.4g} s and t={times[i + 1]:.4g} s ({implied[i, k]:.6g} rad/s), beyond "
            f"its velocity limit {robot.max_velocity_rad_s[k]:.6g} rad/s",
            "positions",
        )


def check_segment(
    segment: TrajectorySegment, robot: RobotSpec, q_now: Sequence[float] | NDArray[np.floating]
) -> None:
    """The one check every backend (and a controller serving one) makes before following
    a segment: :func:`check_segment_limits` against ``robot``, then
    :func:`check_segment_start` against the measured joint state ``q_now``.

    Raises:
        SegmentError: if the segment does not fit the robot (joints, duration, position
            or velocity limits) -- whatever the robot's state.
        InterfaceError: if it does not start at ``q_now``.
    """
    check_segment_limits(segment, robot)
    check_segment_start(segment, robot.joint_names, q_now)
