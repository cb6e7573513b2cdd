"""The runtime loop and ``sbc run``: observe -> state -> action -> guard/plan -> execute ->
belt, with the kinematic backend (fast) and one short PyBullet recording."""

from __future__ import annotations

import json
import logging

import pytest
from PIL import Image

from control_models.baseline import GreedyStrategy as Greedy
from interfaces.kinematic import KinematicInterface
from process_models import ProcessModel
from sbc.cli import main
from sbc.kernel import runtime
from sbc.kernel.errors import (
    ConfigError,
    ConnectionLostError,
    ControlModelError,
    ForbiddenTaskError,
    InterfaceError,
    TrajectoryError,
)
from sbc.kernel.mdp import is_target
from sbc.kernel.product import default_product
from sbc.kernel.runtime import STOP_ACTION
from sbc.kernel.tasks import Move, Pick, Place, Stop, Wait
from tests.cli_output import error_lines


class Spy(KinematicInterface):
    """Kinematic backend that counts what reaches it and can fail on demand; its cell is
    up (reset with ``seed``) as soon as it is connected."""

    def __init__(self, *, seed=0, fail_on_advance=None, error=RuntimeError, **kw):
        super().__init__(**kw)
        self.seed = seed
        self.executed = 0
        self.advances = 0
        self.fail_on_advance = fail_on_advance
        self.error = error

    def connect(self):
        super().connect()
        self.reset(self.seed)

    def execute(self, plan):
        self.executed += 1
        super().execute(plan)

    def advance_belt(self):
        self.advances += 1
        if self.advances == self.fail_on_advance:
            raise self.error("belt motor stalled")
        super().advance_belt()


@pytest.fixture(scope="module")
def product():
    return default_product()


@pytest.fixture(scope="module")
def pm(product):
    return ProcessModel.create(product, 3, robot="panda")


def _spy(pm, seed=0, **kw):
    return Spy(
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
        seed=seed,
        **kw,
    )


def run(cm, pm, iface, **kw):
    """The runtime loop, seeded like the spy's cell."""
    return runtime.run(cm, pm, iface, seed=iface.seed, **kw)


def test_run_assembles_and_logs_every_task(pm, product, caplog):
    iface = _spy(pm, seed=3)
    with caplog.at_level(logging.INFO, logger="sbc.kernel.runtime"), iface:
        result = run(Greedy(product, 3), pm, iface)
        final = iface.observe()
        clock = iface.sim_time_s
    n = product.n_parts
    assert result.assembled and final.mounted_parts == tuple(range(1, n + 1))
    assert is_target(product, result.final_state)
    # One plan per cycle; the last cycle only stops (no belt advance after it).
    assert iface.executed == result.cycles and iface.advances == result.cycles - 1
    cycles = [r.cycle for r in result.log]
    assert cycles == sorted(cycles) and cycles[0] == 1 and cycles[-1] == result.cycles
    assert result.log[-1].task == Stop() and result.log[-1].action == STOP_ACTION
    picks = 0
    for cycle in range(1, result.cycles):
        recs = [r for r in result.log if r.cycle == cycle]
        state, action = recs[0].state, recs[0].action
        assert not is_target(product, state) and all(r.state == state for r in recs)
        if action == 0:
            assert [r.task for r in recs] == [Wait(1)]
        else:
            part = state[n + action - 1]
            assert [r.task for r in recs] == [
                Move(f"tl:{action}"),
                Pick(action, part),
                Move(f"station:{part}"),
                Place(part),
            ]
            picks += 1
    assert picks == n  # each part picked exactly once
    assert result.sim_seconds == pytest.approx(clock) and result.sim_seconds > 0
    assert result.realtime_factor == pytest.approx(result.sim_seconds / result.wall_seconds)
    assert sum("cycle 1: state" in m for m in caplog.messages) >= 1
    assert set(result.summary()) == {
        "assembled",
        "cycles",
        "sim_seconds",
        "wall_seconds",
        "realtime_factor",
    }


def test_forbidden_task_is_refused_before_anything_is_sent(pm, product):
    iface = _spy(pm, seed=0)
    with iface:
        belt = iface.observe().tl_parts
        with pytest.raises(ForbiddenTaskError, match=r"^cycle 1: state .* action \d refused"):
            run(_RefuseAt(product, 3, 1), pm, iface)
        # Nothing reached the cell: no plan executed, belt and station untouched.
        assert iface.executed == 0 and iface.advances == 0
        assert iface.observe().tl_parts == belt and iface.observe().mounted_parts == ()


