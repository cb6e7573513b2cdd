"""``sbc run --interface opcua`` against a virtual controller gives the same run as the
direct backend; bad OPC UA flags are one-line errors."""

from __future__ import annotations

import secrets

import pytest

pytest.importorskip("asyncua")

from control_models import build_control_model, save_control_model  # noqa: E402
from interfaces.opcua.security import Credentials  # noqa: E402
from interfaces.opcua.server import ServerThread  # noqa: E402
from process_models import ProcessModel  # noqa: E402
from sbc.cli import main  # noqa: E402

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
def endpoint(product):
    pm = ProcessModel.create(product, 3, robot="panda")
    server = ServerThread(
        "kinematic",
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        seed=0,
        endpoint="opc.tcp://127.0.0.1:0",
        credentials=Credentials("cell-operator", PASSWORD),
    )
    yield server.start()
    server.stop()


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
