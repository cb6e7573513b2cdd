"""Certificates and trust lists, against a real ``sbc serve --cert-dir --trust-dir``.

The client checks the server's certificate against its trust list before it sends the
password; the server takes only signed and encrypted channels from client certificates
in its trust folder. Refusals are one line naming the thumbprint and how to trust it.
"""

from __future__ import annotations

import secrets
import shutil
import stat

import pytest

pytest.importorskip("asyncua")

from interfaces import create_interface  # noqa: E402
from interfaces.opcua.security import TrustList, load_identity, thumbprint  # noqa: E402
from sbc.kernel.errors import ConfigError, InterfaceError  # noqa: E402
from tests.interfaces.opcua_serve import Serve  # noqa: E402

pytestmark = pytest.mark.slow  # real servers and subprocesses: CI runs it, `-m 'not slow'` skips it

PASSWORD = secrets.token_urlsafe(12)


@pytest.fixture(autouse=True)
def _no_credentials_in_env(monkeypatch):
    monkeypatch.delenv("SBC_OPCUA_PASSWORD", raising=False)
    monkeypatch.delenv("SBC_OPCUA_USER", raising=False)


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    root = tmp_path_factory.mktemp("pki")
    return {name: root / name for name in ("server", "trusted-clients", "client", "empty")}


@pytest.fixture(scope="module")
def server(pki):
    pki["trusted-clients"].mkdir()
    pki["empty"].mkdir()
    serve = Serve(
        "--interface", "kinematic", "--cert-dir", str(pki["server"]),
        "--trust-dir", str(pki["trusted-clients"]), password=PASSWORD,
    )  # fmt: skip
    serve.endpoint  # noqa: B018 -- wait until it listens
    yield serve
    serve.kill()


def _client(pm, endpoint, **options):
    return create_interface(
        "opcua", product=pm.product, cell=pm.cell_spec(), robot=pm.robot_spec(), motion=pm.motion_model(),
        endpoint=endpoint, password=PASSWORD, **options,
    )  # fmt: skip


def test_the_server_keeps_its_certificate_and_prints_its_thumbprint(server, pki):
    cert = pki["server"] / "server-cert.der"
    key = pki["server"] / "server-key.pem"
    assert cert.is_file() and key.is_file()
    assert stat.S_IMODE(key.stat().st_mode) == 0o600
    assert stat.S_IMODE(pki["server"].stat().st_mode) == 0o700
    printed = server.wait_for(r"server certificate SHA-256 ([0-9a-f]{64}) \((.*)\)")
    assert printed.group(1) == thumbprint(cert.read_bytes()) and printed.group(2) == str(cert)
    # The same certificate at the next start (what makes trusting it possible).
    again = load_identity(pki["server"], "server", "urn:x", "127.0.0.1")
    assert again.der == cert.read_bytes()


def test_sign_encrypt_without_a_trust_list_is_refused_before_connecting(pm, server):
    with pytest.raises(ConfigError, match="--security sign-encrypt: give --server-cert FILE"):
        _client(pm, server.endpoint, security="sign-encrypt")


def test_an_unknown_server_certificate_is_refused_naming_its_thumbprint(pm, server, pki):
    iface = _client(pm, server.endpoint, security="sign-encrypt", trust_dir=str(pki["empty"]))
    with pytest.raises(InterfaceError) as info:
        iface.connect()
    message = str(info.value)
    short = thumbprint((pki["server"] / "server-cert.der").read_bytes())[:16]
    assert "the server's certificate (CN=virtual-controller, SHA-256 " in message
    assert ":".join(short[i : i + 4] for i in range(0, 16, 4)) in message
    assert f"is not trusted; if it is your controller's ('sbc serve' prints its thumbprint), copy it into --trust-dir {pki['empty']}" in message  # fmt: skip
    assert "\n" not in message and PASSWORD not in message
    iface.close()


def test_an_untrusted_client_is_refused_then_trusted_once_its_certificate_is_copied(
    pm, server, pki
):
    options = dict(
        security="sign-encrypt",
        server_cert=str(pki["server"] / "server-cert.der"),
        cert_dir=str(pki["client"]),
    )
    start = len(server.lines)
    iface = _client(pm, server.endpoint, **options)
    with pytest.raises(InterfaceError) as info:
        iface.connect()
    iface.close()
    mine = pki["client"] / "client-cert.der"
    message = str(info.value)
    assert "the controller does not trust this client's certificate" in message
    assert f"copy {mine} into the server's --trust-dir" in message and "\n" not in message
    refused = server.wait_for("refused the client certificate", start=start).string
    assert thumbprint(mine.read_bytes())[:4] in refused
    assert f"to trust it, copy it into --trust-dir {pki['trusted-clients']}" in refused
    # Trusting takes a copy; the server rescans its trust folder (no restart).
    shutil.copy(mine, pki["trusted-clients"] / "client-cert.der")
    with _client(pm, server.endpoint, **options) as iface:
        iface.reset(3)
        assert len(iface.observe().tl_parts) == 3


def test_a_server_requiring_client_certificates_refuses_unencrypted_channels(pm, server, pki):
    iface = _client(pm, server.endpoint, server_cert=str(pki["server"] / "server-cert.der"))
    with pytest.raises(InterfaceError, match="only --security sign-encrypt") as info:
        iface.connect()
    assert "\n" not in str(info.value)
    iface.close()


def test_trust_lists_are_checked_before_anything_connects(tmp_path):
    with pytest.raises(ConfigError, match="--server-cert: cannot read"):
        TrustList([tmp_path / "missing.der"])
    with pytest.raises(ConfigError, match="--trust-dir: .* is not a folder"):
        TrustList([], [tmp_path / "missing"])
    (tmp_path / "junk.der").write_bytes(b"not a certificate")
    with pytest.raises(ConfigError, match="junk.der' is not an X.509 certificate"):
        TrustList([], [tmp_path])