def test_forbidden_task_later_names_its_cycle(pm, product):
    iface = _spy(pm, seed=0)
    with iface, pytest.raises(ForbiddenTaskError, match=r"^cycle 4: "):
        run(_RefuseAt(product, 3, 4), pm, iface)
    assert iface.executed == 3


class _RefuseAt(Greedy):
    def __init__(self, product, tls, cycle):
        super().__init__(product, tls)
        self.cycle = cycle
        self.calls = 0

    def action_for(self, state):
        self.calls += 1
        if self.calls < self.cycle:
            return super().action_for(state)
        n = self.product.n_parts
        mask = sum(1 << (p - 1) for p in state[:n] if p)
        for k in range(1, self.tls + 1):
            if not self.product.can_mount(state[n + k - 1], mask):
                return k  # empty TL, mounted part or precedence violation
        return self.tls + 1  # no such TL: forbidden as well


@pytest.mark.parametrize(
    ("error", "expected"),
    [(RuntimeError, InterfaceError), (ConnectionLostError, ConnectionLostError)],
)
def test_interface_failure_stops_with_the_cycle(pm, product, error, expected):
    iface = _spy(pm, seed=1, fail_on_advance=3, error=error)
    with iface, pytest.raises(expected, match=r"^cycle 3: advance_belt: .*belt motor stalled"):
        run(Greedy(product, 3), pm, iface)
    assert iface.executed == 3


def test_planning_failure_names_the_cycle(pm, product):
    class FailingPM:
        def __getattr__(self, name):
            return getattr(pm, name)

        def plan_action(self, action, state, joint_state):
            raise TrajectoryError("ruckig rejected the input")

    iface = _spy(pm)
    with iface, pytest.raises(TrajectoryError, match="^cycle 1: ruckig rejected"):
        run(Greedy(product, 3), FailingPM(), iface)
    assert iface.executed == 0


def test_unknown_state_and_bad_max_cycles(pm, product):
    class Empty(Greedy):
        def action_for(self, state):
            raise ControlModelError(f"state {list(state)} is not in the strategy table")

    iface = _spy(pm)
    with iface:
        with pytest.raises(ControlModelError, match="^cycle 1: state"):
            run(Empty(product, 3), pm, iface)
        for bad in (0, -3, 2.5):
            with pytest.raises(ConfigError, match="max_cycles"):
                run(Greedy(product, 3), pm, iface, max_cycles=bad)


def test_max_cycles_ends_unassembled(pm, product):
    class Idle(Greedy):
        def action_for(self, state):
            return 0

    iface = _spy(pm)
    with iface:
        result = run(Idle(product, 3), pm, iface, max_cycles=5)
    assert not result.assembled and result.cycles == 5
    assert [r.task for r in result.log] == [Wait(1)] * 5


def test_failed_grasp_is_seen_as_a_deviation_and_recovered(pm, product, caplog):
    class Butterfingers(Spy):
        """Drops the first part it grasps (opens before carrying it)."""

        dropped_once = False

        def close_gripper(self, part):
            super().close_gripper(part)
            if self._held and not self.dropped_once:
                self.dropped_once = True
                self._held = 0  # the part slips out: it is gone

    iface = Butterfingers(
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
        seed=3,
    )
    with caplog.at_level(logging.WARNING, logger="sbc.kernel.runtime"), iface:
        result = run(Greedy(product, 3), pm, iface)
    assert result.assembled  # part 1 comes again on the belt and is picked then
    assert len(result.deviations) == 1
    assert any("expected" in m for m in caplog.messages)


@pytest.mark.slow  # a long run (> 2.5 s): CI runs it, the quick run skips it
def test_same_seed_same_log(pm, product):
    logs = []
    for _ in range(2):
        with _spy(pm, seed=9) as iface:
            logs.append([r.key() for r in run(Greedy(product, 3), pm, iface).log])
    assert logs[0] == logs[1]
    with _spy(pm, seed=10) as iface:
        assert [r.key() for r in run(Greedy(product, 3), pm, iface).log] != logs[0]


