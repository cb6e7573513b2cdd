"""Recording a run (``--record``): an animated GIF, WebP or MP4, plus a PNG of the end.

Frames come from the backend's own renderer (PyBullet's TinyRenderer, headless) from a
named camera view or an explicit eye and target (:class:`sbc.kernel.contracts.Camera`), at the
size asked for. The recorder is a :class:`~sbc.kernel.contracts.RunObserver`: it starts with the
run, samples a frame every ``speed / fps`` seconds of simulated time through the
backend's step hook, and draws on each frame an overlay of what the run is doing --
cycle, the learned action, the current task (from the plan's timeline,
:mod:`interfaces.plans`) and the simulated time -- so a recording explains itself. Played at
``fps``, the video runs ``speed`` times faster than the simulated cell.

The format follows the file name: ``.gif`` (the default; Pillow, one palette for the
whole film), ``.webp`` (Pillow, lossy, about a fifth of the GIF) or ``.mp4`` (H.264
through imageio-ffmpeg, the extra ``video``; even sizes only). A GIF keeps at most
``max_frames`` frames: whenever it holds more, every other frame is dropped and the
sampling period doubled, so the frames always cover the whole run evenly.

A backend can be recorded if it declares the :class:`sbc.kernel.contracts.Renders` and
:class:`sbc.kernel.contracts.NotifiesSteps` capabilities.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from interfaces.plans import describe_action, describe_task, task_at, timeline
from sbc.kernel.atomic import Stage, check_writable
from sbc.kernel.contracts import (
    CAMERA_VIEWS,
    Camera,
    Interface,
    JointState,
    MotionPlan,
    NotifiesSteps,
    Renders,
    RunObserver,
    State,
)
from sbc.kernel.errors import ConfigError, InputError, OutputError

#: Playback speed relative to simulated time (e.g. 4 = four times faster).
DEFAULT_SPEEDUP = 4.0
DEFAULT_SIZE = (640, 480)
#: Frames per second of the film (a GIF plays at most 50: its delays are in 1/100 s).
DEFAULT_FPS = 10.0
MAX_FPS = 60.0
MAX_SIDE = 3840
#: Frames a GIF keeps (it halves its rate beyond); a video keeps up to MAX_VIDEO_FRAMES.
GIF_MAX_FRAMES = 150
MAX_VIDEO_FRAMES = 20_000
FORMATS = (".gif", ".webp", ".mp4")


def parse_size(text: str, flag: str = "--size") -> tuple[int, int]:
    """``WxH`` -> ``(W, H)``, each 16..3840.

    Raises:
        ConfigError: naming ``flag`` and the value.
    """
    m = re.fullmatch(r"\s*(\d{1,5})\s*[xX]\s*(\d{1,5})\s*", str(text))
    if not m or not all(16 <= int(v) <= MAX_SIDE for v in m.groups()):
        raise ConfigError(f"{flag}: expected WIDTHxHEIGHT, each 16..{MAX_SIDE}, got {text!r}")
    return int(m.group(1)), int(m.group(2))


def parse_point(text: str, flag: str) -> tuple[float, float, float]:
    """``X,Y,Z`` in metres.

    Raises:
        ConfigError: naming ``flag`` and the value.
    """
    parts = str(text).split(",")
    try:
        xyz = tuple(float(p) for p in parts)
    except ValueError:
        xyz = ()
    if len(xyz) != 3 or not all(np.isfinite(xyz)) or max(abs(v) for v in xyz) > 100:
        raise ConfigError(f"{flag}: expected X,Y,Z in metres, got {text!r}")
    return xyz


def camera_of(view: str | None, eye: str | None, target: str | None) -> str | Camera:
    """The camera of ``--camera NAME`` or ``--camera-eye X,Y,Z --camera-target X,Y,Z``.

    Raises:
        ConfigError: for an unknown name, half an eye/target pair, or both forms.
    """
    if (eye is None) != (target is None):
        raise ConfigError("--camera-eye and --camera-target: give both (or --camera NAME)")
    if eye is not None:
        if view is not None:
            raise ConfigError("--camera: give a view name or an eye and a target, not both")
        e, t = parse_point(eye, "--camera-eye"), parse_point(str(target), "--camera-target")
        if np.linalg.norm(np.subtract(e, t)) < 1e-3:
            raise ConfigError("--camera-eye: must differ from --camera-target")
        return Camera(e, t)
    view = "cell" if view is None else view
    if view not in CAMERA_VIEWS:
        raise ConfigError(f"--camera: expected one of {', '.join(CAMERA_VIEWS)}, got {view!r}")
    return view


def require_video() -> Any:
    """imageio with its ffmpeg, for ``.mp4``.

    Raises:
        ConfigError: naming the extra to install.
    """
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        raise ConfigError(
            "--record: .mp4 needs the extra 'video' (pip install -e \".[video]\"); "
            ".gif and .webp need nothing more"
        ) from None
    return imageio


class Recorder(RunObserver):
    """Samples frames of a renderable backend during a run and writes the film + PNG.

    Args:
        path: Output path; its suffix picks the format (``.gif``, ``.webp``, ``.mp4``).
        width: Frame width in pixels.
        height: Frame height in pixels.
        fps: Frames per second of the film.
        speed: Playback speed relative to simulated time.
        camera: A view name of :data:`~sbc.kernel.contracts.CAMERA_VIEWS` or a
            :class:`~sbc.kernel.contracts.Camera`.
        overlay: Draw cycle, action, task and time on every frame.
        max_frames: Upper bound on frames (default: 150 for a GIF).
        n_parts: Parts n of the product (names the part an action takes).

    Raises:
        ConfigError: for another suffix, bad sizes or rates, an odd size for MP4, or a
            missing extra.
        InputError: for a folder that does not exist.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        width: int = DEFAULT_SIZE[0],
        height: int = DEFAULT_SIZE[1],
        fps: float = DEFAULT_FPS,
        speed: float = DEFAULT_SPEEDUP,
        camera: str | Camera = "cell",
        overlay: bool = True,
        max_frames: int | None = None,
        n_parts: int = 0,
    ) -> None:
        self.path = Path(path)
        self.format = self.path.suffix.lower()
        if self.format not in FORMATS:
            raise ConfigError(f"--record: expected a .gif, .webp or .mp4 path, got {str(path)!r}")
        if not self.path.parent.is_dir():
            raise InputError(f"--record: directory {str(self.path.parent)!r} does not exist")
        check_writable(self.path)
        for name, value in (("width", width), ("height", height)):
            if type(value) is not int or not 16 <= value <= MAX_SIDE:
                raise ConfigError(
                    f"--size: {name} must be an integer 16..{MAX_SIDE}, got {value!r}"
                )
        limit = GIF_MAX_FRAMES if self.format == ".gif" else MAX_VIDEO_FRAMES
        max_frames = limit if max_frames is None else max_frames
        if type(max_frames) is not int or max_frames < 2:
            raise ConfigError(f"recorder max_frames: expected an integer >= 2, got {max_frames!r}")
        top = 50.0 if self.format == ".gif" else MAX_FPS
        if not isinstance(fps, int | float) or not 0.5 <= fps <= top:
            raise ConfigError(f"--fps: expected 0.5..{top:g} frames per second, got {fps!r}")
        if not isinstance(speed, int | float) or not 0.05 <= speed <= 1000:
            raise ConfigError(f"--record-speed: expected 0.05..1000 x real time, got {speed!r}")
        if self.format == ".mp4":
            if width % 2 or height % 2:
                raise ConfigError(
                    f"--size: an MP4 needs an even width and height, got {width}x{height}"
                )
            require_video()
        self.width, self.height = width, height
        self.fps, self.speed = float(fps), float(speed)
        self.camera = camera
        self.overlay = overlay
        self.max_frames = max_frames
        self.period_s = self.speed / self.fps
        self.frames: list[np.ndarray] = []
        self._backend: Any = None  # a Renders Interface once attached
        self._next_t = 0.0
        self._label: dict[str, Any] = {}
        self._plan: tuple[Any, ...] = ()
        self._plan_tasks: tuple[Any, ...] = ()
        self._plan_t0 = 0.0
        self._n_parts = int(n_parts)

    def set_parts(self, n_parts: int) -> None:
        """Parts n of the product (names the part an action takes in the overlay)."""
        self._n_parts = int(n_parts)

    @property
    def summary_path(self) -> Path:
        """Where :meth:`finish` writes the final-assembly PNG, named after the film:
        ``run_final.png`` for ``run.gif``, ``run_mp4_final.png`` for ``run.mp4`` (so a
        film in another format next to it does not replace the GIF's)."""
        kind = "" if self.format == ".gif" else f"_{self.format[1:]}"
        return self.path.with_name(f"{self.path.stem}{kind}_final.png")

    @staticmethod
    def check(backend: Interface) -> None:
        """Refuse a backend that cannot render, before anything runs.

        Raises:
            ConfigError: if the backend does not declare the :class:`Renders` and
                :class:`NotifiesSteps` capabilities.
        """
        if not (isinstance(backend, Renders) and isinstance(backend, NotifiesSteps)):
            raise ConfigError(
                f"--record: interface {backend.name!r} cannot render frames; use pybullet"
            )

    @property
    def attached(self) -> bool:
        """Whether :meth:`attach` has been called."""
        return self._backend is not None

    def attach(self, backend: Interface) -> None:
        """Start sampling ``backend`` (connected, its run started) at every simulation step.

        Raises:
            ConfigError: if the backend cannot render, or the camera view is unknown.
        """
        self.check(backend)
        if not isinstance(backend, NotifiesSteps):  # check() refused it: for the type checker
            return
        self._backend = backend
        self._next_t = float(backend.sim_time_s)
        backend.add_step_listener(self._on_step)
        self.capture()

    # -- the run observer -------------------------------------------------------------------
    def run_started(self, interface: Interface, seed: int) -> None:
        if not self.attached:
            self.attach(interface)
        self._label = {"seed": seed}

    def cell_observed(
        self, cycle: int, obs: Any, state: State, joints: JointState, sim_time_s: float
    ) -> None:
        self._label["cycle"] = cycle

    def plan_started(
        self, cycle: int, state: State, action: int, plan: MotionPlan, sim_time_s: float
    ) -> None:
        self._label["action"] = describe_action(action, tuple(state), self._n_parts)
        self._plan = timeline(plan)
        self._plan_tasks = plan.tasks
        self._plan_t0 = sim_time_s
        if not self._plan and plan.tasks:
            self._label["task"] = describe_task(plan.tasks[0])

    def run_ended(self, assembled: bool, cycles: int, sim_time_s: float) -> None:
        self._label["end"] = f"assembled after {cycles} cycles" if assembled else "not assembled"

    # -- frames ---------------------------------------------------------------------------
    def _on_step(self, sim_time_s: float) -> None:
        if sim_time_s + 1e-9 >= self._next_t:
            self.capture(sim_time_s)
            self._next_t = sim_time_s + self.period_s

    def _text(self, sim_time_s: float | None) -> str:
        lab = self._label
        if self._plan:
            # The task from plan time; the backend's gripper and settling time make it lag
            # the robot by a fraction of a second at most.
            i = task_at(self._plan, (sim_time_s or self._plan_t0) - self._plan_t0)
            if 0 <= i < len(self._plan_tasks):
                lab["task"] = describe_task(self._plan_tasks[i])
        bits = []
        if "cycle" in lab:
            bits.append(f"cycle {lab['cycle']}")
        if "action" in lab:
            bits.append(lab["action"])
        if "task" in lab:
            bits.append(lab["task"])
        if "end" in lab:
            bits = [bits[0], lab["end"]] if bits else [lab["end"]]
        if sim_time_s is not None:
            bits.append(f"t = {sim_time_s:.1f} s")
        return "  |  ".join(bits)

    def capture(self, sim_time_s: float | None = None) -> None:
        """Render one frame now (also called by the backend hook)."""
        frame = np.asarray(self._backend.render_rgb(self.width, self.height, self.camera))
        frame = frame[:, :, :3].astype(np.uint8, copy=False)
        if self.overlay:
            t = float(self._backend.sim_time_s) if sim_time_s is None else sim_time_s
            frame = draw_overlay(frame, self._text(t))
        self.frames.append(frame)
        if len(self.frames) > self.max_frames:
            # Keep the coverage uniform: drop every other frame, halve the rate.
            self.frames = self.frames[::2]
            self.period_s *= 2.0

    def finish(self, stage: Stage | None = None) -> dict[str, str | int]:
        """Render the last frame and the final assembly and write both files: into
        ``stage`` (published with the command's other outputs), else atomically together.

        Returns:
            ``{"record": film path, "record_final": png path, "frames": count}``.
        """
        if self._backend is None:
            raise ConfigError("recorder: finish() called before attach()")
        self.capture()
        if len(self.frames) > self.max_frames:
            self.frames = self.frames[-self.max_frames :]
        self._backend.remove_step_listener(self._on_step)
        from PIL import Image

        own = stage is None
        stage = Stage() if stage is None else stage
        # The finished module stays on screen for two seconds.
        hold = max(1, int(round(2.0 * self.fps)))
        written = len(self.frames)  # a GIF or WebP shows its last frame for 2 s
        if self.format == ".gif":
            self._write_gif(stage, hold)
        elif self.format == ".webp":
            images = [Image.fromarray(f) for f in self.frames]
            self._write_animation(stage, images, "WEBP", quality=80, method=4)
        else:
            self._write_mp4(stage, hold)
            written += hold  # an MP4 repeats its last frame for 2 s
        wide = np.asarray(self._backend.render_rgb(480, 360, "cell"))[:, :, :3]
        close = np.asarray(self._backend.render_rgb(480, 360, "station"))[:, :, :3]
        summary = Image.fromarray(np.concatenate([wide, close], axis=1).astype(np.uint8))
        stage.write(self.summary_path, lambda fh: summary.save(fh, format="PNG"))
        if own:
            try:
                stage.publish()
            finally:
                stage.discard()
        return {
            "record": str(self.path),
            "record_final": str(self.summary_path),
            "frames": written,
        }

    def _frame_ms(self) -> int:
        """Display time of one frame: its share of simulated time, ``speed`` times faster
        (a GIF that dropped frames shows each longer)."""
        return max(20, int(round(1000 * self.period_s / self.speed)))

    def _write_gif(self, stage: Stage, hold: int) -> None:
        from PIL import Image

        images = [Image.fromarray(f) for f in self.frames]
        # One palette for the whole GIF keeps it small and avoids colour flicker; the
        # last frame (every part in view) picks it.
        palette = images[-1].quantize(colors=192, method=Image.Quantize.MEDIANCUT)
        frames = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
        self._write_animation(stage, frames, "GIF", optimize=True)

    def _write_animation(
        self, stage: Stage, frames: list[Any], image_format: str, **options: Any
    ) -> None:
        """An animated GIF or WebP of Pillow ``frames``; the finished module stays on
        screen for two seconds."""
        durations = [self._frame_ms()] * len(frames)
        durations[-1] = 2000
        stage.write(
            self.path,
            lambda fh: frames[0].save(
                fh,
                format=image_format,
                save_all=True,
                append_images=frames[1:],
                duration=durations,
                loop=0,
                **options,
            ),
        )

    def _write_mp4(self, stage: Stage, hold: int) -> None:
        imageio = require_video()
        # ffmpeg writes a file by name: a temporary sibling, copied into the stage.
        try:
            fd, tmp = tempfile.mkstemp(
                prefix=f".{self.path.stem}.", suffix=".mp4", dir=self.path.parent
            )
            os.close(fd)
        except OSError as exc:
            raise OutputError(f"{self.path}: cannot write ({exc.strerror or exc})") from None
        try:
            try:
                writer = imageio.get_writer(
                    tmp,
                    format="FFMPEG",
                    fps=self.fps,
                    codec="libx264",
                    quality=7,
                    pixelformat="yuv420p",
                    macro_block_size=2,
                    ffmpeg_log_level="quiet",  # its failures are ours to report, in one line
                )
                try:
                    for frame in self.frames:
                        writer.append_data(frame)
                    for _ in range(hold):
                        writer.append_data(self.frames[-1])
                finally:
                    writer.close()
                data = Path(tmp).read_bytes()
            except OSError as exc:
                first = (exc.strerror or str(exc) or type(exc).__name__).splitlines()[0]
                raise OutputError(f"{self.path}: cannot write ({first})") from None
        finally:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        # ffmpeg writes the index ("moov") last; without it (a full disk) the film is cut off.
        if b"moov" not in data:
            raise OutputError(f"{self.path}: cannot write (ffmpeg could not finish the film; is "
                              "the disk full?)")  # fmt: skip
        stage.write(self.path, lambda fh: fh.write(data))


#: Height of the overlay band as a fraction of the frame height (at least 18 px).
OVERLAY_BAND = 0.06


def draw_overlay(frame: np.ndarray, text: str) -> np.ndarray:
    """``frame`` with ``text`` in white on a dark band across its top."""
    if not text:
        return frame
    from PIL import Image, ImageDraw, ImageFont

    h, w = frame.shape[:2]
    band = max(18, int(round(h * OVERLAY_BAND)))
    out = frame.copy()
    out[:band] = (out[:band].astype(np.uint16) * 35 // 100).astype(np.uint8)
    img = Image.fromarray(out)
    size = max(10, int(band * 0.62))
    try:
        font: Any = ImageFont.load_default(size=size)
    except (TypeError, OSError):  # a Pillow without FreeType: its small bitmap font
        font = ImageFont.load_default()
    draw = ImageDraw.Draw(img)
    # Shrink the text until it fits the width.
    while size > 8 and draw.textlength(text, font=font) > w - 12:
        size -= 1
        with contextlib.suppress(TypeError, OSError):
            font = ImageFont.load_default(size=size)
    draw.text((6, (band - size) // 2 - 1), text, fill=(255, 255, 255), font=font)
    return np.asarray(img)
