"""The ``opcua`` backend against the virtual controller, end to end over loopback.

Servers run in background threads (:class:`ServerThread`) or, where a real process must
die, as ``sbc serve`` subprocesses; every one listens on a free loopback port (port 0)
and is stopped by its fixture.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("asyncua")

from control_models.baseline import GreedyStrategy as Greedy
from interfaces import check_interface, create_interface, register_interface  # noqa: E402
from interfaces.conformance import smooth_segment  # noqa: E402
from interfaces.kinematic import KinematicInterface  # noqa: E402
from interfaces.opcua.security import Credentials  # noqa: E402
from interfaces.opcua.server import ServerThread  # noqa: E402
from process_models import ProcessModel  # noqa: E402
from sbc.kernel.errors import ConfigError, ConnectionLostError, InterfaceError  # noqa: E402
from sbc.kernel.runtime import run  # noqa: E402

pytestmark = pytest.mark.slow  # real servers on loopback: CI runs it, `-m "not slow"` skips it

PASSWORD = secrets.token_urlsafe(12)
LOOPBACK = "opc.tcp://127.0.0.1:0"


@pytest.fixture(autouse=True)
def _no_credentials_in_env(monkeypatch):
    # The developer's own SBC_OPCUA_* must not leak into what a test presents.
    monkeypatch.delenv("SBC_OPCUA_PASSWORD", raising=False)
    monkeypatch.delenv("SBC_OPCUA_USER", raising=False)


@pytest.fixture(scope="module")
def pm(product):
    return ProcessModel.create(product, 3, robot="panda")


def _server(name, pm, credentials, **kwargs):
    return ServerThread(
        name,
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
        seed=0,
        endpoint=LOOPBACK,
        credentials=credentials,
        **kwargs,
    )


@pytest.fixture(scope="module")
def kinematic_server(pm):
    server = _server("kinematic", pm, Credentials("sbc", PASSWORD))
    yield server.start()
    server.stop()


class _Slow(KinematicInterface):
    """A kinematic cell whose belt hangs while ``hang_s`` is set (a stuck controller)."""

    hang_s = 0.0

    def advance_belt(self) -> None:
        time.sleep(type(self).hang_s)
        super().advance_belt()


@pytest.fixture(scope="module")
def insecure_slow_server(pm):
    register_interface("test-opcua-slow", _Slow, replace=True)
    server = _server("test-opcua-slow", pm, None)  # --insecure
    yield server.start()
    server.stop()


def _client(pm, endpoint, **options):
    options.setdefault("password", PASSWORD)
    return create_interface(
        "opcua",
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
        endpoint=endpoint,
        **options,
    )


@contextlib.contextmanager
def _running(pm, endpoint, seed=0, **options):
    """A client, connected, with the controller's cell reset to ``seed``."""
    with _client(pm, endpoint, **options) as iface:
        iface.reset(seed)
        yield iface


# -- the contract ----------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 7])
def test_conformance_over_opcua(seed, pm, kinematic_server):
    iface = _client(pm, kinematic_server)
    check_interface(iface, pm.product, tls=3, seed=seed, home_rad=pm.home_configuration_rad)


def test_conformance_over_opcua_with_pybullet_behind(pm, tmp_path):
    server = _server("pybullet", pm, Credentials("sbc", PASSWORD), cert_dir=str(tmp_path))
    with server as endpoint:
        iface = _client(
            pm, endpoint, security="sign-encrypt", server_cert=str(tmp_path / "server-cert.der")
        )
        check_interface(iface, pm.product, tls=3, seed=3, home_rad=pm.home_configuration_rad)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_task_log_as_the_direct_kinematic_backend(seed, pm, kinematic_server):
    direct = create_interface(
        "kinematic",
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
    )
    with direct:
        expected = run(Greedy(pm.product, 3), pm, direct, seed=seed, max_cycles=400)
    with _client(pm, kinematic_server) as remote:
        got = run(Greedy(pm.product, 3), pm, remote, seed=seed, max_cycles=400)
        assert remote.observe().mounted_parts == tuple(range(1, pm.product.n_parts + 1))
    assert expected.assembled and got.assembled
    assert [r.key() for r in got.log] == [r.key() for r in expected.log]
    assert got.cycles == expected.cycles and got.deviations == []
    # The kinematic cell takes the exact end points; sampling for the wire changes nothing.
    assert got.sim_seconds == pytest.approx(expected.sim_seconds, abs=1e-9)


def test_a_refused_command_reports_the_controllers_error(pm, kinematic_server):
    with _running(pm, kinematic_server) as iface:
        q = np.asarray(iface.read_joint_state().positions_rad)
        far = smooth_segment(iface.joint_names, q + 0.3, q + 0.4, duration_s=0.2)
        with pytest.raises(InterfaceError, match="refused ExecuteTrajectory: segment starts"):
            iface.execute_segment(far)
        assert iface.controller_state() == "Error"
        iface.advance_belt()  # the controller still works; success clears the error
        assert iface.controller_state() == "Idle"


def test_malformed_trajectory_is_a_bad_argument(pm, kinematic_server):
    from asyncua import ua

    with _running(pm, kinematic_server) as iface:
        dbl = ua.VariantType.Double
        args = [
            ua.Variant(list(iface.joint_names), ua.VariantType.String),
            ua.Variant([0.0, 1.0], dbl),
            ua.Variant([0.0], dbl),  # 1 value for 2 samples x 7 joints
            ua.Variant([0.0], dbl),
        ]
        with pytest.raises(InterfaceError, match=r"2 samples x 7 joints.*BadInvalidArgument"):
            iface.call_method("trajectory", args, 5.0)


