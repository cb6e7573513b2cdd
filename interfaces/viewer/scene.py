"""The viser scene of a cell: robot meshes, table, belt, station, obstacles, parts, panel.

:class:`CellScene` starts a viser server (loopback unless told otherwise), builds the
static cell from its :class:`~sbc.kernel.contracts.CellSpec` and the robot from the URDF of
its :class:`~sbc.kernel.contracts.RobotSpec` (viser draws it through yourdfpy, meshes
included), and draws a :class:`~interfaces.viewer.picture.CellPicture` whenever
:meth:`CellScene.draw` is called: joints, fingers, and one box per part where it is,
in the part's colour. A panel shows the run's fields (cycle, state vector, action,
task, simulated time) and a speed slider.

viser prints a banner and status lines on standard output through ``rich``; the
command line keeps standard output for its ``key: value`` results, so they are sent
to standard error (the banner not at all: :meth:`CellScene.url` is what to print).
"""

from __future__ import annotations

import ipaddress
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from interfaces.viewer import DEFAULT_HOST, DEFAULT_PORT
from interfaces.viewer.picture import CellPicture
from sbc.kernel.contracts import BoxSpec, CellSpec, MotionModel, RobotSpec
from sbc.kernel.errors import ConfigError, InterfaceError

#: Vertical field of view of the initial camera [rad] (tests project the robot with it).
CAMERA_FOV_RAD = float(np.deg2rad(45.0))


@dataclass(frozen=True)
class TaughtPointView:
    """A taught point to mark in the scene (``sbc view``).

    Attributes:
        name: Its name (``above TL 2``, ``at the station (part 3)``).
        q: Its joint configuration, or None if it could not be solved.
        pose: 4x4 world TCP pose it stands for.
        ok: Whether it is reachable and free of collisions.
        note: Why not, or its clearance.
        part: The part held or grasped there (0: none).
    """

    name: str
    q: tuple[float, ...] | None
    pose: np.ndarray = field(repr=False)
    ok: bool = True
    note: str = ""
    part: int = 0


def check_host(host: str, flag: str = "--view-host") -> str:
    """A host name or address to serve on.

    Raises:
        ConfigError: for an empty or malformed value.
    """
    if not isinstance(host, str) or not host.strip() or any(c.isspace() for c in host):
        raise ConfigError(f"{flag}: expected a host name or address, got {host!r}")
    return host


def is_loopback(host: str) -> bool:
    """Whether ``host`` is reachable from this machine only."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_port(port: Any, flag: str = "--view-port") -> int:
    """A TCP port 0..65535 (0: any free port).

    Raises:
        ConfigError: naming ``flag`` and the value.
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ConfigError(f"{flag}: expected a port 0..65535 (0: any free one), got {port!r}")
    return port


