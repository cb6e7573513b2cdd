"""A real headless browser for the viewer's tests: Debian's Chromium driven by Playwright.

Playwright's own browser download does not work everywhere (a closed network), so the
tests use the system Chromium (``apt-get install -y chromium``; ``.ci/run`` installs it)
and skip only when there is none, or Playwright is missing.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

#: Chromium flags for a headless run on a machine without a display, a GPU or a network
#: (without the background-networking ones Chromium's own connections are refused).
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
VIEWPORT = (800, 560)  # small: the software renderer draws every frame on the CPU
#: viser's notices ("software WebGL rendering detected") are hidden before a screenshot
#: is measured: their grey text is no robot.
NO_NOTICES = ".mantine-Notifications-root { display: none !important; }"
#: viser fades its canvas in once the scene has arrived: drawn when it is opaque.
SCENE_SHOWN = (
    "() => Array.from(document.querySelectorAll('canvas'))"
    ".some(c => c.width > 0 && c.style.opacity === '1')"
)


def chromium() -> str:
    """The system Chromium, or skip the test."""
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None and Path("/usr/bin/chromium").exists():
        path = "/usr/bin/chromium"
    if path is None:
        pytest.skip("no Chromium installed (apt-get install -y chromium)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        pytest.skip("playwright is not installed (the 'test' extra brings it)")
    return path


def free_port() -> int:
    """A TCP port free on the loopback interface now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Command:
    """An ``sbc`` command in a subprocess whose standard error is collected as it comes."""

    def __init__(self, *argv: str, cwd: Path | None = None) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sbc.cli", *argv],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=cwd,
            env=env,
        )
        self.err: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.err.append(line)

    def wait_for(self, text: str, timeout_s: float = 60.0) -> str:
        """The first stderr line containing ``text`` (fails if the process ends first)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.err):
                if text in line:
                    return line
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"no {text!r} on stderr: {''.join(self.err)}")

    def interrupt(self, timeout_s: float = 30.0) -> tuple[int, str]:
        """Ctrl-C; returns the exit code and standard output."""
        self.proc.send_signal(signal.SIGINT)
        out, _ = self.proc.communicate(timeout=timeout_s)
        self._reader.join(timeout=5)
        return self.proc.returncode, out

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)


def project(points: np.ndarray, eye: np.ndarray, target: np.ndarray, fov_rad: float) -> np.ndarray:
    """Pixel coordinates (x right, y down) of world ``points`` in a pinhole camera at
    ``eye`` looking at ``target`` with z up, vertical field of view ``fov_rad``, in a
    :data:`VIEWPORT` image (three.js' perspective camera)."""
    w, h = VIEWPORT
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = np.asarray(points, dtype=float) - eye
    x, y, z = rel @ right, rel @ up, rel @ forward
    f = (h / 2) / np.tan(fov_rad / 2)
    return np.stack([w / 2 + f * x / z, h / 2 - f * y / z], axis=1)


def grey_pixels(rgb: np.ndarray) -> np.ndarray:
    """Mask of the robot's colours: the Panda's white and grey shells under the viewer's
    light (not the white background, not the brown table, the black belt or the blue
    station)."""
    c = rgb.astype(int)
    spread = c.max(axis=2) - c.min(axis=2)
    mean = c.mean(axis=2)
    return (spread <= 14) & (mean >= 90) & (mean <= 246)


def robot_box(
    eye: np.ndarray, target: np.ndarray, fov_rad: float, base: np.ndarray
) -> tuple[int, int, int, int]:
    """Screen box (x0, y0, x1, y1) of a cylinder of 0.25 m radius and 0.9 m height on the
    robot base: where the robot is drawn, whatever its joints."""
    angles = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    ring = np.stack([0.25 * np.cos(angles), 0.25 * np.sin(angles), np.zeros_like(angles)], 1)
    pts = np.concatenate([base + ring, base + ring + [0, 0, 0.9]])
    px = project(pts, eye, target, fov_rad)
    w, h = VIEWPORT
    x0, y0 = np.clip(px.min(axis=0), 0, [w, h]).astype(int)
    x1, y1 = np.clip(px.max(axis=0), 0, [w, h]).astype(int)
    return int(x0), int(y0), int(x1), int(y1)


def screenshot_when(url: str, out: Path, ready, timeout_s: float = 90.0) -> np.ndarray:
    """Open ``url`` in headless Chromium, wait for the scene, and screenshot it until
    ``ready(rgb)`` holds; returns the last screenshot (also saved to ``out``)."""
    from PIL import Image
    from playwright.sync_api import sync_playwright

    path = chromium()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=path, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": VIEWPORT[0], "height": VIEWPORT[1]})
            page.goto(url)
            page.add_style_tag(content=NO_NOTICES)
            page.wait_for_function(SCENE_SHOWN, timeout=timeout_s * 1000, polling=250)
            deadline = time.monotonic() + timeout_s
            rgb = None
            while time.monotonic() < deadline:
                page.screenshot(path=str(out))
                rgb = np.asarray(Image.open(out).convert("RGB"))
                if ready(rgb):
                    break
                time.sleep(0.5)
        finally:
            browser.close()
    assert rgb is not None
    return rgb
