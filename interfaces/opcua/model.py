"""The OPC UA information model of the cell, shared by the client and the server.

The address space follows the browse names of OPC 40010 (Robotics) where they fit, in
our own namespace (:data:`NAMESPACE_URI`); ``docs/opcua.md`` documents every node and
every deviation. Everything here is plain Python (no ``asyncua``), so the model can be
read, tested and documented without the optional extra::

    Objects
    ├─ MotionDeviceSystem
    │  ├─ MotionDevices/<robot>
    │  │  ├─ ParameterSet/{JointNames, State}
    │  │  ├─ Axes/<joint>/ParameterSet/{ActualPosition, ActualSpeed}
    │  │  ├─ Gripper/{ParameterSet/HeldPart, Open(), Close(Part)}
    │  │  └─ ExecuteTrajectory(JointNames, Times, Positions, Velocities)
    │  └─ Controllers/Controller
    │     ├─ ParameterSet/{Backend, Seed, LastError}
    │     └─ Reset(Seed)
    └─ Cell
       ├─ ParameterSet/{NumParts, NumTransferLocations}
       ├─ Belt/{ParameterSet/TlParts, Advance()}
       ├─ AssemblyStation/ParameterSet/MountedParts
       └─ Clock/ParameterSet/SimTime

A trajectory segment travels as four arrays (:func:`encode_segment`): the joint names,
the sample times [s] (strictly increasing from 0), the positions [rad] and the
velocities [rad/s], both flattened sample-major (``[q(t0) j1..jJ, q(t1) j1..jJ, ...]``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from sbc.contracts import SampledSegment, TrajectorySegment
from sbc.errors import ConfigError

#: Our namespace (versioned: a change of meaning gets a new URI).
NAMESPACE_URI = "urn:sbc:opcua:cell:v1"
#: Where ``sbc serve`` listens and ``--interface opcua`` connects unless told otherwise.
DEFAULT_ENDPOINT = "opc.tcp://127.0.0.1:4840"
#: The port OPC UA registered with IANA (used when an endpoint names none).
DEFAULT_PORT = 4840
#: Default rate at which segments are sampled for the wire (keeps messages small; the
#: end points are always exact, so a kinematic run is bit-identical to a direct one).
DEFAULT_RATE_HZ = 100.0
#: Longest trajectory the server accepts, in samples (~ 20 min at 100 Hz).
MAX_SAMPLES = 120_000

#: Values of ``.../ParameterSet/State`` of the motion device.
STATE_IDLE = "Idle"
STATE_MOVING = "Moving"
STATE_ERROR = "Error"

# Browse names (the namespace index is looked up at run time from NAMESPACE_URI).
MOTION_DEVICE_SYSTEM = "MotionDeviceSystem"
MOTION_DEVICES = "MotionDevices"
CONTROLLERS = "Controllers"
CONTROLLER = "Controller"
AXES = "Axes"
PARAMETER_SET = "ParameterSet"
CELL = "Cell"
BELT = "Belt"
STATION = "AssemblyStation"
CLOCK = "Clock"
GRIPPER = "Gripper"

# Method browse names.
M_EXECUTE_TRAJECTORY = "ExecuteTrajectory"
M_OPEN = "Open"
M_CLOSE = "Close"
M_ADVANCE = "Advance"
M_RESET = "Reset"

# Variable browse names.
V_JOINT_NAMES = "JointNames"
V_STATE = "State"
V_ACTUAL_POSITION = "ActualPosition"
V_ACTUAL_SPEED = "ActualSpeed"
V_HELD_PART = "HeldPart"
V_BACKEND = "Backend"
V_SEED = "Seed"
V_LAST_ERROR = "LastError"
V_NUM_PARTS = "NumParts"
V_NUM_TLS = "NumTransferLocations"
V_TL_PARTS = "TlParts"
V_MOUNTED_PARTS = "MountedParts"
V_SIM_TIME = "SimTime"

#: UNECE codes (OPC UA EUInformation) of the joint units: radian, radian per second.
UNIT_RAD = ("C81", "rad", "radian")
UNIT_RAD_S = ("2A", "rad/s", "radian per second")
#: The namespace of UNECE units in EUInformation (OPC 10000-8).
UNECE_NAMESPACE = "http://www.opcfoundation.org/UA/units/un/cefact"


def unece_unit_id(code: str) -> int:
    """The EUInformation ``UnitId`` of a UNECE common code (OPC 10000-8, 5.6.3)."""
    uid = 0
    for ch in code:
        uid = (uid << 8) | ord(ch)
    return uid


# Browse paths from the Objects folder, as tuples of browse names. "<robot>" and
# "<joint>" are filled in from the server's robot.
def robot_path(robot: str) -> tuple[str, ...]:
    """``MotionDeviceSystem/MotionDevices/<robot>``."""
    return (MOTION_DEVICE_SYSTEM, MOTION_DEVICES, robot)


def axis_path(robot: str, joint: str) -> tuple[str, ...]:
    """``.../<robot>/Axes/<joint>/ParameterSet``."""
    return (*robot_path(robot), AXES, joint, PARAMETER_SET)


CONTROLLER_PATH = (MOTION_DEVICE_SYSTEM, CONTROLLERS, CONTROLLER)
CELL_PATH = (CELL,)
BELT_PATH = (CELL, BELT)
STATION_PATH = (CELL, STATION)
CLOCK_PATH = (CELL, CLOCK)


def node_id_string(path: Sequence[str]) -> str:
    """The string NodeId identifier the server gives the node at ``path`` (dotted path).

    Clients should resolve nodes by browse path (names are what the model fixes); the
    dotted string ids only make the server's address space easy to read.
    """
    return ".".join(path)


def parse_endpoint(url: str) -> tuple[str, int]:
    """Host and port of an ``opc.tcp://HOST[:PORT][/path]`` endpoint.

    Raises:
        ConfigError: for another scheme, no host, a bad port, or credentials in the URL
            (they would show in process lists and logs; use the environment instead).
    """
    if not isinstance(url, str) or not url:
        raise ConfigError(f"--endpoint: expected opc.tcp://HOST:PORT, got {url!r}")
    parts = urlsplit(url)
    if parts.scheme != "opc.tcp":
        raise ConfigError(f"--endpoint: expected an opc.tcp://HOST:PORT URL, got {url!r}")
    if "@" in parts.netloc:
        # Never echo the URL here: it holds the secret.
        raise ConfigError(
            "--endpoint: credentials in the URL are refused; use --user and "
            "SBC_OPCUA_PASSWORD or --password-file"
        )
    try:
        port = parts.port
    except ValueError:
        raise ConfigError(f"--endpoint: bad port in {url!r}") from None
    if not parts.hostname:
        raise ConfigError(f"--endpoint: no host in {url!r}")
    return parts.hostname, DEFAULT_PORT if port is None else port


def format_endpoint(host: str, port: int) -> str:
    """``opc.tcp://host:port`` (IPv6 hosts in brackets)."""
    return f"opc.tcp://[{host}]:{port}" if ":" in host else f"opc.tcp://{host}:{port}"