def _xyz(values: Iterable[Any]) -> tuple[float, float, float]:
    """Three values (a position, a size, an RGB colour) as the floats viser takes."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def _quaternion(values: Iterable[Any]) -> tuple[float, float, float, float]:
    w, x, y, z = (float(v) for v in values)
    return (w, x, y, z)


def _wxyz(rotation: np.ndarray) -> tuple[float, float, float, float]:
    from viser import transforms as tf

    return _quaternion(tf.SO3.from_matrix(np.asarray(rotation)[:3, :3]).wxyz)


def _box_wxyz(box: BoxSpec) -> tuple[float, float, float, float]:
    from viser import transforms as tf

    so3 = tf.SO3.from_rpy_radians(box.roll_rad, box.pitch_rad, box.yaw_rad)
    return _quaternion(so3.wxyz)


def camera_view(cell: CellSpec, robot: RobotSpec) -> tuple[np.ndarray, np.ndarray]:
    """Eye and look-at point of the initial camera: the robot's work, from the front
    right and above -- the belt, the station and the module being built large, the
    robot beside them."""
    work = [np.asarray(cell.station.center_xyz_m)] + [np.asarray(p) for p in cell.tl_positions_m]
    base = np.asarray(robot.base_pose)[:3, 3]
    target = 0.75 * np.mean(work, axis=0) + 0.25 * base + np.array([0.0, 0.0, 0.15])
    # About half as far away as the table is large (the default table: 1.9 m).
    table = np.asarray(cell.table.size_m[:2], dtype=float)
    direction = np.array([1.6, -0.6, 0.75]) / np.linalg.norm([1.6, -0.6, 0.75])
    return target + direction * max(0.8, 0.6 * float(np.linalg.norm(table))), target


class CellScene:
    """A viser server showing one cell (see the module docstring).

    Args:
        cell: The cell.
        robot: The robot, mounted in the cell.
        n_parts: Parts n of the product.
        motion: The process model's motion model (forward kinematics for the pictures).
        host: Address to serve on (default loopback).
        port: Port (0: any free one). viser moves to the next free port when this one
            is taken; :attr:`port` is the one it serves on.
        title: Shown at the top of the panel.

    Raises:
        ConfigError: for a bad host or port.
        InterfaceError: if the server cannot start or the robot cannot be drawn.
    """

    def __init__(
        self,
        cell: CellSpec,
        robot: RobotSpec,
        n_parts: int,
        motion: MotionModel,
        *,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        title: str = "SBC cell",
    ) -> None:
        import rich

        self.cell = cell
        self.robot = robot
        self.motion = motion
        self.host = check_host(host)
        self.requested_port = check_port(port)
        # No banner on standard output (results go there); later status lines of viser
        # to standard error.
        rich.reconfigure(stderr=True, quiet=True)
        try:
            import viser

            self.server = viser.ViserServer(host=self.host, port=port, label=title, verbose=False)
        except OSError as exc:
            raise InterfaceError(f"viewer: cannot serve on {host}:{port}: {exc}") from None
        finally:
            rich.reconfigure(stderr=True)
        self.port = int(self.server.get_port())
        self._lock = threading.Lock()
        self._parts: dict[str, tuple[int, Any]] = {}
        self._panel_text = ""
        self._drawn_q: tuple[float, ...] | None = None
        try:
            self._build(n_parts, title)
        except Exception:
            self.close()
            raise

    # -- building ------------------------------------------------------------------------
    def _build(self, n_parts: int, title: str) -> None:
        server = self.server
        server.gui.configure_theme(
            control_layout="floating", show_share_button=False, dark_mode=False
        )
        server.scene.set_up_direction("+z")
        # Sky and ambient light instead of viser's default HDRI environment: about as
        # pleasant, and a software renderer (a browser without a GPU) shows the scene in
        # seconds instead of the quarter of a minute the environment map costs it.
        server.scene.configure_environment_map(hdri=None)
        server.scene.add_light_hemisphere(
            "/lights/sky", sky_color=(255, 255, 255), ground_color=(120, 110, 100), intensity=1.6
        )
        server.scene.add_light_ambient("/lights/ambient", intensity=0.6)
        eye, target = camera_view(self.cell, self.robot)
        cam = server.initial_camera
        cam.position = tuple(eye)
        cam.look_at = tuple(target)
        cam.up = (0.0, 0.0, 1.0)
        cam.fov = CAMERA_FOV_RAD
        self.camera_eye, self.camera_target = eye, target
        server.scene.world_axes.visible = False
        cell = self.cell
        for name, box in (("table", cell.table), ("belt", cell.belt), ("station", cell.station)):
            self._static_box(f"/cell/{name}", box)
        labels: list[tuple[str, str, tuple[float, float, float]]] = []
        for i, box in enumerate(cell.obstacles):
            self._static_box(f"/cell/obstacles/{i}", box)
            top = np.asarray(box.center_xyz_m, dtype=float) + (0.0, 0.0, box.size_m[2] / 2 + 0.02)
            labels.append((f"/labels/obstacle{i}", box.name or f"obstacle {i + 1}", _xyz(top)))
        for k, p in enumerate(cell.tl_positions_m, start=1):
            # A thin light square under each TL, and its name beside the belt.
            server.scene.add_box(
                f"/cell/tl{k}",
                color=(0.85, 0.85, 0.85),
                dimensions=(0.05, 0.05, 0.001),
                position=(p[0], p[1], p[2] + 0.0006),
                cast_shadow=False,
            )
            beside = (p[0], p[1] + cell.belt.size_m[1] / 2 + 0.03, p[2])  # beside the belt
            labels.append((f"/labels/tl{k}", f"TL {k}", _xyz(beside)))

        def add_labels(target: Any) -> None:
            for name, text, where in labels:
                target.add_label(name, text, position=where)

        # Top-level labels at world positions, sent again to every page that connects:
        # labels nested in other nodes did not show on every page load.
        add_labels(server.scene)
        server.on_client_connect(lambda client: add_labels(getattr(client, "scene", server.scene)))
        self._robot_root = server.scene.add_frame(
            "/robot",
            show_axes=False,
            position=tuple(np.asarray(self.robot.base_pose)[:3, 3]),
            wxyz=_wxyz(np.asarray(self.robot.base_pose)),
        )
        try:
            from viser.extras import ViserUrdf

            self.urdf = ViserUrdf(server, Path(self.robot.urdf_path), root_node_name="/robot")
        except Exception as exc:  # a URDF yourdfpy cannot read, a missing mesh
            raise InterfaceError(
                f"viewer: cannot draw robot {self.robot.name!r} from {self.robot.urdf_path}: "
                f"{type(exc).__name__}: {exc}"
            ) from None
        self._actuated = tuple(self.urdf.get_actuated_joint_names())
        self.panel = server.gui.add_markdown("")
        self.speed: Any = None  # the slider, once something plays

    def add_speed_control(self, speed: float, on_speed: Callable[[float], None]) -> None:
        """A slider for the playback speed (0..20 x real time) that calls ``on_speed``."""
        self.speed = self.server.gui.add_slider(
            "speed (x real time)",
            min=0.0,
            max=20.0,
            step=0.25,
            initial_value=float(min(max(speed, 0.0), 20.0)),
        )

        @self.speed.on_update
        def _(_: Any) -> None:
            on_speed(float(self.speed.value))

    def _static_box(self, name: str, box: BoxSpec) -> None:
        alpha = float(box.rgba[3])
        self.server.scene.add_box(
            name,
            color=_xyz(box.rgba[:3]),
            dimensions=_xyz(box.size_m),
            position=_xyz(box.center_xyz_m),
            wxyz=_box_wxyz(box),
            opacity=None if alpha >= 1.0 else alpha,
        )

    # -- drawing -------------------------------------------------------------------------
    @property
    def url(self) -> str:
        """Where a browser finds the view."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        if host in ("0.0.0.0", "[::]"):
            host = "127.0.0.1"
        return f"http://{host}:{self.port}"

    def clients(self) -> int:
        """Browser tabs connected now."""
        return len(self.server.get_clients())

    def wait_for_client(self, timeout_s: float | None = None) -> bool:
        """Block until a browser tab is connected; False if ``timeout_s`` passed."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not self.clients():
            if deadline is not None and time.monotonic() > deadline:
                return False
            time.sleep(0.05)
        return True

    def robot_configuration(
        self,
        q: Sequence[float] | NDArray[np.floating],
        fingers: Sequence[float] | NDArray[np.floating],
    ) -> np.ndarray:
        """The URDF's actuated joint vector for arm joints ``q`` and finger positions."""
        values = dict(zip(self.robot.joint_names, (float(x) for x in q), strict=True))
        values.update(zip(self.robot.gripper_joint_names, (float(x) for x in fingers), strict=True))
        return np.array([values.get(n, 0.0) for n in self._actuated])

    def draw(self, picture: CellPicture, panel: dict[str, Any]) -> None:
        """Show ``picture`` and the panel fields (only what changed is sent)."""
        with self._lock:
            cfg = tuple(self.robot_configuration(picture.q, picture.gripper_positions()))
            if cfg != self._drawn_q:
                self.urdf.update_cfg(np.array(cfg))
                self._drawn_q = cfg
            self._draw_parts(picture)
            text = panel_markdown(panel)
            if text != self._panel_text:
                self.panel.content = text
                self._panel_text = text

    def _draw_parts(self, picture: CellPicture) -> None:
        scene = self.server.scene
        seen = set()
        for shown in picture.parts():
            seen.add(shown.key)
            old = self._parts.get(shown.key)
            position = _xyz(shown.pose[:3, 3])
            wxyz = _wxyz(shown.pose)
            rgba = self.cell.part_rgba[shown.part - 1]
            colour = _xyz(rgba[:3])
            size = _xyz(self.cell.part_sizes_m[shown.part - 1])
            # Opaque, whatever the layout's alpha (a translucent cover made the finished
            # module look faded).
            opacity = None
            if old is not None:
                handle = old[1]
                if old[0] != shown.part:
                    # Another part in this place (the belt moved on): the same box, new
                    # looks; a box removed and added again flickers.
                    handle.color, handle.dimensions, handle.opacity = colour, size, opacity
                    self._parts[shown.key] = (shown.part, handle)
                handle.position = position
                handle.wxyz = wxyz
                continue
            handle = scene.add_box(
                f"/parts/{shown.key}",
                color=colour,
                dimensions=size,
                position=position,
                wxyz=wxyz,
                opacity=opacity,
            )
            self._parts[shown.key] = (shown.part, handle)
        for key in [k for k in self._parts if k not in seen]:
            self._parts.pop(key)[1].remove()

    def show_taught_points(
        self, points: Sequence[TaughtPointView], on_select: Callable[[TaughtPointView], None]
    ) -> None:
        """Mark ``points`` (a green dot each, a red sphere where not ``ok``, the names
        of close unusable points under one label) and offer a picker, grouped by TL and
        station, that calls ``on_select`` with the chosen one
        (:mod:`interfaces.viewer.taught`)."""
        from interfaces.viewer.taught import mark_taught_points

        mark_taught_points(self.server, points, on_select, _xyz, _wxyz)

    def close(self) -> None:
        """Stop serving (idempotent)."""
        server = getattr(self, "server", None)
        if server is not None:
            del self.server  # closed: as before the server started
            server.stop()


def panel_markdown(panel: dict[str, Any]) -> str:
    """The panel's fields as a small Markdown table, in a fixed order."""
    labels = (
        ("title", None),
        ("cycle", "cycle"),
        ("state", "state vector"),
        ("action", "action"),
        ("task", "task"),
        ("sim_time_s", "simulated time"),
        ("status", "status"),
        ("point", "taught point"),
        ("note", "note"),
    )
    rows = []
    head = ""
    for key, label in labels:
        if key not in panel:
            continue
        value = panel[key]
        if key == "title":
            head = f"**{value}**\n\n"
            continue
        if key == "sim_time_s":
            value = f"{float(value):.2f} s"
        elif key == "state":
            value = "[" + " ".join(str(int(v)) for v in value) + "]"
        rows.append(f"| {label} | {value} |")
    if not rows:
        return head
    return head + "| | |\n|---|---|\n" + "\n".join(rows)
