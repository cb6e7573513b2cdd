"""The viewer without a browser: the picture it keeps, the player's pacing, the plan
timeline behind its panel, its flags, and viser kept off every other command's path."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from interfaces.plans import describe_action, describe_task, task_at, timeline
from interfaces.viewer.picture import CellPicture
from interfaces.viewer.player import Player, check_speed
from sbc.kernel.contracts import CellObservation, GripperCommand, MotionPlan, SampledSegment
from sbc.kernel.errors import ConfigError
from sbc.kernel.tasks import pick_place_tasks
from tests.cli_output import error_lines


@pytest.fixture(scope="module")
def plan(pm):
    """A Pick&Place of part 1 from TL 2 in an empty cell."""
    state = (0,) * 8 + (0, 1, 0)
    pm.state_vector(CellObservation((0, 1, 0), ()))
    return pm.plan_action(2, state, pm.robot_spec().home_rad)


def test_timeline_labels_every_step_with_its_task(plan):
    steps = timeline(plan)
    kinds = [plan.tasks[s.task_index].kind for s in steps]
    assert kinds[0] == "move" and kinds[-1] == "place"
    # Labels never go back, and each gripper command belongs to its pick or place.
    assert [s.task_index for s in steps] == sorted(s.task_index for s in steps)
    grips = [s for s in steps if isinstance(s.step, GripperCommand)]
    assert [plan.tasks[g.task_index].kind for g in grips] == ["pick", "place"]
    assert task_at(steps, 0.0) == 0
    assert task_at(steps, grips[0].start_s) == 1
    assert task_at(steps, plan.duration_s + 1) == 3
    assert describe_task(plan.tasks[1]) == "pick part 1 from TL 2"
    assert describe_action(2, (0,) * 8 + (0, 1, 0), 8) == "Pick&Place TL 2 (part 1)"
    assert describe_action(0, (), 8) == "None (wait)" and describe_action(-1, (), 8) == "stop"


def test_timeline_of_a_plan_without_steps():
    plan = MotionPlan.of(pick_place_tasks(1, 3)[0])
    assert timeline(plan) == () and task_at((), 1.0) == -1


def test_picture_follows_a_pick_and_place(pm, plan, cell, panda):
    pic = CellPicture(cell, panda, 8, pm.motion_model())
    pic.observe(CellObservation((0, 1, 0), ()))
    assert [(s.key, s.part) for s in pic.parts()] == [("tl2", 1)]
    for ts in timeline(plan):
        if isinstance(ts.step, GripperCommand):
            pic.grip(ts.step.close, ts.step.part)
            if ts.step.close:
                assert pic.held == 1 and pic.belt == (0, 0, 0)
                held = next(s for s in pic.parts() if s.key == "held")
                # In the fingers: the part's centre right under the TCP.
                assert np.linalg.norm(held.pose[:2, 3] - pic.tcp()[:2, 3]) < 1e-6
        else:
            pic.set_joints(ts.step.sample(ts.step.duration_s)[0])
    assert pic.held == 0 and pic.mounted == (1,) and not pic.loose
    assert [(s.key, s.part) for s in pic.parts()] == [("mount1", 1)]
    # A measured observation wins over what the picture assumed.
    pic.observe(CellObservation((2, 0, 0), ()))
    assert [(s.key, s.part) for s in pic.parts()] == [("tl1", 2)]


def test_picture_releases_away_from_the_station_as_loose(pm, cell, panda):
    pic = CellPicture(cell, panda, 8, pm.motion_model())
    pic.observe(CellObservation((0, 0, 0), (), held_part=3))
    assert pic.closed and pic.gripper_positions() == (pytest.approx(0.015),) * 2
    pic.grip(False)
    assert pic.held == 0 and [s.key for s in pic.parts()] == ["loose0"]
    assert pic.gripper_positions() == (0.04, 0.04)


def _segment(duration: float) -> SampledSegment:
    t = np.array([0.0, duration])
    q = np.zeros((2, 7))
    q[1, 0] = 0.5
    return SampledSegment(tuple(f"j{i}" for i in range(7)), t, q, np.zeros((2, 7)))


class _Robot:
    home_rad = (0.0,) * 7
    gripper_joint_names = ()

    @staticmethod
    def tcp_pose(q):
        return np.eye(4)


def test_player_paces_segments_and_reports_its_lag(cell):
    drawn: list[float] = []
    pic = CellPicture(cell, _Robot(), 8, _Robot())  # type: ignore[arg-type]
    player = Player(pic, lambda p, panel: drawn.append(float(p.q[0])), speed=10.0)
    try:
        player.segment(_segment(2.0), 0.0)  # 0.2 s of wall time at 10x
        player.set_panel(cycle=3)
        assert 0.0 < player.lag_s() <= 0.2 + 1e-9
        assert player.wait(0.0, timeout_s=10.0)
        assert player.idle() and player.panel == {"cycle": 3, "sim_time_s": 2.0}
        # Frames in between, ending at the segment's end.
        assert len(drawn) >= 3 and drawn[-1] == pytest.approx(0.5)
        player.speed = 0.0  # no animation: a segment jumps to its end
        drawn.clear()
        player.segment(_segment(50.0), 0.0)
        assert player.wait(0.0, timeout_s=5.0) and len(drawn) <= 2
    finally:
        player.close()


def test_player_reports_a_drawing_error_to_the_producer(cell):
    def broken(p, panel):
        raise RuntimeError("no scene")

    player = Player(CellPicture(cell, _Robot(), 8, _Robot()), broken)  # type: ignore[arg-type]
    try:
        player.set_panel(cycle=1)
        deadline = time.monotonic() + 5
        with pytest.raises(RuntimeError, match="no scene"):
            while time.monotonic() < deadline:
                player.wait(0.0, timeout_s=0.1)
    finally:
        player.close()


@pytest.mark.parametrize("value", [-1, 101, float("nan"), "2", True])
def test_bad_speed_is_refused(value):
    with pytest.raises(ConfigError, match="--view-speed"):
        check_speed(value)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--view-port", "9000"], "--view-port: only with --view"),
        (["--view", "--view-port", "70000"], "--view-port: expected a port"),
        (["--view", "--view-speed", "-2"], "--view-speed"),
        (["--view", "--view-host", ""], "--view-host"),
    ],
)
def test_view_flags_are_checked_first(capsys, tmp_path, argv, needle):
    from sbc.cli import main

    code = main(["run", str(tmp_path / "missing.json"), *argv])
    assert code == 2
    err = capsys.readouterr().err
    assert needle in err and len(error_lines(err)) == 1


def test_viser_stays_off_the_other_commands():
    # A fresh interpreter: build the whole parser and run a command, no viser imported.
    code = (
        "import sys; from sbc.cli import main; main(['states', '--tls', '1']); "
        "import sbc.cli.run, sbc.cli.serve, sbc.cli.view; "
        "assert 'viser' not in sys.modules, 'viser imported'"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "states: 144" in out.stdout


@pytest.mark.slow  # a real OPC UA server on loopback
def test_a_served_backend_shows_what_its_client_commands(pm):
    """``sbc serve --view``: the served kinematic cell, wrapped, follows an OPC UA run."""
    pytest.importorskip("asyncua")
    pytest.importorskip("viser")
    from control_models.baseline import GreedyStrategy
    from interfaces import create_interface
    from interfaces.opcua.server import ServerThread
    from interfaces.viewer.observer import ViewedInterface
    from interfaces.viewer.scene import CellScene
    from sbc.kernel.runtime import run
    from tests.browser import free_port

    scene = CellScene(pm.cell_spec(), pm.robot_spec(), 8, pm.motion_model(), port=free_port())
    wrapped: list[ViewedInterface] = []

    def wrap(backend):
        wrapped.append(ViewedInterface(backend, scene, 8, speed=0.0, state_of=pm.state_vector))
        return wrapped[-1]

    server = ServerThread(
        "kinematic", product=pm.product, cell=pm.cell_spec(), robot=pm.robot_spec(), motion=pm.motion_model(), seed=0,
        endpoint="opc.tcp://127.0.0.1:0", credentials=None, wrap_backend=wrap,
    )  # fmt: skip
    try:
        endpoint = server.start()
        client = create_interface(
            "opcua", product=pm.product, cell=pm.cell_spec(), robot=pm.robot_spec(), motion=pm.motion_model(),
            endpoint=endpoint,
        )  # fmt: skip
        with client:
            result = run(GreedyStrategy(pm.product, 3), pm, client, seed=2)
        assert result.assembled
        view = wrapped[0]
        assert view.player.wait(0.0, timeout_s=10.0)
        assert view.picture.mounted == tuple(range(1, 9)) and view.picture.held == 0
        assert view.player.panel["cycle"] == result.cycles
        assert view.player.panel["state"][:8] == tuple(range(1, 9))
    finally:
        server.stop()
        scene.close()
