"""The hardened virtual controller, against real ``sbc serve`` processes on the loopback.

One class of fault per section (the issue's numbering): bounded and abortable motions
and a server that always stops (1), joint limits and targets not reached (2), the
control lease (3), malformed method calls (4). Every refusal is asserted by its status
code and by a one-line message naming the field or value, and the server's log by one
line per refusal and no traceback. Options checked before anything starts (5) and
certificates (6) are in ``test_opcua_cli.py`` and ``test_opcua_trust.py``.

Servers: ``stuck`` serves the kinematic cell (as the test backend ``test-stuck``, whose
belt can be made to hang), ``pyb`` the PyBullet cell; both are started at once when the
module starts (they take seconds to import) and shared.
"""

from __future__ import annotations

import contextlib
import re
import secrets
import signal
import threading
import time

import numpy as np
import pytest

pytest.importorskip("asyncua")

from asyncua import ua  # noqa: E402

from control_models.baseline import GreedyStrategy  # noqa: E402
from interfaces import create_interface  # noqa: E402
from interfaces.conformance import smooth_segment  # noqa: E402
from interfaces.opcua import model as m  # noqa: E402
from interfaces.opcua.security import Credentials  # noqa: E402
from interfaces.opcua.server import ServerThread  # noqa: E402
from sbc.kernel.contracts import SampledSegment  # noqa: E402
from sbc.kernel.errors import ConnectionLostError, InterfaceError, SegmentError  # noqa: E402
from sbc.kernel.runtime import run  # noqa: E402
from tests.interfaces.opcua_serve import Serve  # noqa: E402

pytestmark = pytest.mark.slow  # real servers and subprocesses: CI runs it, `-m 'not slow'` skips it

PASSWORD = secrets.token_urlsafe(12)
D, S, I32, I64 = (ua.VariantType.Double, ua.VariantType.String, ua.VariantType.Int32,
                  ua.VariantType.Int64)  # fmt: skip


@pytest.fixture(scope="module")
def servers(tmp_path_factory):
    """Both servers, started together; killed at the end of the module."""
    trigger = tmp_path_factory.mktemp("stuck") / "hang"
    started = {
        "stuck": Serve(
            "--interface", "test-stuck", "--seed", "0", password=PASSWORD,
            env={"SBC_TEST_STUCK_FILE": str(trigger)},
        ),
        "pyb": Serve("--interface", "pybullet", password=PASSWORD),
    }  # fmt: skip
    started["stuck"].trigger = trigger
    yield started
    for server in started.values():
        server.kill()


@pytest.fixture
def stuck(servers):
    if not servers["stuck"].alive():
        pytest.skip("the kinematic server has been stopped by an earlier test")
    return servers["stuck"]


@pytest.fixture
def pyb(servers):
    if not servers["pyb"].alive():
        pytest.skip("the PyBullet server has been stopped by an earlier test")
    return servers["pyb"]


@pytest.fixture(autouse=True)
def _no_credentials_in_env(monkeypatch):
    monkeypatch.delenv("SBC_OPCUA_PASSWORD", raising=False)
    monkeypatch.delenv("SBC_OPCUA_USER", raising=False)


def _client(pm, endpoint, **options):
    options.setdefault("password", PASSWORD)
    return create_interface(
        "opcua", product=pm.product, cell=pm.cell_spec(), robot=pm.robot_spec(), motion=pm.motion_model(),
        endpoint=endpoint, **options,
    )  # fmt: skip


@contextlib.contextmanager
def _running(pm, endpoint, seed=0, **options):
    with _client(pm, endpoint, **options) as iface:
        iface.reset(seed)
        yield iface


def _standstill(iface, duration_s):
    """A segment that holds the current joint state for ``duration_s`` (2 samples)."""
    q = np.asarray(iface.read_joint_state().positions_rad)
    return SampledSegment(
        iface.joint_names, np.array([0.0, duration_s]), np.array([q, q]), np.zeros((2, len(q)))
    )