# -- CLI ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cm_file(tmp_path_factory, product):
    from control_models import build_control_model, save_control_model

    path = tmp_path_factory.mktemp("cm") / "greedy.json"
    save_control_model(build_control_model(product, 3, Greedy(product, 3).action_for, seed=0), path)
    return path


@pytest.mark.slow  # a long run (> 2.5 s): CI runs it, the quick run skips it
def test_cli_run_kinematic(cm_file, capsys, tmp_path):
    log = tmp_path / "tasks.jsonl"
    assert (
        main(
            [
                "--json",
                "run",
                str(cm_file),
                "--interface",
                "kinematic",
                "--seed",
                "4",
                "--log",
                str(log),
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["assembled"] is True and out["cycles"] > 8 and out["sim_seconds"] > 0
    assert {"wall_seconds", "realtime_factor"} <= set(out)
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    assert lines[-1]["task"] == {"task": "stop"} and lines[0]["cycle"] == 1
    assert out["deviations"] == 0 and out["max_mount_error_mm"] < 1e-6


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--interface", "nope"], "unknown interface 'nope'"),
        (["--interface", "kinematic", "--max-cycles", "0"], "--max-cycles"),
        (["--interface", "kinematic", "--seed", "-1"], "--seed"),
        (["--interface", "kinematic", "--record", "x.gif"], "cannot render"),
        (["--interface", "kinematic", "--gui"], "--gui"),
        (["--interface", "kinematic", "--robot", "r2d2"], "r2d2"),
        (["--interface", "pybullet", "--record", "x.png"], ".gif"),
    ],
)
def test_cli_run_bad_input_is_one_line(cm_file, capsys, tmp_path, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(cm_file), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(error_lines(err)) == 1 and message in err
    assert error_lines(err)[0].startswith("sbc run: error:")


def test_cli_run_missing_file(capsys, tmp_path):
    assert main(["run", str(tmp_path / "missing.json"), "--interface", "kinematic"]) == 2
    assert "missing.json" in capsys.readouterr().err


def test_cli_record_writes_small_gif_and_png(cm_file, capsys, tmp_path):
    gif = tmp_path / "run.gif"
    argv = [
        "--json",
        "run",
        str(cm_file),
        "--interface",
        "pybullet",
        "--seed",
        "1",
        "--max-cycles",
        "2",
        "--record",
        str(gif),
    ]
    assert main(argv) == 3  # two cycles: not assembled, a distinct exit code
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["record"] == str(gif) and 2 <= out["frames"] <= 150
    with Image.open(gif) as im:
        assert im.size == (640, 480) and 2 <= im.n_frames <= 150
    with Image.open(tmp_path / "run_final.png") as im:
        assert im.size == (960, 360)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files left


@pytest.mark.slow  # a long run (> 2.5 s): CI runs it, the quick run skips it
def test_observers_see_every_cycle_in_order(pm, product):
    from sbc.kernel.contracts import RunObserver

    class Watcher(RunObserver):
        def __init__(self):
            self.events = []

        def run_started(self, interface, seed):
            self.events.append(("start", seed))

        def cell_observed(self, cycle, obs, state, joints, sim_time_s):
            self.events.append(("observed", cycle, state, sim_time_s))

        def plan_started(self, cycle, state, action, plan, sim_time_s):
            self.events.append(("plan", cycle, action, len(plan.tasks), sim_time_s))

        def run_ended(self, assembled, cycles, sim_time_s):
            self.events.append(("end", assembled, cycles))

    watcher = Watcher()
    with _spy(pm, seed=5) as iface:
        result = runtime.run(Greedy(product, 3), pm, iface, seed=5, observers=[watcher])
    ev = watcher.events
    assert ev[0] == ("start", 5) and ev[-1] == ("end", True, result.cycles)
    body = ev[1:-1]
    assert [e[0] for e in body] == ["observed", "plan"] * result.cycles
    assert [e[1] for e in body[::2]] == list(range(1, result.cycles + 1))
    assert body[-1][2] == STOP_ACTION  # the last plan is the stop
    times = [e[-1] for e in body]
    assert times == sorted(times)  # the clock never runs backwards
    first = {}
    for r in result.log:
        first.setdefault(r.cycle, r.state)
    logged = [first[c] for c in range(1, result.cycles + 1)]
    assert [e[2] for e in body[::2]] == logged
