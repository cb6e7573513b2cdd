"""Trajectory segments on the wire: how a segment travels as the four arrays of
``ExecuteTrajectory`` (:func:`encode_segment`), how the server rebuilds and checks it
(:func:`decode_segment`, :class:`WireSegment`), and how long a client waits for it.
Plain Python (no ``asyncua``); re-exported by :mod:`interfaces.opcua.model`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from interfaces.opcua.arguments import ArgumentError
from sbc.kernel.contracts import MAX_SEGMENT_S, SampledSegment, TrajectorySegment

#: Default rate at which segments are sampled for the wire (keeps messages small; the
#: end points are always exact, so a kinematic run is bit-identical to a direct one).
DEFAULT_RATE_HZ = 100.0
#: Longest trajectory the server accepts, in samples (10 min at 200 Hz).
MAX_SAMPLES = 120_000
#: Densest sampling the server accepts [Hz]: a segment of duration T may carry at most
#: ``ceil(T x MAX_RATE_HZ) + 1`` samples (what ``SampledSegment.from_segment`` makes).
MAX_RATE_HZ = 10_000.0


class WireSegment(SampledSegment):
    """A :class:`SampledSegment` as the server rebuilds it from ``ExecuteTrajectory``.

    Same samples, same values: :meth:`sample` interpolates all joints at once with
    exactly ``numpy.interp``'s arithmetic, instead of one ``interp`` per joint -- a
    backend samples at every simulation step (120 Hz in PyBullet), so this is the hot
    loop of a served trajectory.
    """

    def sample(self, time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ts = self.times_s
        t = min(max(float(time_s), float(ts[0])), float(ts[-1]))
        i = int(np.searchsorted(ts, t, side="right")) - 1
        if i >= len(ts) - 1:  # the end point, exactly
            q, dq = self.positions_rad[-1].copy(), self.velocities_rad_s[-1].copy()
        elif t == ts[i]:  # a sample point, exactly (as numpy.interp)
            q, dq = self.positions_rad[i].copy(), self.velocities_rad_s[i].copy()
        else:
            h, dt = ts[i + 1] - ts[i], t - ts[i]
            q0, q1 = self.positions_rad[i], self.positions_rad[i + 1]
            v0, v1 = self.velocities_rad_s[i], self.velocities_rad_s[i + 1]
            q = (q1 - q0) / h * dt + q0
            dq = (v1 - v0) / h * dt + v0
        return q, dq, np.zeros_like(q)


def wire_segment(segment: TrajectorySegment, rate_hz: float) -> SampledSegment:
    """The samples that go on the wire for ``segment``.

    A :class:`SampledSegment` that is already no denser than ``rate_hz`` travels as it
    is (no resampling error); anything else is sampled at ``rate_hz``, end points
    included.
    """
    if isinstance(segment, SampledSegment) and len(segment.times_s) >= 2:
        span = float(segment.times_s[-1] - segment.times_s[0])
        if span <= 0 or (len(segment.times_s) - 1) / span <= rate_hz * 1.001:
            return segment
    return SampledSegment.from_segment(segment, rate_hz)


def encode_segment(
    segment: SampledSegment,
) -> tuple[list[str], list[float], list[float], list[float]]:
    """The four method arguments of ``ExecuteTrajectory`` for a sampled segment."""
    return (
        list(segment.joint_names),
        np.asarray(segment.times_s, dtype=float).tolist(),
        np.asarray(segment.positions_rad, dtype=float).ravel().tolist(),
        np.asarray(segment.velocities_rad_s, dtype=float).ravel().tolist(),
    )


def decode_segment(joint_names: Any, times: Any, positions: Any, velocities: Any) -> WireSegment:
    """Rebuild (and check) a :class:`WireSegment` from ``ExecuteTrajectory`` arguments.

    Checks the structure only (the robot's joints and limits are
    :func:`sbc.kernel.contracts.check_segment`'s): at least one joint name; 2 to
    :data:`MAX_SAMPLES` sample times, starting at 0, strictly increasing, no denser than
    :data:`MAX_RATE_HZ`, spanning at most :data:`~sbc.kernel.contracts.MAX_SEGMENT_S`; one
    position and one velocity per sample and joint; every value finite.

    Raises:
        ArgumentError: naming the argument (index 0..3) and what is wrong with it.
    """
    names = tuple(str(n) for n in (joint_names or ()))
    j = len(names)
    if j == 0:
        raise ArgumentError("JointNames: must not be empty", 0)
    n = len(times) if times is not None else 0
    if n > MAX_SAMPLES:  # before any array is built from it
        raise ArgumentError(f"Times: {n} samples, more than {MAX_SAMPLES}", 1, "BadOutOfRange")
    t = np.asarray(times if times is not None else [], dtype=float)
    if t.ndim != 1 or len(t) < 2:
        raise ArgumentError(f"Times: must hold at least 2 samples, got {t.size}", 1)
    if not np.all(np.isfinite(t)):
        raise ArgumentError("Times: must be finite", 1)
    if abs(t[0]) > 1e-12 or not np.all(np.diff(t) > 0):
        raise ArgumentError("Times: must start at 0 and increase strictly", 1)
    duration = float(t[-1])
    if duration > MAX_SEGMENT_S:
        raise ArgumentError(
            f"Times: the segment lasts {duration:.6g} s, longer than {MAX_SEGMENT_S:g} s",
            1,
            "BadOutOfRange",
        )
    densest = max(2, math.ceil(duration * MAX_RATE_HZ) + 1)
    if n > densest:
        raise ArgumentError(
            f"Times: {n} samples over {duration:.6g} s, denser than {MAX_RATE_HZ:g} Hz",
            1,
            "BadOutOfRange",
        )
    for index, name, values in ((2, "Positions", positions), (3, "Velocities", velocities)):
        size = len(values) if values is not None else 0
        if size != n * j:
            raise ArgumentError(
                f"{name}: must hold {n} samples x {j} joints = {n * j} values, got {size}",
                index,
            )
    q = np.asarray(positions, dtype=float)
    dq = np.asarray(velocities, dtype=float)
    if not np.all(np.isfinite(q)):
        raise ArgumentError("Positions: must be finite", 2)
    if not np.all(np.isfinite(dq)):
        raise ArgumentError("Velocities: must be finite", 3)
    return WireSegment(names, t, q.reshape(n, j), dq.reshape(n, j))


def trajectory_timeout_s(call_timeout_s: float, duration_s: float) -> float:
    """How long a client waits for ``ExecuteTrajectory``: a real controller (or a GUI
    paced to real time) needs the segment's duration, plus margin for settling."""
    return float(call_timeout_s) + 2.0 * max(0.0, float(duration_s))
