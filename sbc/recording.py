"""Recording a run as an animated GIF plus a PNG of the final assembly (``--record``).

Frames come from the backend's own renderer (PyBullet's TinyRenderer, headless) from a
fixed camera that shows belt, robot and assembly station. The recorder samples a frame
every ``period_s`` of simulated time; to keep the GIF small whatever the run's length,
it halves its frame rate (drops every other frame, doubles the period) whenever it holds
more than ``max_frames`` frames, so the frames always cover the whole run evenly.

A backend can be recorded if it declares the :class:`sbc.contracts.Renders` capability
(frames from a camera view, and a hook called after every simulation step).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from sbc.atomic import Stage, check_writable
from sbc.contracts import Interface, Renders
from sbc.errors import ConfigError, InputError

#: Playback speed of the GIF relative to simulated time (e.g. 4 = four times faster).
DEFAULT_SPEEDUP = 4.0


class Recorder:
    """Samples frames of a renderable backend during a run and writes GIF + PNG.

    Args:
        path: Output ``.gif`` path.
        width: Frame width in pixels.
        height: Frame height in pixels.
        max_frames: Upper bound on frames in the GIF.
        period_s: Initial sampling period in simulated seconds.
        speedup: GIF playback speed relative to simulated time.

    Raises:
        ConfigError: for a path that is not ``.gif`` or bad sizes.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        width: int = 320,
        height: int = 240,
        max_frames: int = 150,
        period_s: float = 0.4,
        speedup: float = DEFAULT_SPEEDUP,
    ) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".gif":
            raise ConfigError(f"--record: expected a .gif path, got {str(path)!r}")
        if not self.path.parent.is_dir():
            raise InputError(f"--record: directory {str(self.path.parent)!r} does not exist")
        check_writable(self.path)
        for name, value in (("width", width), ("height", height), ("max_frames", max_frames)):
            if type(value) is not int or value < 2:
                raise ConfigError(f"recorder {name}: expected an integer >= 2, got {value!r}")
        if not period_s > 0 or not speedup > 0:
            raise ConfigError("recorder period_s and speedup must be positive")
        self.width = width
        self.height = height
        self.max_frames = max_frames
        self.period_s = float(period_s)
        self.speedup = float(speedup)
        self.frames: list[np.ndarray] = []
        self._backend: Any = None  # a Renders Interface once attached
        self._next_t = 0.0

    @property
    def summary_path(self) -> Path:
        """Where :meth:`finish` writes the final-assembly PNG (``<stem>_final.png``)."""
        return self.path.with_name(self.path.stem + "_final.png")

    @staticmethod
    def check(backend: Interface) -> None:
        """Refuse a backend that cannot render, before anything runs.

        Raises:
            ConfigError: if the backend does not declare the :class:`Renders` capability.
        """
        if not isinstance(backend, Renders):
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
            ConfigError: if the backend cannot render.
        """
        self.check(backend)
        self._backend = backend
        self._next_t = float(backend.sim_time_s)
        backend.add_step_listener(self._on_step)
        self.capture()

    def _on_step(self, sim_time_s: float) -> None:
        if sim_time_s + 1e-9 >= self._next_t:
            self.capture()
            self._next_t = sim_time_s + self.period_s

    def capture(self) -> None:
        """Render one frame now (also called by the backend hook)."""
        frame = np.asarray(self._backend.render_rgb(self.width, self.height, "cell"))
        self.frames.append(frame[:, :, :3].astype(np.uint8, copy=False))
        if len(self.frames) > self.max_frames:
            # Keep the coverage uniform: drop every other frame, halve the rate.
            self.frames = self.frames[::2]
            self.period_s *= 2.0

    def finish(self, stage: Stage | None = None) -> dict[str, str | int]:
        """Render the last frame and the final assembly and write both files: into
        ``stage`` (published with the command's other outputs), else atomically together.

        Returns:
            ``{"record": gif path, "record_final": png path, "frames": count}``.
        """
        if self._backend is None:
            raise ConfigError("recorder: finish() called before attach()")
        self.capture()
        if len(self.frames) > self.max_frames:
            self.frames = self.frames[-self.max_frames :]
        self._backend.remove_step_listener(self._on_step)
        from PIL import Image

        images = [Image.fromarray(f) for f in self.frames]
        # One palette for the whole GIF keeps it small and avoids colour flicker.
        palette = images[len(images) // 2].quantize(colors=128, method=Image.Quantize.MEDIANCUT)
        frames = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
        duration_ms = max(20, int(round(1000 * self.period_s / self.speedup)))
        durations = [duration_ms] * len(frames)
        durations[-1] = 2000  # hold the finished module on screen
        own = stage is None
        stage = Stage() if stage is None else stage
        stage.write(
            self.path,
            lambda fh: frames[0].save(
                fh,
                format="GIF",
                save_all=True,
                append_images=frames[1:],
                duration=durations,
                loop=0,
                optimize=True,
            ),
        )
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
            "frames": len(frames),
        }