class WireSegment(SampledSegment):
    """A :class:`SampledSegment` as the server rebuilds it from ``ExecuteTrajectory``.

    Same samples, same values: :meth:`sample` interpolates all joints at once with
    exactly ``numpy.interp``'s arithmetic, instead of one ``interp`` per joint -- a
    backend samples at every simulation step (240 Hz in PyBullet), so this is the hot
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

    Raises:
        ValueError: naming what is malformed (shapes, times, non-finite values).
    """
    names = tuple(str(n) for n in (joint_names or ()))
    t = np.asarray(times if times is not None else [], dtype=float)
    q = np.asarray(positions if positions is not None else [], dtype=float)
    dq = np.asarray(velocities if velocities is not None else [], dtype=float)
    j = len(names)
    if j == 0:
        raise ValueError("JointNames must not be empty")
    if t.ndim != 1 or len(t) < 2:
        raise ValueError(f"Times must hold at least 2 samples, got {t.size}")
    if len(t) > MAX_SAMPLES:
        raise ValueError(f"Times holds {len(t)} samples, more than {MAX_SAMPLES}")
    n = len(t)
    if q.size != n * j or dq.size != n * j:
        raise ValueError(
            f"Positions and Velocities must hold {n} samples x {j} joints = {n * j} values, "
            f"got {q.size} and {dq.size}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
        raise ValueError("Times, Positions and Velocities must be finite")
    if abs(t[0]) > 1e-12 or not np.all(np.diff(t) > 0):
        raise ValueError("Times must start at 0 and increase strictly")
    return WireSegment(names, t, q.reshape(n, j), dq.reshape(n, j))


def trajectory_timeout_s(call_timeout_s: float, duration_s: float) -> float:
    """How long a client waits for ``ExecuteTrajectory``: a real controller (or a GUI
    paced to real time) needs the segment's duration, plus margin for settling."""
    return float(call_timeout_s) + 2.0 * max(0.0, float(duration_s))


def require_asyncua() -> Any:
    """Import and return ``asyncua``.

    Raises:
        ConfigError: naming the extra to install when ``asyncua`` is missing.
    """
    try:
        import asyncua
    except ImportError:
        raise ConfigError(
            "the OPC UA interface needs the optional extra 'opcua': pip install 'sbc[opcua]'"
        ) from None
    return asyncua
