"""Robot models: a URDF from example-robot-data plus a small TOML configuration.

A robot configuration (``process_models/data/robots/<name>.toml``) names the URDF, the
TCP link, the arm and gripper joints, the home configuration, the base pose, and the
acceleration and jerk limits that URDFs do not carry. Position and velocity limits come
from the URDF unless the configuration overrides them. See ``data/robots/README.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np

from process_models import urdf as urdf_files
from process_models.kinematics import (
    Kinematics,
    build_kinematics,
    pose_from_xyz_rpy,
    tcp_pose,
)
from sbc.kernel.errors import CellError
from sbc.kernel.ranges import Range, check_name, shown
from sbc.kernel.textfile import check_keys, file_kind, load_toml, missing_hint

#: Robots shipped in ``process_models/data/robots``.
BUILTIN_ROBOTS = ("panda", "ur5")

_POSITION = Range(-10.0, 10.0, "m")
_ANGLE = Range(-2 * math.pi, 2 * math.pi, "rad")
#: The range of every number of a robot file (every list element; the URDF's limits,
#: used where the file has none, are checked the same way). Besides: lower limits below
#: upper limits, ``home_rad`` within them; ``robot.name`` one line of printable characters.
RANGES: dict[str, Range] = {
    "robot.base_xyz_m": _POSITION,
    "robot.base_rpy_rad": _ANGLE,
    "robot.tcp_offset_xyz_m": _POSITION,
    "robot.tcp_offset_rpy_rad": _ANGLE,
    "robot.home_rad": Range(-100.0, 100.0, "rad"),
    "limits.lower_rad": Range(-100.0, 100.0, "rad"),
    "limits.upper_rad": Range(-100.0, 100.0, "rad"),
    "limits.max_velocity_rad_s": Range(0.0, 100.0, "rad/s", open_low=True),
    "limits.max_acceleration_rad_s2": Range(0.0, 1e4, "rad/s^2", open_low=True),
    "limits.max_jerk_rad_s3": Range(0.0, 1e7, "rad/s^3", open_low=True),
    "gripper.open": Range(-1.0, 1.0, "m or rad"),
    "gripper.closed": Range(-1.0, 1.0, "m or rad"),
    "gripper.actuation_s": Range(0.0, 60.0, "s"),
}


def _frozen(values: Any) -> np.ndarray:
    arr = np.array(values, dtype=float)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class RobotModel:
    """The kinematic model of one jointed-arm robot with its gripper.

    Joint vectors are in the order of ``joint_names``; arrays are read-only.

    Attributes:
        name: Robot name (``panda``, ``ur5``, ...).
        urdf_path: The original URDF (mesh paths as ``package://`` URIs).
        config_path: The TOML configuration it was loaded from.
        joint_names: Actuated arm joints, root to tip.
        lower_rad: Lower position limits.
        upper_rad: Upper position limits.
        max_velocity_rad_s: Velocity limits.
        max_acceleration_rad_s2: Acceleration limits.
        max_jerk_rad_s3: Jerk limits.
        tcp_link: URDF link of the tool centre point.
        tcp_offset: Fixed 4x4 transform from ``tcp_link`` to the TCP.
        gripper_joint_names: Finger joints (empty for a rigid gripper).
        gripper_open_positions: Finger positions [m or rad] when open.
        gripper_closed_positions: Finger positions when fully closed.
        gripper_actuation_s: Seconds one close or open of the gripper takes (motion plans
            carry gripper events without a duration; the time-aware model adds this).
        home_rad: The home configuration.
        base_pose: 4x4 pose of the URDF root link in the world frame.
        kinematics: The pinocchio model (arm, fingers, collision geometry), mounted at
            ``base_pose``.
        srdf_path: The SRDF whose disabled collision pairs apply (None: none).
    """

    name: str
    urdf_path: Path
    config_path: Path
    joint_names: tuple[str, ...]
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    max_velocity_rad_s: np.ndarray
    max_acceleration_rad_s2: np.ndarray
    max_jerk_rad_s3: np.ndarray
    tcp_link: str
    tcp_offset: np.ndarray
    gripper_joint_names: tuple[str, ...]
    gripper_open_positions: tuple[float, ...]
    gripper_closed_positions: tuple[float, ...]
    home_rad: np.ndarray
    base_pose: np.ndarray
    kinematics: Kinematics = field(repr=False)
    srdf_path: Path | None = None
    gripper_actuation_s: float = 0.0
    _data: Any = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        # The FK workspace of this robot (pinocchio's model/data split: the model is
        # shared and constant, each user owns its data).
        object.__setattr__(self, "_data", self.kinematics.create_data())

    @property
    def dof(self) -> int:
        """Number of arm joints."""
        return len(self.joint_names)

    def fk(self, q: np.ndarray | tuple[float, ...]) -> np.ndarray:
        """World pose (4x4) of the TCP for arm joint positions ``q`` [rad]."""
        return tcp_pose(self.kinematics, self._data, np.asarray(q, dtype=float))

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether ``q`` respects the position limits (with tolerance ``tol``)."""
        return bool(np.all(q >= self.lower_rad - tol) and np.all(q <= self.upper_rad + tol))

    def with_base_pose(self, base_pose: np.ndarray) -> RobotModel:
        """A copy of this robot mounted at ``base_pose`` (4x4, world frame)."""
        base = _frozen(base_pose)
        kin = self.kinematics.mounted(np.asarray(base), np.asarray(self.base_pose))
        return dataclasses.replace(self, base_pose=base, kinematics=kin)

    def resolved_urdf_path(self, cache_dir: Path | str | None = None) -> Path:
        """A copy of the URDF with absolute mesh paths (for pybullet), written atomically.

        Args:
            cache_dir: Where to write it; default ``$SBC_CACHE_DIR`` or ``~/.cache/sbc``.
        """
        return urdf_files.write_resolved_urdf(
            self.urdf_path, Path(cache_dir) if cache_dir is not None else None
        )


def load_robot(name_or_path: str | Path) -> RobotModel:
    """Load a robot by built-in name (``panda``, ``ur5``) or from a TOML file path.

    Raises:
        CellError: for an unknown name, a missing or malformed file, or a configuration
            inconsistent with its URDF; the message names the file and field.
    """
    text_name = str(name_or_path)
    if text_name in BUILTIN_ROBOTS:
        res = resources.files("process_models").joinpath(f"data/robots/{text_name}.toml")
        path = Path(str(res))
    else:
        path = Path(name_or_path)
        if path.suffix != ".toml" and not path.exists():
            raise CellError(
                f"robot {text_name!r}: unknown; expected one of {list(BUILTIN_ROBOTS)} or a TOML path"
            )
    data = load_toml(path, CellError, "robot file", RANGES)
    return _parse_robot(data, path)


def referenced_files(name_or_path: str | Path | None) -> tuple[tuple[str, Path], ...]:
    """The files a robot TOML names (``robot.urdf``, ``robot.srdf``), as ``(label,
    path)``: inputs of a command that reads the robot, which no output may replace.
    Empty for a built-in robot and for an unreadable or malformed file (loading it
    reports that)."""
    if name_or_path is None or str(name_or_path) in BUILTIN_ROBOTS:
        return ()
    path = Path(name_or_path)
    try:
        rob = load_toml(path, CellError, "robot file").get("robot")
        if not isinstance(rob, dict):
            return ()
        out = []
        if isinstance(rob.get("urdf"), str) and rob["urdf"]:
            out.append((f"robot.urdf of {path}", _find_urdf(rob["urdf"], path)))
        ref = rob.get("srdf")
        if isinstance(ref, str) and ref:
            srdf = Path(ref) if Path(ref).is_absolute() else urdf_files.robots_dir() / ref
            out.append((f"robot.srdf of {path}", srdf if srdf.is_file() else path.parent / ref))
    except (CellError, OSError):
        return ()
    return tuple(out)


class _Fields:
    """Typed access to one TOML table with errors naming file and field."""

    def __init__(self, data: Any, table: str, source: Path) -> None:
        if not isinstance(data, dict):
            raise CellError(f"{source}: field {table!r} must be a table")
        self.data, self.table, self.source = data, table, source
        self.asked: set[str] = set()

    def where(self, key: str) -> str:
        self.asked.add(key)
        return f"{self.source}: field '{self.table}.{key}'"

    def done(self) -> None:
        """Refuse keys the parser did not ask for, naming the closest valid one."""
        check_keys(self.data, sorted(self.asked), f"{self.source}: [{self.table}]", CellError)

    def text(self, key: str, default: str | None = None) -> str:
        self.asked.add(key)
        value = self.data.get(key, default)
        if not isinstance(value, str) or not value:
            raise CellError(
                f"{self.where(key)}: expected a non-empty string, got {value!r}"
                + (missing_hint(self.data, key) if value is None else "")
            )
        return value

    def texts(self, key: str, default: list[str] | None = None) -> tuple[str, ...]:
        self.asked.add(key)
        value = self.data.get(key, default)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise CellError(f"{self.where(key)}: expected a list of strings, got {value!r}")
        return tuple(value)

    def floats(self, key: str, n: int | None, default: list[float] | None = None) -> np.ndarray:
        self.asked.add(key)
        value = self.data.get(key, default)
        rng = RANGES[f"{self.table}.{key}"]
        if (
            not isinstance(value, list)
            or not all(rng.contains(v) for v in value)
            or (n is not None and len(value) != n)
        ):
            size = f"{n} " if n is not None else ""
            hint = missing_hint(self.data, key) if value is None else ""
            raise CellError(
                f"{self.where(key)}: expected a list of {size}numbers {rng.phrase}, "
                f"got {shown(value)}{hint}"
            )
        return np.array(value, dtype=float)

    def positive(self, key: str, n: int, default: np.ndarray | None = None) -> np.ndarray:
        self.asked.add(key)
        if key not in self.data and default is not None:
            return default
        return self.floats(key, n)


def _find_urdf(ref: str, source: Path) -> Path:
    if ref.startswith("package://"):
        path = urdf_files.resolve_uri(ref, source.parent)
    elif Path(ref).is_absolute():
        path = Path(ref)
    else:
        # Relative to example-robot-data's robots/ first, then to the config file, then
        # to the built-in robot directory (a copied robot file keeps working).
        path = urdf_files.robots_dir() / ref
        if not path.exists():
            path = source.parent / ref
        if not path.exists():
            path = Path(str(resources.files("process_models").joinpath(f"data/robots/{ref}")))
    if not path.is_file():
        raise CellError(f"{source}: field 'robot.urdf': URDF {ref!r} not found")
    return path


@dataclass(frozen=True)
class _Limit:
    lower: float
    upper: float
    velocity: float


@dataclass(frozen=True)
class _Joint:
    name: str
    type: str
    limit: _Limit | None


def _urdf_joints(urdf_path: Path) -> dict[str, _Joint]:
    """The joints of a URDF by name, with their ``<limit>``.

    Only the robot's own ``<joint>`` elements: a ``<transmission>`` names joints too.
    The URDF's kinematics are read by pinocchio (:func:`build_kinematics`); this needs
    the joints' names, types and limits, which the XML gives directly (yourdfpy would
    also build the robot's scene, and importing it costs 0.9 s of every command).
    """
    try:
        root = ElementTree.parse(urdf_path).getroot()
    except (ElementTree.ParseError, OSError) as exc:
        raise CellError(f"{urdf_path}: cannot parse URDF ({exc})") from None
    if root.tag != "robot":
        raise CellError(f"{urdf_path}: not a URDF (its root is <{root.tag}>, expected <robot>)")
    joints: dict[str, _Joint] = {}
    for element in root.findall("joint"):
        name, kind = element.get("name"), element.get("type")
        if not name or not kind:
            raise CellError(f"{urdf_path}: a <joint> without a name or a type")
        limit = element.find("limit")
        # No bound given: 0 (the format's default), a continuous joint's a whole turn.
        low, high = (-math.pi, math.pi) if kind == "continuous" else (0.0, 0.0)
        try:
            bounds = (
                None
                if limit is None
                else _Limit(
                    float(limit.get("lower", low)),
                    float(limit.get("upper", high)),
                    float(limit.get("velocity", 0.0)),
                )
            )
        except ValueError:
            raise CellError(
                f"{urdf_path}: joint {name!r}: a <limit> value is not a number"
            ) from None
        joints[name] = _Joint(name, kind, bounds)
    return joints


def _parse_robot(data: dict[str, Any], source: Path) -> RobotModel:
    kind = file_kind(data)
    if kind not in (None, "robot"):
        raise CellError(f"{source}: this is a {kind} file, not a robot file")
    check_keys(data, ("robot", "limits", "gripper"), str(source), CellError, required=("robot",))
    rob = _Fields(data.get("robot"), "robot", source)
    lim = _Fields(data.get("limits", {}), "limits", source)
    grip = _Fields(data.get("gripper", {}), "gripper", source)
    urdf_path = _find_urdf(rob.text("urdf"), source)
    joint_map = _urdf_joints(urdf_path)
    joints = rob.texts("arm_joints")
    m = len(joints)
    for name in joints:
        if name not in joint_map:
            raise CellError(f"{rob.where('arm_joints')}: joint {name!r} not in {urdf_path.name}")
    base = pose_from_xyz_rpy(
        tuple(rob.floats("base_xyz_m", 3, [0.0, 0.0, 0.0])),
        tuple(rob.floats("base_rpy_rad", 3, [0.0, 0.0, 0.0])),
    )
    tcp_offset = pose_from_xyz_rpy(
        tuple(rob.floats("tcp_offset_xyz_m", 3, [0.0, 0.0, 0.0])),
        tuple(rob.floats("tcp_offset_rpy_rad", 3, [0.0, 0.0, 0.0])),
    )
    tcp_link = rob.text("tcp_link")
    g_joints = grip.texts("joints", [])
    for name in g_joints:
        if name not in joint_map:
            raise CellError(f"{grip.where('joints')}: joint {name!r} not in {urdf_path.name}")
    g_open = grip.floats("open", len(g_joints), [])
    g_closed = grip.floats("closed", len(g_joints), [])
    kinematics = build_kinematics(
        urdf_path,
        urdf_files.share_dir(),
        joints,
        g_joints,
        tuple(float(x) for x in g_open),
        tcp_link,
        tcp_offset,
        base,
        str(source),
    )
    urdf_joints = [joint_map[n] for n in joints]
    for j in urdf_joints:
        if j.limit is None and j.type != "continuous":
            raise CellError(f"{urdf_path}: joint {j.name!r} has no <limit>")
    lower = lim.floats("lower_rad", m, [j.limit.lower if j.limit else -np.pi for j in urdf_joints])
    upper = lim.floats("upper_rad", m, [j.limit.upper if j.limit else np.pi for j in urdf_joints])
    if not np.all(lower < upper):
        raise CellError(f"{lim.where('lower_rad')}: every lower limit must be below the upper")
    vel_urdf = np.array([j.limit.velocity if j.limit else 0.0 for j in urdf_joints])
    velocity = lim.positive("max_velocity_rad_s", m, vel_urdf if np.all(vel_urdf > 0) else None)
    accel = lim.positive("max_acceleration_rad_s2", m)
    jerk = lim.positive("max_jerk_rad_s3", m)
    home = rob.floats("home_rad", m)
    if not (np.all(home >= lower) and np.all(home <= upper)):
        raise CellError(f"{rob.where('home_rad')}: {home.tolist()} is outside the joint limits")
    srdf = _find_srdf(rob, urdf_path, source)
    name = check_name(rob.text("name"), rob.where("name"), CellError)
    actuation = RANGES["gripper.actuation_s"].check(
        grip.data.get("actuation_s", 0.0), grip.where("actuation_s"), CellError
    )
    for fields in (rob, lim, grip):
        fields.done()  # every key was asked for: none is a typo
    return RobotModel(
        name=name,
        urdf_path=urdf_path,
        config_path=source,
        joint_names=joints,
        lower_rad=_frozen(lower),
        upper_rad=_frozen(upper),
        max_velocity_rad_s=_frozen(velocity),
        max_acceleration_rad_s2=_frozen(accel),
        max_jerk_rad_s3=_frozen(jerk),
        tcp_link=tcp_link,
        tcp_offset=_frozen(tcp_offset),
        gripper_joint_names=g_joints,
        gripper_open_positions=tuple(float(x) for x in g_open),
        gripper_closed_positions=tuple(float(x) for x in g_closed),
        home_rad=_frozen(home),
        base_pose=_frozen(base),
        kinematics=kinematics,
        srdf_path=srdf,
        gripper_actuation_s=float(actuation),
    )


def _find_srdf(rob: _Fields, urdf_path: Path, source: Path) -> Path | None:
    """The SRDF whose disabled collision pairs apply (``robot.srdf``: relative to
    example-robot-data's ``robots/``, the TOML file or the built-in robot directory;
    else the one example-robot-data ships beside the URDF: ``../srdf/<urdf stem>.srdf``)."""
    rob.asked.add("srdf")
    ref = rob.data.get("srdf")
    if ref is None:
        guess = urdf_path.parent.parent / "srdf" / f"{urdf_path.stem}.srdf"
        return guess if guess.is_file() else None
    if not isinstance(ref, str) or not ref:
        raise CellError(f"{rob.where('srdf')}: expected a non-empty string, got {ref!r}")
    path = Path(ref) if Path(ref).is_absolute() else urdf_files.robots_dir() / ref
    if not path.is_file():
        path = source.parent / ref
    if not path.is_file():
        # The built-in robot directory last, as for the URDF: a copied robot file that
        # names a built-in SRDF (``ur5_franka_hand.srdf``) keeps working.
        path = Path(str(resources.files("process_models").joinpath(f"data/robots/{ref}")))
    if not path.is_file():
        raise CellError(f"{rob.where('srdf')}: SRDF {ref!r} not found")
    return path
