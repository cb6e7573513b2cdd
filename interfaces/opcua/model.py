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

The argument checks live in :mod:`interfaces.opcua.arguments`, the segment encoding in
:mod:`interfaces.opcua.wire` and the endpoints in :mod:`interfaces.opcua.endpoint`;
every name of theirs is importable from here as well (``m.parse_arguments``, ...).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

# Re-exported (``m.parse_arguments``, ...): the redundant aliases mark them public.
from interfaces.opcua.arguments import ACCEPTED_TYPES as ACCEPTED_TYPES
from interfaces.opcua.arguments import INTEGER_TYPES as INTEGER_TYPES
from interfaces.opcua.arguments import Arg as Arg
from interfaces.opcua.arguments import ArgumentError as ArgumentError
from interfaces.opcua.arguments import describe_value as describe_value
from interfaces.opcua.arguments import parse_arguments as parse_arguments
from interfaces.opcua.endpoint import DEFAULT_ENDPOINT as DEFAULT_ENDPOINT
from interfaces.opcua.endpoint import DEFAULT_PORT as DEFAULT_PORT
from interfaces.opcua.endpoint import format_endpoint as format_endpoint
from interfaces.opcua.endpoint import parse_endpoint as parse_endpoint
from interfaces.opcua.wire import DEFAULT_RATE_HZ as DEFAULT_RATE_HZ
from interfaces.opcua.wire import MAX_RATE_HZ as MAX_RATE_HZ
from interfaces.opcua.wire import MAX_SAMPLES as MAX_SAMPLES
from interfaces.opcua.wire import WireSegment as WireSegment
from interfaces.opcua.wire import decode_segment as decode_segment
from interfaces.opcua.wire import encode_segment as encode_segment
from interfaces.opcua.wire import trajectory_timeout_s as trajectory_timeout_s
from interfaces.opcua.wire import wire_segment as wire_segment
from sbc.kernel.errors import ConfigError

#: Our namespace (versioned: a change of meaning gets a new URI).
NAMESPACE_URI = "urn:sbc:opcua:cell:v1"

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


def node_id_string(path: Sequence[str]) -> str:
    """The string NodeId identifier the server gives the node at ``path`` (dotted path).

    Clients should resolve nodes by browse path (names are what the model fixes); the
    dotted string ids only make the server's address space easy to read.
    """
    return ".".join(path)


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
