"""Endpoints of the OPC UA cell controller: ``opc.tcp://HOST:PORT`` parsed
(:func:`parse_endpoint`) and formatted (:func:`format_endpoint`). Re-exported by
:mod:`interfaces.opcua.model`.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from sbc.kernel.errors import ConfigError

#: Where ``sbc serve`` listens and ``--interface opcua`` connects unless told otherwise.
DEFAULT_ENDPOINT = "opc.tcp://127.0.0.1:4840"
#: The port OPC UA registered with IANA (used when an endpoint names none).
DEFAULT_PORT = 4840


def parse_endpoint(url: str) -> tuple[str, int]:
    """Host and port of an ``opc.tcp://HOST[:PORT][/path]`` endpoint.

    Raises:
        ConfigError: for another scheme, no host, a bad port, or credentials in the URL
            (they would show in process lists and logs; use the environment instead).
    """
    if not isinstance(url, str) or not url:
        raise ConfigError(f"--endpoint: expected opc.tcp://HOST:PORT, got {url!r}")
    parts = urlsplit(url)
    if parts.scheme != "opc.tcp":
        raise ConfigError(f"--endpoint: expected an opc.tcp://HOST:PORT URL, got {url!r}")
    if "@" in parts.netloc:
        # Never echo the URL here: it holds the secret.
        raise ConfigError(
            "--endpoint: credentials in the URL are refused; use --user and "
            "SBC_OPCUA_PASSWORD or --password-file"
        )
    try:
        port = parts.port
    except ValueError:
        raise ConfigError(f"--endpoint: bad port in {url!r}") from None
    if not parts.hostname:
        raise ConfigError(f"--endpoint: no host in {url!r}")
    return parts.hostname, DEFAULT_PORT if port is None else port


def format_endpoint(host: str, port: int) -> str:
    """``opc.tcp://host:port`` (IPv6 hosts in brackets)."""
    return f"opc.tcp://[{host}]:{port}" if ":" in host else f"opc.tcp://{host}:{port}"
