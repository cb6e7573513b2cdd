"""The OPC UA information model of the cell, shared by the client and the server.

The address space follows the browse names of OPC 40010 (Robotics) where they fit, in
our own namespace (:data:`NAMESPACE_URI`); ``docs/opcua.md`` documents every node and
every deviation. :data:`NODES` is the one declarative table of the model: the server
builds its address space from it, the client resolves its nodes from it. Everything
here is plain Python (no ``asyncua``), so the model can be read, tested and documented
without the optional extra::

    Objects
    ├─ MotionDeviceSystem
    │  ├─ MotionDevices/<robot>
    │  │  ├─ ParameterSet/{JointNames, LowerLimits, UpperLimits, MaxVelocities, State}
    │  │  ├─ Axes/<joint>/ParameterSet/{ActualPosition, ActualSpeed}
    │  │  ├─ Gripper/{ParameterSet/HeldPart, Open(), Close(Part)}
    │  │  ├─ ExecuteTrajectory(JointNames, Times, Positions, Velocities[, ContactMove])
    │  │  └─ Abort()
    │  └─ Controllers/Controller
    │     ├─ ParameterSet/{Backend, Seed, LastError, ControlOwner}
    │     └─ Reset(Seed)
    └─ Cell
       ├─ ParameterSet/{NumParts, NumTransferLocations}
       ├─ Belt/{ParameterSet/TlParts, Advance()}
       ├─ AssemblyStation/ParameterSet/MountedParts
       └─ Clock/ParameterSet/SimTime

A trajectory segment travels as four arrays (:func:`encode_segment`): the joint names,
the sample times [s] (strictly increasing from 0), the positions [rad] and the
velocities [rad/s], both flattened sample-major (``[q(t0) j1..jJ, q(t1) j1..jJ, ...]``).
Method arguments are checked by :func:`parse_arguments` (types, counts) and
:func:`decode_segment` (shapes, sample rate, duration); a malformed one raises
:class:`ArgumentError` naming it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from sbc.kernel.contracts import MAX_SEGMENT_S, SampledSegment, TrajectorySegment
from sbc.kernel.errors import ConfigError

#: Our namespace (versioned: a change of meaning gets a new URI).
NAMESPACE_URI = "urn:sbc:opcua:cell:v1"
#: Where ``sbc serve`` listens and ``--interface opcua`` connects unless told otherwise.
DEFAULT_ENDPOINT = "opc.tcp://127.0.0.1:4840"
#: The port OPC UA registered with IANA (used when an endpoint names none).
DEFAULT_PORT = 4840
#: Default rate at which segments are sampled for the wire (keeps messages small; the
#: end points are always exact, so a kinematic run is bit-identical to a direct one).
DEFAULT_RATE_HZ = 100.0
#: Longest trajectory the server accepts, in samples (10 min at 200 Hz).
MAX_SAMPLES = 120_000
#: Densest sampling the server accepts [Hz]: a segment of duration T may carry at most
#: ``ceil(T x MAX_RATE_HZ) + 1`` samples (what ``SampledSegment.from_segment`` makes).
MAX_RATE_HZ = 10_000.0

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
M_ABORT = "Abort"

# Variable browse names.
V_JOINT_NAMES = "JointNames"
V_LOWER_LIMITS = "LowerLimits"
V_UPPER_LIMITS = "UpperLimits"
V_MAX_VELOCITIES = "MaxVelocities"
V_CONTROL_OWNER = "ControlOwner"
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
UNIT_S = ("SEC", "s", "second")
#: The namespace of UNECE units in EUInformation (OPC 10000-8).
UNECE_NAMESPACE = "http://www.opcfoundation.org/UA/units/un/cefact"


def unece_unit_id(code: str) -> int:
    """The EUInformation ``UnitId`` of a UNECE common code (OPC 10000-8, 5.6.3)."""
    uid = 0
    for ch in code:
        uid = (uid << 8) | ord(ch)
    return uid


# Browse paths from the Objects folder, as tuples of browse names.
CONTROLLER_PATH = (MOTION_DEVICE_SYSTEM, CONTROLLERS, CONTROLLER)
CELL_PATH = (CELL,)
BELT_PATH = (CELL, BELT)
STATION_PATH = (CELL, STATION)
CLOCK_PATH = (CELL, CLOCK)

# -- the node table ---------------------------------------------------------------------
#: Placeholders in :attr:`Node.path`: the motion device's name and an axis's joint name.
ROBOT = "<robot>"
JOINT = "<joint>"

OBJECT, FOLDER, VARIABLE, METHOD = "object", "folder", "variable", "method"

#: OPC UA built-in types of the model's values (``ua.VariantType`` names) and the
#: variant types a method argument of that type may arrive as.
INTEGER_TYPES = ("SByte", "Byte", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
ACCEPTED_TYPES: dict[str, tuple[str, ...]] = {
    "String": ("String",),
    "Double": ("Double", "Float"),
    "Int32": INTEGER_TYPES,
    "Int64": INTEGER_TYPES,
    "Boolean": ("Boolean",),
}


@dataclass(frozen=True)
class Arg:
    """An input argument of a method.

    Attributes:
        name: Its name (what errors name).
        vtype: Its OPC UA type (a key of :data:`ACCEPTED_TYPES`).
        array: One-dimensional array (True) or scalar.
        doc: Its description (the method's InputArguments property carries it).
        optional: May be left out by a caller that sends only the arguments before it
            (trailing arguments only; an omitted one arrives as ``None``).
    """

    name: str
    vtype: str
    array: bool
    doc: str
    optional: bool = False

    @property
    def signature(self) -> str:
        """``Name: Type`` or ``Name: Type[]`` (in brackets if optional)."""
        text = f"{self.name}: {self.vtype}{'[]' if self.array else ''}"
        return f"[{text}]" if self.optional else text


@dataclass(frozen=True)
class Node:
    """One node of the model (a row of :data:`NODES`).

    Attributes:
        key: How client and server code refer to it (per-joint nodes: ``key:<joint>``).
        path: Browse path from the Objects folder; may hold :data:`ROBOT` and
            :data:`JOINT`.
        kind: :data:`OBJECT`, :data:`FOLDER`, :data:`VARIABLE` or :data:`METHOD`.
        vtype: A variable's OPC UA type.
        array: A variable holding a one-dimensional array.
        unit: A variable's UNECE unit ``(code, symbol, name)`` (EngineeringUnits).
        args: A method's input arguments.
        commands: A method that commands the cell (needs the control lease).
        doc: One line for the documentation and the node's Description.
    """

    key: str
    path: tuple[str, ...]
    kind: str
    vtype: str = ""
    array: bool = False
    unit: tuple[str, str, str] | None = None
    args: tuple[Arg, ...] = ()
    commands: bool = False
    doc: str = ""

    @property
    def per_joint(self) -> bool:
        """One node per axis (the path holds :data:`JOINT`)."""
        return JOINT in self.path

    @property
    def name(self) -> str:
        """The browse name."""
        return self.path[-1]

    @property
    def label(self) -> str:
        """How messages name a method: ``ExecuteTrajectory``, ``Gripper.Close``, ..."""
        parent = self.path[-2] if len(self.path) >= 2 else ""
        owner = {GRIPPER: "Gripper.", BELT: "Belt."}.get(parent, "")
        return owner + self.name

    @property
    def signature(self) -> str:
        """``Close(Part: Int32)``."""
        return f"{self.label}({', '.join(a.signature for a in self.args)})"

    def concrete(self, robot: str, joint: str = "") -> tuple[str, ...]:
        """The path with the placeholders filled in."""
        return tuple(robot if p == ROBOT else joint if p == JOINT else p for p in self.path)

    def concrete_key(self, joint: str = "") -> str:
        """``key`` (or ``key:<joint>`` for a per-joint node)."""
        return f"{self.key}:{joint}" if self.per_joint else self.key


_R = (MOTION_DEVICE_SYSTEM, MOTION_DEVICES, ROBOT)
_RP = (*_R, PARAMETER_SET)
_A = (*_R, AXES, JOINT)
_G = (*_R, GRIPPER)
_C = CONTROLLER_PATH
_CELL_P = (*CELL_PATH, PARAMETER_SET)

#: The model, parents before children (the order the server builds it in).
NODES: tuple[Node, ...] = (
    Node("mds", (MOTION_DEVICE_SYSTEM,), OBJECT, doc="OPC 40010 entry point"),
    Node("devices", (MOTION_DEVICE_SYSTEM, MOTION_DEVICES), FOLDER),
    Node("robot", _R, OBJECT, doc="the motion device (OPC 40010 MotionDevice)"),
    Node("robot_params", _RP, OBJECT),
    Node(
        "joint_names",
        (*_RP, V_JOINT_NAMES),
        VARIABLE,
        "String",
        True,
        doc="actuated joints, the order of every joint vector",
    ),
    Node(
        "lower",
        (*_RP, V_LOWER_LIMITS),
        VARIABLE,
        "Double",
        True,
        UNIT_RAD,
        doc="lower position limit of every joint",
    ),
    Node(
        "upper",
        (*_RP, V_UPPER_LIMITS),
        VARIABLE,
        "Double",
        True,
        UNIT_RAD,
        doc="upper position limit of every joint",
    ),
    Node(
        "max_velocity",
        (*_RP, V_MAX_VELOCITIES),
        VARIABLE,
        "Double",
        True,
        UNIT_RAD_S,
        doc="velocity limit of every joint",
    ),
    Node("state", (*_RP, V_STATE), VARIABLE, "String", doc="Idle | Moving | Error"),
    Node("axes", (*_R, AXES), FOLDER),
    Node("axis", _A, OBJECT, doc="one joint (OPC 40010 Axis)"),
    Node("axis_params", (*_A, PARAMETER_SET), OBJECT),
    Node(
        "q",
        (*_A, PARAMETER_SET, V_ACTUAL_POSITION),
        VARIABLE,
        "Double",
        unit=UNIT_RAD,
        doc="measured position",
    ),
    Node(
        "dq",
        (*_A, PARAMETER_SET, V_ACTUAL_SPEED),
        VARIABLE,
        "Double",
        unit=UNIT_RAD_S,
        doc="measured velocity",
    ),
    Node(
        "trajectory",
        (*_R, M_EXECUTE_TRAJECTORY),
        METHOD,
        args=(
            Arg("JointNames", "String", True, "joint order of every sample"),
            Arg("Times", "Double", True, "sample times [s], 0 first, strictly increasing"),
            Arg("Positions", "Double", True, "positions [rad], sample-major"),
            Arg("Velocities", "Double", True, "velocities [rad/s], sample-major"),
            Arg(
                "ContactMove",
                "Boolean",
                False,
                "a grasp or place move: the gripper may touch its part, the part its "
                "support (default false: a transit move, no contact)",
                optional=True,
            ),
        ),
        commands=True,
        doc="follow a rest-to-rest segment from the current joint state; returns at its end",
    ),
    Node(
        "abort",
        (*_R, M_ABORT),
        METHOD,
        doc="stop the running motion (any session; needs no control lease)",
    ),
    Node("gripper", _G, OBJECT),
    Node("gripper_params", (*_G, PARAMETER_SET), OBJECT),
    Node(
        "held",
        (*_G, PARAMETER_SET, V_HELD_PART),
        VARIABLE,
        "Int32",
        doc="the part in the gripper (0 = none)",
    ),
    Node(
        "open",
        (*_G, M_OPEN),
        METHOD,
        commands=True,
        doc="release whatever is held, where it is",
    ),
    Node(
        "close",
        (*_G, M_CLOSE),
        METHOD,
        args=(Arg("Part", "Int32", False, "the part expected under the TCP, 0..n (0: any)"),),
        commands=True,
        doc="grasp the part under the TCP",
    ),
    Node("controllers", (MOTION_DEVICE_SYSTEM, CONTROLLERS), FOLDER),
    Node("controller", _C, OBJECT, doc="OPC 40010 Controller"),
    Node("controller_params", (*_C, PARAMETER_SET), OBJECT),
    Node(
        "backend",
        (*_C, PARAMETER_SET, V_BACKEND),
        VARIABLE,
        "String",
        doc="what the controller runs (pybullet, kinematic)",
    ),
    Node(
        "seed",
        (*_C, PARAMETER_SET, V_SEED),
        VARIABLE,
        "Int64",
        doc="seed of the belt's part feed in use",
    ),
    Node(
        "error",
        (*_C, PARAMETER_SET, V_LAST_ERROR),
        VARIABLE,
        "String",
        doc='one line; "" after a successful command',
    ),
    Node(
        "owner",
        (*_C, PARAMETER_SET, V_CONTROL_OWNER),
        VARIABLE,
        "String",
        doc='who holds the control lease ("" = nobody)',
    ),
    Node(
        "reset",
        (*_C, M_RESET),
        METHOD,
        args=(Arg("Seed", "Int64", False, "seed of the belt's part feed, 0..2^63-1"),),
        commands=True,
        doc="rebuild the cell for Seed",
    ),
    Node("cell", CELL_PATH, OBJECT, doc="the cell's peripherals (not in OPC 40010)"),
    Node("cell_params", _CELL_P, OBJECT),
    Node("n_parts", (*_CELL_P, V_NUM_PARTS), VARIABLE, "Int32", doc="n of the product"),
    Node("n_tls", (*_CELL_P, V_NUM_TLS), VARIABLE, "Int32", doc="c"),
    Node("belt", BELT_PATH, OBJECT),
    Node("belt_params", (*BELT_PATH, PARAMETER_SET), OBJECT),
    Node(
        "tl",
        (*BELT_PATH, PARAMETER_SET, V_TL_PARTS),
        VARIABLE,
        "Int32",
        True,
        doc="part on TL 1..c (0 = empty)",
    ),
    Node(
        "advance",
        (*BELT_PATH, M_ADVANCE),
        METHOD,
        commands=True,
        doc="one belt cycle",
    ),
    Node("station", STATION_PATH, OBJECT),
    Node("station_params", (*STATION_PATH, PARAMETER_SET), OBJECT),
    Node(
        "mounted",
        (*STATION_PATH, PARAMETER_SET, V_MOUNTED_PARTS),
        VARIABLE,
        "Int32",
        True,
        doc="mounted parts, ascending",
    ),
    Node("clock", CLOCK_PATH, OBJECT),
    Node("clock_params", (*CLOCK_PATH, PARAMETER_SET), OBJECT),
    Node(
        "time",
        (*CLOCK_PATH, PARAMETER_SET, V_SIM_TIME),
        VARIABLE,
        "Double",
        unit=UNIT_S,
        doc="the cell clock since the last Reset",
    ),
)

_BY_KEY = {node.key: node for node in NODES}


def node(key: str) -> Node:
    """The row of :data:`NODES` with ``key`` (``KeyError`` for an unknown one)."""
    return _BY_KEY[key]


def parent_of(entry: Node) -> Node | None:
    """The node ``entry`` is a component of (None: the Objects folder)."""
    for other in NODES:
        if other.path == entry.path[:-1]:
            return other
    return None


def address_space(robot: str, joints: Sequence[str]) -> Iterator[tuple[str, Node, tuple[str, ...]]]:
    """Every node of a controller for ``robot`` with ``joints``, parents first, as
    ``(concrete key, row, concrete path)``."""
    for entry in NODES:
        for joint in joints if entry.per_joint else ("",):
            yield entry.concrete_key(joint), entry, entry.concrete(robot, joint)


def parse_arguments(method: Node, variants: Sequence[Any]) -> list[Any]:
    """The Python values of a method call's input arguments, checked against ``method``.

    Variants are duck-typed (``VariantType.name``, ``Value``, ``is_array``,
    ``Dimensions``), so this needs no asyncua. Integers arrive as ``int`` (never bool),
    doubles as ``float``, arrays as lists (a null array as ``[]``).

    Raises:
        ArgumentError: for a wrong argument count, type or array rank, naming it.
    """
    want = method.args
    required = sum(1 for a in want if not a.optional)
    if not required <= len(variants) <= len(want):
        count = f"{required} to {len(want)}" if required < len(want) else str(required)
        raise ArgumentError(
            f"expected {count} argument{'s' if len(want) != 1 else ''} "
            f"({', '.join(a.signature for a in want) or 'none'}), got {len(variants)}",
            index=None,
            code="BadArgumentsMissing" if len(variants) < required else "BadTooManyArguments",
        )
    given = [
        _argument(i, arg, v)
        for i, (arg, v) in enumerate(zip(want[: len(variants)], variants, strict=True))
    ]
    return given + [None] * (len(want) - len(given))


def _argument(index: int, arg: Arg, variant: Any) -> Any:
    vtype = getattr(getattr(variant, "VariantType", None), "name", None)
    value = getattr(variant, "Value", variant)
    is_array = bool(getattr(variant, "is_array", isinstance(value, list)))
    dims = getattr(variant, "Dimensions", None)
    if vtype is None:  # a plain Python value (tests, in-process callers)
        vtype = _python_type(value)
    got = describe_value(vtype, value, is_array)
    if vtype not in ACCEPTED_TYPES[arg.vtype] or is_array != arg.array or (dims and len(dims) > 1):
        raise ArgumentError(
            f"{arg.name}: expected {arg.vtype}{'[]' if arg.array else ''}, got {got}",
            index=index,
            code="BadTypeMismatch",
        )
    if arg.array:
        items = list(value) if value is not None else []
        kind = str if arg.vtype == "String" else float if arg.vtype == "Double" else int
        # A typed numeric array as asyncua decodes it holds only numbers of its type (and
        # trajectories hold thousands: the hot path); strings may be null, plain Python
        # values anything.
        typed = getattr(variant, "VariantType", None) is not None and kind is not str
        for i, item in enumerate(() if typed else items):
            ok = (
                isinstance(item, kind) and not isinstance(item, bool)
                if kind is not float
                else isinstance(item, int | float) and not isinstance(item, bool)
            )
            if not ok:
                raise ArgumentError(
                    f"{arg.name}[{i}]: expected {arg.vtype}, got {item!r:.40}",
                    index=index,
                    code="BadTypeMismatch",
                )
        return [float(x) for x in items] if kind is float else items
    if arg.vtype in ("Int32", "Int64"):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ArgumentError(
                f"{arg.name}: expected {arg.vtype}, got {got}", index=index, code="BadTypeMismatch"
            )
        return int(value)
    if arg.vtype == "Boolean":
        if not isinstance(value, bool):
            raise ArgumentError(
                f"{arg.name}: expected Boolean, got {got}", index=index, code="BadTypeMismatch"
            )
        return value
    if not isinstance(value, str):
        raise ArgumentError(
            f"{arg.name}: expected {arg.vtype}, got {got}", index=index, code="BadTypeMismatch"
        )
    return value


def _python_type(value: Any) -> str:
    item = value[0] if isinstance(value, list) and value else value
    if isinstance(item, bool):
        return "Boolean"
    if isinstance(item, int):
        return "Int64"
    if isinstance(item, float):
        return "Double"
    if isinstance(item, str):
        return "String"
    return type(item).__name__


def describe_value(vtype: str, value: Any, is_array: bool) -> str:
    """``String 'abc'``, ``Double 1.5``, ``String[2]``: a value for a one-line message."""
    if is_array:
        return f"{vtype}[{len(value) if value is not None else 0}]"
    return f"{vtype} {value!r:.40}"


class ArgumentError(ValueError):
    """A method argument (or the argument list) is malformed.

    Attributes:
        index: The argument's position (None: the list as a whole, e.g. its length).
        code: The per-argument status code name (``BadTypeMismatch``,
            ``BadOutOfRange``, ``BadInvalidArgument``, ...); the call itself always
            returns ``BadInvalidArgument``.
    """

    def __init__(
        self, message: str, index: int | None = None, code: str = "BadInvalidArgument"
    ) -> None:
        super().__init__(message)
        self.index = index
        self.code = code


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
