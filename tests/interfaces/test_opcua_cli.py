"""``sbc run --interface opcua`` against a virtual controller gives the same run as the
direct backend; bad OPC UA flags are one-line errors."""

from __future__ import annotations

import re
import secrets

import pytest

pytest.importorskip("asyncua")

from control_models import build_control_model, save_control_model  # noqa: E402
from interfaces.opcua.security import Credentials  # noqa: E402
from interfaces.opcua.server import ServerThread  # noqa: E402
from process_models import ProcessModel  # noqa: E402
from sbc.cli import main  # noqa: E402
from tests.cli_output import error_lines

pytestmark = pytest.mark.slow  # real servers on loopback: CI runs it, `-m "not slow"` skips it

PASSWORD = secrets.token_urlsafe(12)


def _greedy(product, tls):
    n = product.n_parts

    def policy(state):
        mask = sum(1 << (p - 1) for p in state[:n] if p)
        for k in range(tls, 0, -1):
            part = state[n + k - 1]
            if part and product.can_mount(part, mask):
                return k
        return 0

    return policy


@pytest.fixture(scope="module")
def cm_file(product, tmp_path_factory):
    """A control model file for 3 TLs (a greedy strategy: no learner needed)."""
    path = tmp_path_factory.mktemp("opcua-cli") / "cm.json"
    save_control_model(build_control_model(product, 3, _greedy(product, 3), seed=1), path)
    return str(path)


@pytest.fixture(scope="module")
def controller(product, tmp_path_factory):
    pm = ProcessModel.create(product, 3, robot="panda")
    server = ServerThread(
        "kinematic",
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
        seed=0,
        endpoint="opc.tcp://127.0.0.1:0",
        credentials=Credentials("cell-operator", PASSWORD),
        cert_dir=str(tmp_path_factory.mktemp("controller-pki")),
    )
    server.start()
    yield server
    server.stop()


@pytest.fixture(scope="module")
def endpoint(controller):
    return controller.server.endpoint


def _run(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    lines = dict(line.split(": ", 1) for line in captured.out.splitlines() if ": " in line)
    return code, lines, captured.err


def test_run_over_opcua_matches_the_direct_run(capsys, monkeypatch, cm_file, endpoint, tmp_path):
    monkeypatch.setenv("SBC_OPCUA_PASSWORD", PASSWORD)
    code, direct, err = _run(capsys, "run", cm_file, "--interface", "kinematic", "--seed", "2")
    assert code == 0, err
    code, remote, err = _run(
        capsys,
        "run",
        cm_file,
        "--interface",
        "opcua",
        "--endpoint",
        endpoint,
        "--user",
        "cell-operator",
        "--seed",
        "2",
        "--call-timeout",
        "3",
        "--log",
        str(tmp_path / "log.jsonl"),
    )
    assert code == 0, err
    assert remote["assembled"] == direct["assembled"] == "true"
    for key in ("cycles", "sim_seconds", "deviations"):
        assert remote[key] == direct[key], key
    assert PASSWORD not in (tmp_path / "log.jsonl").read_text()


def test_run_with_a_wrong_password_is_one_line_exit_2(capsys, monkeypatch, cm_file, endpoint):
    monkeypatch.setenv("SBC_OPCUA_PASSWORD", "wrong")
    code, _, err = _run(
        capsys, "run", cm_file, "--interface", "opcua", "--endpoint", endpoint, "--user", "x"
    )
    assert code == 2
    assert err.strip().splitlines()[-1].startswith("sbc run: error: opcua ")
    assert "login refused for user 'x'" in err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--interface", "kinematic", "--endpoint", "opc.tcp://127.0.0.1:1"], "only for"),
        (["--interface", "opcua", "--endpoint", "opc.tcp://u:pw@127.0.0.1:1"], "credentials"),
        (["--interface", "opcua", "--call-timeout", "-1"], "--call-timeout"),
    ],
)
def test_bad_opcua_flags_are_one_line_errors(capsys, cm_file, argv, needle):
    code, _, err = _run(capsys, "run", cm_file, *argv)
    assert code == 2 and needle in err and "Traceback" not in err
    assert "pw@" not in err


def test_run_over_a_verified_encrypted_channel(capsys, monkeypatch, cm_file, controller):
    monkeypatch.setenv("SBC_OPCUA_PASSWORD", PASSWORD)
    code, remote, err = _run(
        capsys, "run", cm_file, "--interface", "opcua", "--endpoint", controller.server.endpoint,
        "--user", "cell-operator", "--security", "sign-encrypt",
        "--server-cert", str(controller.server.cert_dir / "server-cert.der"),
    )  # fmt: skip
    assert code == 0, err
    assert remote["assembled"] == "true"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--record", "{tmp}/x.gif"], "--record: interface 'opcua' cannot render frames"),
        (["--seed", str(2**64)], "--seed: expected an integer 0..9223372036854775807, got 1844"),
        (["--seed", "-1"], "--seed: expected an integer"),
        (["--security", "sign-encrypt"], "--security sign-encrypt: give --server-cert FILE"),
        (["--server-cert", "{tmp}/missing.der"], "--server-cert: cannot read"),
        (["--trust-dir", "{tmp}/missing"], "--trust-dir: .* is not a folder"),
        (["--cert-dir", "{tmp}/no/such/dir"], "--cert-dir: cannot make"),
        (["--max-cycles", "0"], "--max-cycles"),
    ],
)
def test_bad_run_options_change_nothing_on_the_controller(
    capsys, monkeypatch, cm_file, controller, tmp_path, argv, needle
):
    """Every option is checked before the client connects (let alone resets the cell)."""
    monkeypatch.setenv("SBC_OPCUA_PASSWORD", PASSWORD)
    calls, seed = controller.server.calls, controller.server.seed
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code, _, err = _run(
        capsys, "run", cm_file, "--interface", "opcua", "--endpoint",
        controller.server.endpoint, "--user", "cell-operator", *argv,
    )  # fmt: skip
    assert code == 2 and len(error_lines(err)) == 1, err
    assert re.search(needle, err) and "Traceback" not in err
    assert (controller.server.calls, controller.server.seed) == (calls, seed)
    assert controller.server._holder is None  # no session ever took control


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--seed", "99999999999999999999"], "--seed: expected an integer 0..9223372036854775807"),
        (["--seed", "-3"], "--seed: expected an integer"),
        (["--trust-dir", "{tmp}/missing"], "--trust-dir: .* is not a folder"),
        (["--cert-dir", "{tmp}/no/such/dir"], "--cert-dir: cannot make"),
        (["--endpoint", "opc.tcp://u:pw@127.0.0.1:0"], "--endpoint: credentials in the URL"),
        (["--interface", "opcua"], "--interface: serve a cell backend"),
    ],
)
def test_bad_serve_options_stop_before_anything_starts(capsys, monkeypatch, tmp_path, argv, needle):
    from interfaces.opcua import server

    async def never(self):
        raise AssertionError("the server was started")

    monkeypatch.setattr(server.CellServer, "start", never)
    monkeypatch.setenv("SBC_OPCUA_PASSWORD", PASSWORD)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code = main(["serve", "--interface", "kinematic", "--endpoint", "opc.tcp://127.0.0.1:0", *argv])
    err = capsys.readouterr().err
    assert code == 2 and len(error_lines(err)) == 1, err
    assert re.search(needle, err) and "pw@" not in err
