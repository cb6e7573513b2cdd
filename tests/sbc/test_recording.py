"""Recordings worth watching: size, frame rate, camera (named or explicit), the overlay,
GIF, WebP and MP4, and the demo's film large enough that every part spans 20 px."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from PIL import Image

from control_models import build_control_model, save_control_model
from control_models.baseline import GreedyStrategy
from interfaces.recording import camera_of, draw_overlay, parse_size
from sbc.cli import main
from sbc.kernel.product import default_product


@pytest.fixture(scope="module")
def cm_file(tmp_path_factory):
    product = default_product()
    path = tmp_path_factory.mktemp("cm") / "greedy.json"
    strategy = GreedyStrategy(product, 3).action_for
    save_control_model(build_control_model(product, 3, strategy, seed=0), path)
    return path


def _run(capsys, cm_file, *argv: str) -> dict:
    code = main(["--json", "run", str(cm_file), "--interface", "pybullet", "--seed", "1", *argv])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code in (0, 3), out
    return out


def _band_has_text(frame: np.ndarray) -> bool:
    """The overlay: a dark band across the top with white letters in it."""
    h = frame.shape[0]
    band = frame[: max(18, int(round(h * 0.06)))].astype(int)
    dark = (band.max(axis=2) < 120).mean()
    white = (band.min(axis=2) > 200).sum()
    return bool(dark > 0.6 and white > 50)


@pytest.mark.slow  # a long run (> 2.5 s): CI runs it, the quick run skips it
def test_mp4_at_960x720_from_the_station_camera_shows_the_overlay(capsys, cm_file, tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    film = tmp_path / "run.mp4"
    out = _run(
        capsys, cm_file, "--max-cycles", "3", "--record", str(film), "--size", "960x720",
        "--camera", "station", "--fps", "5",
    )  # fmt: skip
    assert out["record"] == str(film) and out["frames"] >= 2
    reader = imageio.get_reader(str(film))
    try:
        frames = [np.asarray(f) for f in reader]
        assert reader.get_meta_data()["fps"] == pytest.approx(5.0)
    finally:
        reader.close()
    # Every frame recorded, plus two seconds holding the last one: the count printed is
    # the file's.
    assert len(frames) == out["frames"]
    # the final picture is named after the film: a GIF's run_final.png beside it stays
    assert out["record_final"] == str(tmp_path / "run_mp4_final.png")
    assert (tmp_path / "run_mp4_final.png").is_file() and not (tmp_path / "run_final.png").exists()
    assert frames[0].shape == (720, 960, 3)
    assert all(_band_has_text(f) for f in frames[:: max(1, len(frames) // 5)])
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files


@pytest.mark.slow  # a long run (> 1.5 s): CI runs it, the quick run skips it
def test_webp_with_an_explicit_camera_and_no_overlay(capsys, cm_file, tmp_path):
    film = tmp_path / "run.webp"
    out = _run(
        capsys, cm_file, "--max-cycles", "2", "--record", str(film), "--size", "320x240",
        "--camera-eye", "1.2,-0.6,0.9", "--camera-target", "0.3,0.1,0.05", "--no-overlay",
    )  # fmt: skip
    with Image.open(film) as im:
        assert im.format == "WEBP" and im.size == (320, 240)
        # Frames equal to the one before merge (a robot that waits).
        assert 2 <= im.n_frames <= out["frames"]
        first = np.asarray(im.convert("RGB"))
    assert not _band_has_text(first)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--record", "x.gif", "--size", "10x10"], "--size: expected WIDTHxHEIGHT"),
        (["--record", "x.gif", "--size", "big"], "--size"),
        (["--record", "x.mp4", "--size", "321x240"], "even width and height"),
        (["--record", "x.gif", "--camera", "moon"], "--camera: expected one of cell, station"),
        (["--record", "x.gif", "--camera-eye", "1,2,3"], "give both"),
        (["--record", "x.gif", "--camera-eye", "1,2", "--camera-target", "0,0,0"], "X,Y,Z"),
        (["--record", "x.gif", "--fps", "90"], "--fps: expected 0.5..50"),
        (["--record", "x.gif", "--record-speed", "0"], "--record-speed"),
        (["--record", "x.avi"], "expected a .gif, .webp or .mp4 path"),
        (["--size", "640x480"], "--size: only with --record"),
    ],
)
def test_bad_recording_flags_are_one_line_before_anything_runs(
    capsys, cm_file, tmp_path, monkeypatch, argv, needle
):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(cm_file), "--interface", "pybullet", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not list(tmp_path.iterdir())


def test_overlay_and_flag_parsers():
    frame = np.full((240, 320, 3), 200, dtype=np.uint8)
    shown = draw_overlay(frame, "cycle 3  |  Pick&Place TL 2 (part 5)  |  pick part 5 from TL 2")
    assert shown.shape == frame.shape and _band_has_text(shown)
    assert (shown[120:] == frame[120:]).all()  # only the band changes
    assert draw_overlay(frame, "") is frame
    assert parse_size("960x720") == (960, 720)
    assert camera_of(None, None, None) == "cell"
    assert camera_of(None, "1,0,1", "0,0,0").eye_m == (1.0, 0.0, 1.0)


def test_the_demo_film_shows_every_part_at_20_px_or_more(tmp_path):
    """The README's GIF: the demo's camera and size on the demo's layout (written by
    'sbc layout init'): every part, on every TL and at its mount pose, spans at least
    20 px in both directions of the picture."""
    from interfaces import create_interface
    from process_models import ProcessModel
    from sbc.cli.demo import DEMO_CAMERA, DEMO_SIZE

    layout = tmp_path / "layout.toml"
    assert main(["layout", "init", "--tls", "3", "--out", str(layout)]) == 0
    product = default_product()
    pm = ProcessModel.create(product, 3, layout_path=layout)
    cell = pm.cell_spec()
    width, height = parse_size(DEMO_SIZE)
    iface = create_interface(
        "pybullet", product=product, cell=cell, robot=pm.robot_spec(), motion=pm.motion_model()
    )
    with iface:
        iface.reset(1)
        eye, target, fov = (np.asarray(v) for v in iface.camera(DEMO_CAMERA, width / height))
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    focal = (height / 2) / np.tan(np.deg2rad(float(fov)) / 2)
    smallest = np.inf
    for part in range(1, product.n_parts + 1):
        size = np.asarray(cell.part_sizes_m[part - 1])
        places = [cell.tl_part_center_m(k, part) for k in range(1, 4)]
        for centre in [*places, cell.mount_centers_m[part - 1]]:
            corners = np.array(
                [
                    np.asarray(centre) + size / 2 * np.array(s)
                    for s in itertools.product((-1, 1), repeat=3)
                ]
            )
            rel = corners - eye
            z = rel @ fwd
            px = np.stack(
                [width / 2 + focal * (rel @ right) / z, height / 2 - focal * (rel @ up) / z], 1
            )
            assert (px >= 0).all() and (px[:, 0] <= width).all() and (px[:, 1] <= height).all()
            smallest = min(smallest, float(np.ptp(px, axis=0).min()))
    assert smallest >= 20.0, smallest
