"""Credentials and transport security of the OPC UA client and server.

Decisions (see ``docs/opcua.md``):

- The server requires a user name and password by default and refuses anonymous
  sessions; ``--insecure`` (explicit) accepts anyone.
- Passwords come from the environment (``SBC_OPCUA_PASSWORD``) or a password file
  (first line), never from a command-line argument (process lists show those). A server
  given no password generates a random one and prints it once to stderr.
- Every application has a self-signed certificate: ephemeral (in memory, new at every
  start) or, with ``--cert-dir DIR``, kept in ``DIR`` (made on first use; the folder is
  0700, the key 0600). The password travels encrypted with the server's public key
  (RSA-OAEP) even on an unsigned channel, and clients may ask for a signed and encrypted
  channel (Basic256Sha256).
- Trust is pinning: a :class:`TrustList` holds the peers' own certificates (files named
  directly, and every ``*.der``/``*.pem``/``*.crt`` in trust folders, rescanned at each
  check, so a certificate copied in takes effect without a restart). A peer is trusted
  if its certificate is in the list, byte for byte, and has not expired. Certificates are
  named by their SHA-256 thumbprint (:func:`thumbprint`).
- Nothing here logs, prints (except the generated password, once) or writes a secret
  (the private key goes only into the key file of ``--cert-dir``).
"""

from __future__ import annotations

import datetime
import hashlib
import hmac
import logging
import os
import secrets
import socket
import stat
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast, overload

from sbc.kernel.atomic import atomic_write_with
from sbc.kernel.errors import ConfigError
from sbc.kernel.textfile import read_text

if TYPE_CHECKING:
    from cryptography import x509
    from cryptography.hazmat.primitives.asymmetric import rsa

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
    # A regular file of at most 4 kB: /dev/zero or a FIFO must not fill memory or block.
    text = read_text(p, ConfigError, "--password-file", max_bytes=4096)
    mode = p.stat().st_mode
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


def make_user_manager(credentials: Credentials | None, trust: TrustList | None = None) -> Any:
    """An ``asyncua`` user manager: one user checked in constant time, or (None) anyone.

    Anonymous sessions get no user name and are refused when ``credentials`` is given
    (the server also stops advertising the anonymous token, so this is a second line).
    With ``trust``, the session's secure channel must also be signed with a trusted
    client certificate: asyncua hands over the *channel's* certificate here (its key
    signed the ActivateSession request), so a client cannot present a trusted
    certificate in CreateSession while holding the key of another.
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
            if trust is not None:
                der = _der(certificate)
                if der is None or trust.problem(der) is not None:
                    log.warning(
                        "refused an OPC UA session: its channel is not signed with a trusted "
                        "client certificate"
                    )
                    return None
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


def ephemeral_certificate(
    application_uri: str, host: str, *, server: bool, days: int = 30
) -> tuple[Any, Any]:
    """A fresh RSA-2048 key and self-signed application certificate, in memory only.

    Args:
        application_uri: The application URI (subjectAltName URI, as OPC UA requires).
        host: Host name or IP address for the subjectAltName.
        server: Server (True) or client (False) extended key usage.
        days: Validity.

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
        key, application_uri.rsplit(":", 1)[-1], {}, names, [usage], days=days
    )
    return cert, key


# -- certificates and trust ---------------------------------------------------------------
#: File names of an application's own certificate and key in its ``--cert-dir``.
CERT_FILES = {
    "server": ("server-cert.der", "server-key.pem"),
    "client": ("client-cert.der", "client-key.pem"),
}
#: Validity of a certificate made for ``--cert-dir`` (ephemeral ones: 30 days).
CERT_DAYS = 5 * 365
#: File name endings read from a trust folder.
TRUST_SUFFIXES = (".der", ".pem", ".crt", ".cer")


def thumbprint(der: bytes) -> str:
    """The SHA-256 thumbprint of a DER certificate: 64 hex digits (what messages show)."""
    return hashlib.sha256(der).hexdigest()


def short_thumbprint(der: bytes) -> str:
    """The first 16 hex digits of :func:`thumbprint`, grouped (for one-line messages)."""
    t = thumbprint(der)
    return ":".join(t[i : i + 4] for i in range(0, 16, 4))


