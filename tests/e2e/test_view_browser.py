"""The 3D view in a real browser: ``sbc view`` and ``sbc run --view`` serve a scene that
headless Chromium draws with the robot in it.

Each test starts the command on a free loopback port, opens the page, waits until the
robot's screen region (projected with the viewer's own initial camera) holds enough of
the robot's colours, checks the picture is not blank, then stops the command with
Ctrl-C and reads its results. ``SBC_VIEWER_SCREENSHOT=path.png`` keeps the ``sbc run``
screenshot (the README's picture is made so).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from control_models import build_control_model, save_control_model
from control_models.baseline import GreedyStrategy
from sbc.kernel.product import default_product
from tests.browser import Command, chromium, free_port, grey_pixels, robot_box, screenshot_when

pytest.importorskip("viser")
pytestmark = (
    pytest.mark.slow
)  # a real browser and subprocesses: CI runs it, `-m 'not slow'` skips it

ROOT = Path(__file__).resolve().parents[2]
#: Robot-coloured pixels the robot's region must show (the Panda at home covers about
#: 15,000 of the 800 x 560 screenshot; the scene without it none).
MIN_ROBOT_PIXELS = 2000


def _camera():
    from interfaces.viewer.scene import CAMERA_FOV_RAD, camera_view
    from process_models import ProcessModel
    from sbc.kernel.product import default_product

    pm = ProcessModel.create(default_product(), 3)
    eye, target = camera_view(pm.cell_spec(), pm.robot_spec())
    base = np.asarray(pm.robot_spec().base_pose)[:3, 3]
    return eye, target, CAMERA_FOV_RAD, base


def _robot_shown(rgb: np.ndarray) -> int:
    eye, target, fov, base = _camera()
    x0, y0, x1, y1 = robot_box(eye, target, fov, base)
    return int(grey_pixels(rgb[y0:y1, x0:x1]).sum())


def _check_picture(rgb: np.ndarray) -> None:
    # Not blank: many colours, and the robot where the camera puts it.
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 200
    assert rgb.std() > 20
    assert _robot_shown(rgb) >= MIN_ROBOT_PIXELS


def test_sbc_view_shows_the_layout_and_the_robot(tmp_path):
    chromium()
    port = free_port()
    cmd = Command("view", "--view-port", str(port))
    try:
        line = cmd.wait_for("3D view on")
        assert f"http://127.0.0.1:{port}" in line
        cmd.wait_for("the view stays")
        rgb = screenshot_when(
            f"http://127.0.0.1:{port}",
            tmp_path / "view.png",
            lambda im: _robot_shown(im) >= MIN_ROBOT_PIXELS,
        )
        _check_picture(rgb)
        code, out = cmd.interrupt()
    finally:
        cmd.kill()
    assert code == 0, "".join(cmd.err)
    assert "taught_points: 76" in out and "ok: true" in out


def test_sbc_run_view_follows_a_kinematic_run(tmp_path):
    chromium()
    # The greedy rule's control model (the view is the subject, not the learning).
    product = default_product()
    cm = tmp_path / "cm.json"
    strategy = GreedyStrategy(product, 3).action_for
    save_control_model(build_control_model(product, 3, strategy, seed=0), cm)
    port = free_port()
    cmd = Command(
        "run", str(cm), "--interface", "kinematic", "--seed", "4", "--view",
        "--view-port", str(port), "--view-speed", "60",
    )  # fmt: skip
    try:
        cmd.wait_for("waiting for a browser")
        seen: list[int] = []

        def finished(im: np.ndarray) -> bool:
            # The run starts when the page connects; wait until it is over.
            seen.append(_robot_shown(im))
            return any("run over" in line for line in cmd.err) and seen[-1] >= MIN_ROBOT_PIXELS

        rgb = screenshot_when(f"http://127.0.0.1:{port}", tmp_path / "run.png", finished)
        _check_picture(rgb)
        assert any("run over (assembled" in line for line in cmd.err), "".join(cmd.err)
        keep = os.environ.get("SBC_VIEWER_SCREENSHOT")
        if keep:
            shutil.copy(tmp_path / "run.png", keep)
        code, out = cmd.interrupt()
    finally:
        cmd.kill()
    assert code == 0, "".join(cmd.err)
    assert "assembled: true" in out
    assert "collisions: 0" in out