def _trajectory_args(names, times, positions, velocities=None):
    velocities = [0.0] * len(positions) if velocities is None else velocities
    return [ua.Variant(list(names), S), ua.Variant(times, D), ua.Variant(positions, D),
            ua.Variant(velocities, D)]  # fmt: skip


class _Background:
    """Run ``fn`` in a thread; ``result()`` is its return value or exception."""

    def __init__(self, fn):
        self.outcome = None
        self._thread = threading.Thread(target=self._run, args=(fn,), daemon=True)
        self._thread.start()

    def _run(self, fn):
        try:
            self.outcome = fn()
        except BaseException as exc:
            self.outcome = exc

    def result(self, timeout_s=60.0):
        self._thread.join(timeout_s)
        assert not self._thread.is_alive(), "still running"
        return self.outcome


def _wait_until(predicate, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "condition never held"
        time.sleep(0.05)


def _drop(iface):
    """Close the client's socket under it, as the kernel does when its process dies."""

    async def drop():
        iface._client.disconnect_socket()

    iface._loop.run(drop(), 2.0)


#: The line a refused endless segment logs: the marker :func:`_one_line_each` sends.
_MARKER = "ExecuteTrajectory failed: Times: the segment lasts 1e+09 s"


def _one_line_each(server, start, calls, iface):
    """The server logged exactly one line per refused call since ``start``, no traceback.

    No waiting to prove that nothing more comes: a marker call (one more refusal) goes
    after the calls, and the server logs in order, so whatever the calls logged stands
    before the marker's line."""
    q = list(iface.read_joint_state().positions_rad)
    with pytest.raises(InterfaceError):
        iface.call_method("trajectory", _trajectory_args(iface.joint_names, [0.0, 1e9], q + q))

    def marker() -> int | None:
        return next((i for i in range(start + calls, len(server.lines))
                     if server.lines[i].startswith(_MARKER)), None)  # fmt: skip

    _wait_until(lambda: marker() is not None)
    new = server.lines[start : marker()]
    assert len(new) == calls, new
    assert not any("Traceback" in line or "asyncua" in line for line in new), new
    return new


# -- 1. bounded, abortable motions; a server that always stops --------------------------
@pytest.mark.parametrize("name", ["stuck", "pyb"])
def test_an_endless_segment_is_refused_at_once(name, servers, pm):
    server = servers[name]
    with _running(pm, server.endpoint) as iface:
        q = list(iface.read_joint_state().positions_rad)
        start = len(server.lines)
        with pytest.raises(InterfaceError, match=r"Times: the segment lasts 1e\+09 s, longer "
                           r"than 600 s \(BadInvalidArgument\)"):  # fmt: skip
            iface.call_method("trajectory", _trajectory_args(iface.joint_names, [0.0, 1e9], q + q))
        assert iface.controller_state() == "Error"
        assert iface.read_variable("error").startswith("ExecuteTrajectory: Times:")
        (line,) = _one_line_each(server, start, 1, iface)
        assert (
            line == "ExecuteTrajectory failed: Times: the segment lasts 1e+09 s, longer than 600 s"
        )
        iface.advance_belt()  # the controller is not busy: the next command runs
        assert iface.controller_state() == "Idle"
        # The client refuses it too, before sending anything.
        endless = _standstill(iface, 1e9)
        trips = iface.round_trips
        with pytest.raises(SegmentError, match="lasts 1e\\+09 s"):
            iface.execute_segment(endless)
        assert iface.round_trips == trips


def test_a_long_motion_is_aborted_from_another_session(pyb, pm):
    with _running(pm, pyb.endpoint) as a, _client(pm, pyb.endpoint) as b:
        moving = _Background(lambda: a.execute_segment(_standstill(a, 600.0)))
        _wait_until(lambda: b.controller_state() == "Moving")
        assert b.read_variable("owner").startswith("user 'sbc' at 127.0.0.1:")
        b.abort()  # read-only session: stopping needs no lease
        outcome = moving.result(10.0)
        assert isinstance(outcome, InterfaceError)
        assert "motion aborted at t=" in str(outcome) and "Abort() by user 'sbc'" in str(outcome)
        assert "(BadOperationAbandoned)" in str(outcome)
        assert a.controller_state() == "Error"
        b.abort()  # nothing moves: still Good
        # The robot holds where it stopped; the controller takes the next command.
        q = np.asarray(a.read_joint_state().positions_rad)
        a.execute_segment(smooth_segment(a.joint_names, q, q + 0.02, duration_s=0.3))
        assert a.controller_state() == "Idle"


def test_a_client_dropped_mid_segment_frees_the_controller(pyb, pm):
    a = _client(pm, pyb.endpoint)
    a.connect()
    a.reset(0)
    moving = _Background(lambda: a.execute_segment(_standstill(a, 600.0)))
    with _client(pm, pyb.endpoint, timeout_s=2.0) as b:
        _wait_until(lambda: b.controller_state() == "Moving")
        _drop(a)  # the client's process dies: its socket closes
        assert isinstance(moving.result(10.0), ConnectionLostError)
        # The motion stops and the lease is released within moments, not after 600 s.
        _wait_until(lambda: b.controller_state() != "Moving", 3.0)
        assert "was lost" in b.read_variable("error")
        _wait_until(lambda: b.read_variable("owner") == "", 3.0)
        b.reset(1)  # within 3 x 2 s: the controller is free
        assert b.read_variable("owner").startswith("user 'sbc'")
    a.close()


# -- 2. joint limits; targets not reached ------------------------------------------------
@pytest.mark.parametrize("name", ["stuck", "pyb"])
@pytest.mark.parametrize("target", [1e300, 100.0])
def test_targets_beyond_the_joint_limits_are_refused(name, target, servers, pm):
    server = servers[name]
    with _running(pm, server.endpoint) as iface:
        q = list(iface.read_joint_state().positions_rad)
        goal = list(q)
        goal[3] = target
        args = _trajectory_args(iface.joint_names, [0.0, 600.0], q + goal)
        with pytest.raises(InterfaceError) as info:
            iface.call_method("trajectory", args)
        message = str(info.value)
        assert "ExecuteTrajectory: Positions: segment position of joint panda_joint4" in message
        assert f"is {target:.6g} rad, outside its limits" in message
        assert message.endswith("(BadInvalidArgument)") and "\n" not in message
        assert list(iface.read_joint_state().positions_rad) == pytest.approx(q, abs=1e-3)


def test_pybullet_target_not_reached_is_an_error_not_good(pm):
    # Motors too weak to hold the arm: the joints sag off their target.
    server = ServerThread(
        "pybullet", product=pm.product, cell=pm.cell_spec(), robot=pm.robot_spec(), motion=pm.motion_model(), seed=0,
        endpoint="opc.tcp://127.0.0.1:0", credentials=Credentials("sbc", PASSWORD),
        backend_options={"force_scale": 1e-3},
    )  # fmt: skip
    with server as endpoint, _running(pm, endpoint, reset=False) as iface:
        q = np.asarray(iface.read_joint_state().positions_rad)
        with pytest.raises(InterfaceError, match=r"segment end not reached: joint \w+ is at "
                           r".*\(BadInvalidState\)"):  # fmt: skip
            iface.execute_segment(smooth_segment(iface.joint_names, q, q + 0.05, 0.5))
        assert iface.controller_state() == "Error"


# -- 3. one commanding session at a time -------------------------------------------------
def test_a_second_commanding_client_is_refused_while_the_first_assembles(pyb, pm):
    refusals = []

    def intrude(cycle, state, action):
        if cycle != 3:
            return
        with _client(pm, pyb.endpoint) as b:
            assert len(b.read_variable("tl")) == 3  # reading stays open to everyone
            calls = [("reset", [ua.Variant(1, I64)]), ("advance", []), ("open", [])]
            for method, args in calls:
                with pytest.raises(InterfaceError) as info:
                    b.call_method(method, args)
                refusals.append(str(info.value))

    logged = len(pyb.lines)
    with _client(pm, pyb.endpoint) as a:
        result = run(GreedyStrategy(pm.product, 3), pm, a, seed=2, on_cycle=intrude)
        assert result.assembled and result.deviations == []
        assert a.observe().mounted_parts == tuple(range(1, pm.product.n_parts + 1))
    # Grasp and place moves travel as such (ContactMove): the served cell saw no collision.
    assert not [line for line in pyb.lines[logged:] if "collision:" in line]
    assert len(refusals) == 3
    for message in refusals:
        assert "refused: the controller is commanded by user 'sbc' at 127.0.0.1:" in message
        assert message.endswith("(BadLocked)")
    # The first client's session has ended: the lease is free for the next one.
    with _running(pm, pyb.endpoint, seed=1) as b:
        assert b.read_variable("owner").startswith("user 'sbc'")


# -- 4. malformed method calls -----------------------------------------------------------
def _names(pm):
    return list(pm.robot_spec().joint_names)


MALFORMED = [
    ("close", lambda pm: [ua.Variant("abc", S)], "Part: expected Int32, got String 'abc'"),
    ("close", lambda pm: [ua.Variant(1.5, D)], "Part: expected Int32, got Double 1.5"),
    ("close", lambda pm: [ua.Variant(-5, I32)], "Part: expected 0..8, got -5"),
    ("close", lambda pm: [ua.Variant(9, I32)], "Part: expected 0..8, got 9"),
    ("close", lambda pm: [], r"expected 1 argument \(Part: Int32\), got 0"),
    ("close", lambda pm: [ua.Variant(1, I32)] * 2, r"expected 1 argument \(Part: Int32\), got 2"),
    ("close", lambda pm: [ua.Variant([1], I32)], r"Part: expected Int32, got Int32\[1\]"),
    ("reset", lambda pm: [ua.Variant(-1, I64)], r"Seed: expected an integer 0\.\.9223372036854775807, got -1"),
    ("reset", lambda pm: [ua.Variant(2**64 - 1, ua.VariantType.UInt64)], "Seed: expected an integer 0.*18446744073709551615"),
    ("reset", lambda pm: [ua.Variant("7", S)], "Seed: expected Int64, got String '7'"),
    ("open", lambda pm: [ua.Variant(1, I32)], r"expected 0 arguments \(none\), got 1"),
    ("advance", lambda pm: [ua.Variant("x", S)], r"expected 0 arguments \(none\), got 1"),
    ("trajectory", lambda pm: _trajectory_args(_names(pm), [0.0, 1.0], [0.0] * 14)[:3],
     r"expected 4 to 5 arguments \(JointNames: String\[\], Times: Double\[\], .*\), got 3"),
    ("trajectory", lambda pm: [ua.Variant(_names(pm), S), ua.Variant(["0", "1"], S),
                               ua.Variant([0.0] * 14, D), ua.Variant([0.0] * 14, D)],
     r"Times: expected Double\[\], got String\[2\]"),
    ("trajectory", lambda pm: [ua.Variant(_names(pm), S), ua.Variant(1.0, D),
                               ua.Variant([0.0] * 14, D), ua.Variant([0.0] * 14, D)],
     r"Times: expected Double\[\], got Double 1.0"),
    ("trajectory", lambda pm: _trajectory_args(_names(pm), [0.0, 1.0], [0.0] * 13),
     "Positions: must hold 2 samples x 7 joints = 14 values, got 13"),
    ("trajectory", lambda pm: _trajectory_args(["a"] * 7, [0.0, 1.0], [0.0] * 14),
     "JointNames: segment joints .* do not match the robot's"),
    ("trajectory", lambda pm: _trajectory_args(_names(pm), [0.0, 1.0, 0.5], [0.0] * 21),
     "Times: must start at 0 and increase strictly"),
    ("trajectory", lambda pm: _trajectory_args(_names(pm), list(np.linspace(0, 1e-3, 100)), [0.0] * 700),
     "Times: 100 samples over 0.001 s, denser than 10000 Hz"),
    ("trajectory", lambda pm: _trajectory_args(_names(pm), [0.0, 1.0], [0.0] * 14, [0.0] * 13 + [float("nan")]),
     "Velocities: must be finite"),
    ("abort", lambda pm: [ua.Variant(1, I32)], r"expected 0 arguments \(none\), got 1"),
]  # fmt: skip


def test_every_malformed_call_is_a_bad_argument_with_one_log_line(stuck, pm):
    with _running(pm, stuck.endpoint) as iface:
        start = len(stuck.lines)
        for method, make, needle in MALFORMED:
            with pytest.raises(InterfaceError) as info:
                iface.call_method(method, make(pm))
            message = str(info.value)
            assert message.endswith("(BadInvalidArgument)"), (method, message)
            assert "\n" not in message
            error = iface.read_variable("error")
            label = m.node(method).label
            assert error.startswith(f"{label}: "), (method, error)
            assert re.search(needle, error), (method, needle, error)
            assert iface.controller_state() == "Error"
        lines = _one_line_each(stuck, start, len(MALFORMED), iface)
        for (method, _, _), line in zip(MALFORMED, lines, strict=True):
            assert line.startswith(f"{m.node(method).label} failed: "), line
        # None of it changed the cell, and the controller still works.
        assert iface.sim_time_s == 0.0
        iface.advance_belt()
        assert iface.controller_state() == "Idle" and iface.read_variable("error") == ""


def test_a_bad_call_reports_which_argument_is_wrong(stuck, pm):
    with _running(pm, stuck.endpoint) as iface:
        req = ua.CallMethodRequest()
        req.ObjectId = iface._nodes["robot"]
        req.MethodId = iface._nodes["trajectory"]
        req.InputArguments = [ua.Variant(_names(pm), S), ua.Variant(["0", "1"], S),
                              ua.Variant([0.0] * 14, D), ua.Variant([0.0] * 14, D)]  # fmt: skip

        async def call():
            return (await iface._client.uaclient.call([req]))[0]

        result = iface._loop.run(call(), 5.0)
        assert result.StatusCode.name == "BadInvalidArgument"
        assert [s.name for s in result.InputArgumentResults] == [
            "Good", "BadTypeMismatch", "Good", "Good"
        ]  # fmt: skip


# -- 1 (continued). SIGTERM always ends the server: these stop the shared servers --------
def test_sigterm_ends_a_busy_server(pyb, pm):
    with _running(pm, pyb.endpoint) as a, _client(pm, pyb.endpoint) as b:
        moving = _Background(lambda: a.execute_segment(_standstill(a, 600.0)))
        _wait_until(lambda: b.controller_state() == "Moving")  # ~10 s of work for PyBullet
        pyb.proc.send_signal(signal.SIGTERM)
        code = pyb.finish(30.0)
        outcome = moving.result(30.0)
    assert code == 0, (code, pyb.lines)
    assert isinstance(outcome, ConnectionLostError) and "(BadShutdown)" in str(outcome)
    assert "SIGTERM: stopping" in "\n".join(pyb.lines) and pyb.lines[-1] == "sbc serve: stopped"
    assert "interface: pybullet" in pyb.stdout
    assert not any("Traceback" in line for line in pyb.lines)


def test_a_stuck_backend_is_stopped_by_force(stuck, pm):
    # The server's own clock bounds the stop (STOP_GRACE_S); the test only guards
    # against a hang and checks the outcome: exit 4 and the "stopped by force" line.
    a = _client(pm, stuck.endpoint, timeout_s=30.0)
    a.connect()
    a.reset(0)
    stuck.trigger.touch()  # the next belt advance hangs for a minute; no abort reaches it
    hanging = _Background(a.advance_belt)
    hanging_now = stuck.trigger.with_name(stuck.trigger.name + ".hanging")
    _wait_until(hanging_now.exists)  # the backend is inside its stuck driver call
    stuck.proc.send_signal(signal.SIGTERM)
    code = stuck.finish(30.0)
    assert code == 4, (code, stuck.lines)
    assert stuck.lines[-1].startswith("sbc serve: ") and "stopped by force" in stuck.lines[-1]
    assert isinstance(hanging.result(10.0), ConnectionLostError)
    a.close()