@overload
def _der(cert: None) -> None: ...
@overload
def _der(cert: bytes | bytearray | x509.Certificate) -> bytes: ...
def _der(cert: bytes | bytearray | x509.Certificate | None) -> bytes | None:
    """DER bytes of a ``cryptography`` certificate, or of DER bytes themselves."""
    if cert is None:
        return None
    if isinstance(cert, bytes | bytearray):
        return bytes(cert)
    from cryptography.hazmat.primitives import serialization

    return cert.public_bytes(serialization.Encoding.DER)


def _load_certificate(path: Path, flag: str) -> bytes:
    """The DER bytes of the certificate in ``path`` (DER or PEM).

    Raises:
        ConfigError: naming ``flag`` and the file if it is unreadable or no certificate.
    """
    from cryptography import x509

    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{flag}: cannot read {str(path)!r}: {exc.strerror}") from None
    try:
        cert = (
            x509.load_pem_x509_certificate(data)
            if data.lstrip().startswith(b"-----BEGIN")
            else x509.load_der_x509_certificate(data)
        )
    except ValueError:
        raise ConfigError(
            f"{flag}: {str(path)!r} is not an X.509 certificate (DER or PEM)"
        ) from None
    return _der(cert)


def _not_after(cert: Any) -> datetime.datetime:
    when = getattr(cert, "not_valid_after_utc", None)
    if when is None:  # cryptography < 42
        when = cert.not_valid_after.replace(tzinfo=datetime.timezone.utc)
    return when


def describe_certificate(der: bytes) -> str:
    """``CN=..., SHA-256 abcd:...`` for one-line messages."""
    from cryptography import x509

    try:
        subject = x509.load_der_x509_certificate(der).subject.rfc4514_string()
    except ValueError:
        subject = "unreadable certificate"
    return f"{subject}, SHA-256 {short_thumbprint(der)}"


class TrustList:
    """The peers' certificates this application trusts (pinned, self-signed).

    Args:
        files: Certificates named directly (``--server-cert FILE``).
        folders: Trust folders (``--trust-dir DIR``), rescanned at every check.
        flags: How the command line names ``files`` and ``folders`` (for messages).

    Raises:
        ConfigError: for a missing or unreadable file or folder, or a file that holds no
            certificate -- before anything connects.
    """

    def __init__(
        self,
        files: Sequence[str | os.PathLike[str]] = (),
        folders: Sequence[str | os.PathLike[str]] = (),
        *,
        flags: tuple[str, str] = ("--server-cert", "--trust-dir"),
    ) -> None:
        self.flags = flags
        self.files = [Path(f) for f in files]
        self.folders = [Path(d) for d in folders]
        self._pinned = {_load_certificate(f, flags[0]) for f in self.files}
        for folder in self.folders:
            if not folder.is_dir():
                raise ConfigError(f"{flags[1]}: {str(folder)!r} is not a folder")
        self.trusted()  # read every folder once now: a broken file fails here, not later

    def trusted(self) -> set[bytes]:
        """Every trusted certificate (DER), the folders read afresh."""
        certs = set(self._pinned)
        for folder in self.folders:
            try:
                entries = sorted(folder.iterdir())
            except OSError as exc:
                raise ConfigError(
                    f"{self.flags[1]}: cannot read {str(folder)!r}: {exc.strerror}"
                ) from None
            for entry in entries:
                if entry.suffix.lower() in TRUST_SUFFIXES and entry.is_file():
                    certs.add(_load_certificate(entry, self.flags[1]))
        return certs

    def problem(self, der: bytes) -> str | None:
        """None if ``der`` is trusted; else why not (one phrase)."""
        from cryptography import x509

        try:
            trusted = self.trusted()
        except ConfigError as exc:  # a file broke while running: trust nothing new
            log.warning("%s", exc)
            trusted = set(self._pinned)
        if der not in trusted:
            return "not in the trust list"
        try:
            expires = _not_after(x509.load_der_x509_certificate(der))
        except ValueError:
            return "unreadable"
        if expires < datetime.datetime.now(datetime.timezone.utc):
            return f"expired on {expires:%Y-%m-%d}"
        return None

    def where(self) -> str:
        """Where trusted certificates go, for hints (``--trust-dir /x`` or ``--server-cert``)."""
        if self.folders:
            return f"copy it into {self.flags[1]} {self.folders[0]}"
        return f"pass it as {self.flags[0]} FILE"