def test_mismatched_cell_is_refused_at_connect(product, kinematic_server):
    pm1 = ProcessModel.create(product, 1, robot="panda")
    with pytest.raises(InterfaceError, match="3 TLs.*control model 8 and 1"):
        _client(pm1, kinematic_server).connect()


def test_no_reset_requires_the_servers_seed(pm, kinematic_server):
    with _client(pm, kinematic_server) as iface:
        iface.reset(5)  # the controller's cell now runs seed 5
    with _client(pm, kinematic_server, reset=False) as iface:
        iface.reset(5)
        assert iface.sim_time_s == 0.0
    with (
        _client(pm, kinematic_server, reset=False) as iface,
        pytest.raises(ConfigError, match="runs seed 5.*asks for 6"),
    ):
        iface.reset(6)


# -- security --------------------------------------------------------------------------
def test_wrong_password_is_refused(pm, kinematic_server):
    iface = _client(pm, kinematic_server, password="not-" + PASSWORD)
    with pytest.raises(InterfaceError, match="login refused for user 'sbc'.*wrong") as info:
        iface.connect()
    assert PASSWORD not in str(info.value)
    iface.close()


def test_anonymous_client_is_refused(pm, kinematic_server):
    iface = _client(pm, kinematic_server, password=None)
    with pytest.raises(InterfaceError, match="anonymous.*SBC_OPCUA_PASSWORD"):
        iface.connect()


def test_password_from_environment_and_file(pm, kinematic_server, monkeypatch, tmp_path):
    monkeypatch.setenv("SBC_OPCUA_PASSWORD", PASSWORD)
    with _running(pm, kinematic_server, password=None) as iface:
        assert iface.observe().mounted_parts == ()
    monkeypatch.delenv("SBC_OPCUA_PASSWORD")
    secret = tmp_path / "pw"
    secret.write_text(PASSWORD + "\n")
    secret.chmod(0o600)
    with _running(pm, kinematic_server, password=None, password_file=str(secret)):
        pass


def test_insecure_server_admits_anonymous_clients(pm, insecure_slow_server):
    with _running(pm, insecure_slow_server, password=None) as iface:
        assert len(iface.observe().tl_parts) == 3


# -- failures --------------------------------------------------------------------------
def test_no_server_is_a_clean_connection_error(pm):
    import socket

    with socket.socket() as s:  # a port that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    iface = _client(pm, f"opc.tcp://127.0.0.1:{port}", timeout_s=2.0)
    with pytest.raises(ConnectionLostError, match="cannot reach the controller"):
        iface.connect()


def test_a_hanging_controller_times_out(pm, insecure_slow_server):
    iface = _client(pm, insecure_slow_server, password=None, timeout_s=0.3)
    with iface:
        iface.reset(0)
        _Slow.hang_s = 1.0
        try:
            start = time.perf_counter()
            with pytest.raises(ConnectionLostError, match=r"no answer to Belt.Advance within 0.3"):
                iface.advance_belt()
            assert time.perf_counter() - start < 2.0
            with pytest.raises(ConnectionLostError, match="lost earlier"):
                iface.observe()  # fails fast until reconnected
        finally:
            _Slow.hang_s = 0.0
    iface.connect()  # a reconnect and a reset start afresh
    iface.reset(0)
    assert iface.sim_time_s == 0.0
    iface.close()


def test_server_stopped_during_a_call_is_connection_lost(pm):
    register_interface("test-opcua-slow", _Slow, replace=True)
    server = _server("test-opcua-slow", pm, None)
    endpoint = server.start()
    iface = _client(pm, endpoint, password=None, timeout_s=5.0)
    iface.connect()
    iface.reset(0)
    _Slow.hang_s = 3.0  # longer than a stopping server waits for a running command
    try:
        threading.Timer(0.2, server.stop).start()
        start = time.perf_counter()
        with pytest.raises(ConnectionLostError, match="Belt.Advance: connection lost"):
            iface.advance_belt()
        assert time.perf_counter() - start < 2.9  # not the hang, not the timeout
    finally:
        _Slow.hang_s = 0.0
        iface.close()
        server.stop()


def _serve(*args, env_password=PASSWORD):
    """``sbc serve`` in a subprocess; returns (process, endpoint) once it listens."""
    env = dict(os.environ, SBC_OPCUA_PASSWORD=env_password, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "sbc.cli", "serve", "--endpoint", LOOPBACK, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    seen = []
    for line in proc.stderr:
        seen.append(line)
        found = re.search(r"listening on (opc\.tcp://\S+)", line)
        if found:
            return proc, found.group(1)
    proc.wait(10)
    raise AssertionError(f"sbc serve did not start: {''.join(seen)}")


def test_server_killed_mid_run_stops_the_run_naming_the_cycle(pm):
    proc, endpoint = _serve("--interface", "kinematic")
    try:
        iface = _client(pm, endpoint, timeout_s=2.0)

        def kill_at_cycle_3(cycle, state, action):
            if cycle == 3:
                proc.kill()
                proc.wait(10)

        with iface:
            start = time.perf_counter()
            with pytest.raises(ConnectionLostError, match=r"^cycle 3: \w+: opcua .*lost"):
                run(Greedy(pm.product, 3), pm, iface, seed=0, on_cycle=kill_at_cycle_3)
            assert time.perf_counter() - start < 2.0 + 1.0  # within the call timeout
    finally:
        proc.kill()
        proc.wait(10)


def test_sbc_serve_stops_on_sigterm_and_reports(pm):
    proc, endpoint = _serve("--interface", "kinematic", "--seed", "4")
    try:
        with _running(pm, endpoint) as iface:
            iface.advance_belt()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert f"endpoint: {endpoint}" in out and "interface: kinematic" in out
    assert re.search(r"^calls: [1-9]", out, re.M)
    assert PASSWORD not in out + err  # a given password is never echoed
