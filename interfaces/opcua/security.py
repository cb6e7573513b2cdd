"""Credentials and transport security of the OPC UA client and server.

Decisions (see ``docs/opcua.md``):

- The server requires a user name and password by default and refuses anonymous
  sessions; ``--insecure`` (explicit) accepts anyone.
- Passwords come from the environment (``SBC_OPCUA_PASSWORD``) or a password file
  (first line), never from a command-line argument (process lists show those). A server
  given no password generates a random one and prints it once to stderr.
- The server makes an ephemeral self-signed certificate (in memory, new at every start)
  so the password travels encrypted with its public key (RSA-OAEP) even on an unsigned
  channel, and so clients may ask for a signed and encrypted channel (Basic256Sha256).
- Nothing here logs, prints (except the generated password, once) or writes a secret.
"""

from __future__ import annotations

import hmac
import logging
import os
import secrets
import socket
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sbc.errors import ConfigError

log = logging.getLogger("sbc.interfaces.opcua")

#: Environment variable with the user name (default :data:`DEFAULT_USER`).
ENV_USER = "SBC_OPCUA_USER"
#: Environment variable with the password.
ENV_PASSWORD = "SBC_OPCUA_PASSWORD"
#: User name when neither ``--user`` nor ``SBC_OPCUA_USER`` gives one.
DEFAULT_USER = "sbc"
#: Application URIs (they go into the certificates' subjectAltName).
SERVER_APPLICATION_URI = "urn:sbc:opcua:virtual-controller"
CLIENT_APPLICATION_URI = "urn:sbc:opcua:client"


@dataclass(frozen=True)
class Credentials:
    """A user name and password; the password never shows in ``repr``.

    Attributes:
        user: The user name.
        password: The password.
        generated: True if the server made the password up (it prints it once).
    """

    user: str
    password: str = field(repr=False)
    generated: bool = False


def read_password_file(path: str | os.PathLike[str]) -> str:
    """The password in the first line of ``path`` (trailing newline stripped).

    Warns (without the secret) when the file is readable by group or others.

    Raises:
        ConfigError: if the file cannot be read or its first line is empty.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
        mode = p.stat().st_mode
    except OSError as exc:
        raise ConfigError(f"--password-file: cannot read {str(p)!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"--password-file: {str(p)!r} is not UTF-8 text") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        log.warning("password file %s is accessible by group/others (chmod 600 it)", p)
    first = text.splitlines()[0] if text else ""
    if not first:
        raise ConfigError(f"--password-file: the first line of {str(p)!r} is empty")
    return first


def _env(name: str) -> str | None:
    value = os.environ.get(name)
    return value if value else None


def client_credentials(
    user: str | None, password: str | None, password_file: str | os.PathLike[str] | None
) -> Credentials | None:
    """The credentials a client presents, or None for an anonymous session.

    The password is ``password`` (API use), else the first line of ``password_file``,
    else ``SBC_OPCUA_PASSWORD``. The user is ``user``, else ``SBC_OPCUA_USER``, else
    :data:`DEFAULT_USER`. No password and no user: anonymous.

    Raises:
        ConfigError: if a user is named but no password is available, or the password
            file is unreadable.
    """
    if password is None and password_file is not None:
        password = read_password_file(password_file)
    if password is None:
        password = _env(ENV_PASSWORD)
    name = user or _env(ENV_USER)
    if password is None:
        if name:
            raise ConfigError(
                f"no password for OPC UA user {name!r}: set {ENV_PASSWORD} or give --password-file"
            )
        return None
    return Credentials(name or DEFAULT_USER, password)


def server_credentials(
    user: str | None, password_file: str | os.PathLike[str] | None
) -> Credentials:
    """The one user the server accepts: ``user`` / ``SBC_OPCUA_USER`` / :data:`DEFAULT_USER`
    with the password of ``password_file`` / ``SBC_OPCUA_PASSWORD``, or a generated one.

    Raises:
        ConfigError: if the password file is unreadable.
    """
    name = user or _env(ENV_USER) or DEFAULT_USER
    if password_file is not None:
        return Credentials(name, read_password_file(password_file))
    env = _env(ENV_PASSWORD)
    if env is not None:
        return Credentials(name, env)
    # 128 bits, URL-safe: easy to paste into `export SBC_OPCUA_PASSWORD=...`.
    return Credentials(name, secrets.token_urlsafe(16), generated=True)


def make_user_manager(credentials: Credentials | None) -> Any:
    """An ``asyncua`` user manager: one user checked in constant time, or (None) anyone.

    Anonymous sessions get no user name and are refused when ``credentials`` is given
    (the server also stops advertising the anonymous token, so this is a second line).
    """
    from asyncua.crypto.permission_rules import User, UserRole

    class _UserManager:
        def get_user(
            self,
            iserver: Any,
            username: str | None = None,
            password: str | None = None,
            certificate: Any = None,
        ) -> Any:
            if credentials is None:
                return User(role=UserRole.User, name=username or "anonymous")
            if username is None or password is None:
                log.warning("refused an OPC UA session without user name and password")
                return None
            # Compare both in constant time and always both (no early-out on the name).
            ok_user = hmac.compare_digest(username.encode(), credentials.user.encode())
            ok_pass = hmac.compare_digest(password.encode(), credentials.password.encode())
            if ok_user and ok_pass:
                return User(role=UserRole.User, name=username)
            log.warning("refused OPC UA user %r: wrong user name or password", username)
            return None

    return _UserManager()


def ephemeral_certificate(application_uri: str, host: str, *, server: bool) -> tuple[Any, Any]:
    """A fresh RSA-2048 key and self-signed application certificate, in memory only.

    Args:
        application_uri: The application URI (subjectAltName URI, as OPC UA requires).
        host: Host name or IP address for the subjectAltName.
        server: Server (True) or client (False) extended key usage.

    Returns:
        ``(certificate, private_key)`` as ``cryptography`` objects.
    """
    import ipaddress

    from asyncua.crypto import cert_gen
    from cryptography import x509
    from cryptography.x509.oid import ExtendedKeyUsageOID

    key = cert_gen.generate_private_key()
    names: list[x509.GeneralName] = [
        x509.UniformResourceIdentifier(application_uri),
        x509.DNSName(socket.gethostname()),
    ]
    try:
        names.append(x509.IPAddress(ipaddress.ip_address(host)))
    except ValueError:
        names.append(x509.DNSName(host))
    usage = ExtendedKeyUsageOID.SERVER_AUTH if server else ExtendedKeyUsageOID.CLIENT_AUTH
    cert = cert_gen.generate_self_signed_app_certificate(
        key, application_uri.rsplit(":", 1)[-1], {}, names, [usage], days=30
    )
    return cert, key