@dataclass(frozen=True)
class Identity:
    """An application's own certificate and private key.

    Attributes:
        certificate: The ``cryptography`` certificate.
        key: Its private key.
        path: The certificate file (None: ephemeral, in memory only).
    """

    certificate: Any
    key: Any = field(repr=False)
    path: Path | None = None

    @property
    def der(self) -> bytes:
        return _der(self.certificate)

    def describe(self) -> str:
        """``SHA-256 abcd:... (DIR/server-cert.der)`` or ``... (ephemeral)``."""
        where = str(self.path) if self.path is not None else "ephemeral: new at every start"
        return f"SHA-256 {thumbprint(self.der)} ({where})"


def check_cert_dir(path: str | os.PathLike[str] | None, flag: str = "--cert-dir") -> Path | None:
    """``path`` as a folder that exists or can be made (its parent exists).

    Raises:
        ConfigError: if it is a file, or its parent folder does not exist.
    """
    if path is None:
        return None
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"{flag}: {str(folder)!r} is not a folder")
    parent = folder.parent if str(folder.parent) else Path(".")
    if not folder.exists() and not parent.is_dir():
        raise ConfigError(f"{flag}: cannot make {str(folder)!r}: {str(parent)!r} does not exist")
    return folder


def load_identity(
    cert_dir: str | os.PathLike[str] | None,
    role: str,
    application_uri: str,
    host: str,
    flag: str = "--cert-dir",
) -> Identity:
    """The application's certificate: from ``cert_dir`` (made there on first use), or an
    ephemeral one when ``cert_dir`` is None.

    Args:
        cert_dir: The folder, or None.
        role: ``server`` or ``client`` (file names, key usage).
        application_uri: The application URI (subjectAltName URI, as OPC UA requires).
        host: Host name or IP address for the subjectAltName.
        flag: How the command line names ``cert_dir``.

    Raises:
        ConfigError: if the folder cannot be made or written, or holds a certificate
            without its key (or the reverse), or files that do not match.
    """
    from cryptography.hazmat.primitives import serialization

    folder = check_cert_dir(cert_dir, flag)
    if folder is None:
        cert, key = ephemeral_certificate(application_uri, host, server=role == "server")
        return Identity(cert, key)
    cert_name, key_name = CERT_FILES[role]
    cert_path, key_path = folder / cert_name, folder / key_name
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{flag}: cannot make {str(folder)!r}: {exc.strerror}") from None
    if folder.stat().st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        log.warning("certificate folder %s is accessible by group/others (chmod 700 it)", folder)
    have = cert_path.exists(), key_path.exists()
    if have == (True, True):
        from cryptography import x509

        try:
            cert = x509.load_der_x509_certificate(cert_path.read_bytes())
            key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
        except (OSError, ValueError, TypeError) as exc:
            raise ConfigError(
                f"{flag}: cannot load {cert_name}/{key_name} in {folder}: {exc}"
            ) from None
        # SBC's certificates carry RSA keys (ephemeral_certificate; Basic256Sha256 needs
        # them): compared as such, as they always were.
        cert_key = cast("rsa.RSAPublicKey", cert.public_key())
        own_key = cast("rsa.RSAPublicKey", key.public_key())
        if cert_key.public_numbers() != own_key.public_numbers():
            raise ConfigError(f"{flag}: {key_name} in {folder} is not the key of {cert_name}")
        return Identity(cert, key, cert_path)
    if have != (False, False):
        present = cert_name if have[0] else key_name
        raise ConfigError(
            f"{flag}: {folder} holds {present} but not its partner; remove it to make a new pair"
        )
    cert, key = ephemeral_certificate(
        application_uri, host, server=role == "server", days=CERT_DAYS
    )
    pem = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    # The key first (inside the 0700 folder, then 0600): a certificate without its key
    # would be refused at the next start, a key without a certificate likewise.
    atomic_write_with(key_path, lambda fh: fh.write(pem))
    os.chmod(key_path, 0o600)
    atomic_write_with(cert_path, lambda fh: fh.write(_der(cert)))
    log.info("made a certificate in %s", cert_path)
    return Identity(cert, key, cert_path)
