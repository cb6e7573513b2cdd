"""``sbc serve``: a virtual robot controller -- a backend behind an OPC UA server.

The server exposes the cell (robot, gripper, belt, assembly station, clock) through the
information model of :mod:`interfaces.opcua.model` until Ctrl-C or SIGTERM; ``sbc run
--interface opcua`` (or any OPC UA client) drives it. It listens on 127.0.0.1 unless
``--endpoint`` says otherwise and, unless ``--insecure``, admits one user with a
password from ``SBC_OPCUA_PASSWORD`` or ``--password-file`` (none given: a random one,
printed once to stderr). See ``docs/opcua.md``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ipaddress
import signal
import sys
from typing import Any

from sbc.errors import ConfigError

HELP = "serve a cell backend as an OPC UA robot controller (virtual controller)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``sbc serve``."""
    from interfaces.opcua.model import DEFAULT_ENDPOINT

    p.add_argument(
        "--interface",
        default="pybullet",
        help="backend to serve: pybullet (default), kinematic, or a plugin",
    )
    p.add_argument(
        "--endpoint",
        default=DEFAULT_ENDPOINT,
        help=f"opc.tcp://HOST:PORT to listen on (default {DEFAULT_ENDPOINT}; port 0: any free)",
    )
    p.add_argument("--product", metavar="FILE", help="product TOML (default: the paper's module)")
    p.add_argument(
        "--tls",
        type=int,
        metavar="C",
        help="transfer locations c (default: the product file's [cell] tls, else 3)",
    )
    p.add_argument("--robot", default="panda", help="robot: panda, ur5 or a URDF path")
    p.add_argument("--layout", default=None, help="cell layout TOML (default: built-in)")
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the belt's part feed until a client resets"
    )
    p.add_argument(
        "--user", help="the user name clients log in with (default $SBC_OPCUA_USER, else sbc)"
    )
    p.add_argument(
        "--password-file",
        metavar="FILE",
        help="file whose first line is the password (default $SBC_OPCUA_PASSWORD, else a "
        "random one printed once)",
    )
    p.add_argument(
        "--insecure",
        action="store_true",
        help="accept any client, anonymous included (no password)",
    )
    p.add_argument("--gui", action="store_true", help="open the PyBullet GUI (needs a display)")


def execute(args: argparse.Namespace) -> dict[str, Any]:
    """Serve until interrupted; returns what was served.

    Raises:
        SBCError subclasses for bad flags, a missing extra, a busy port or a backend that
        cannot start.
    """
    from interfaces.opcua import model as m

    m.require_asyncua()
    from interfaces.opcua.security import server_credentials
    from interfaces.opcua.server import CellServer, serve
    from process_models import ProcessModel
    from sbc.product import load_product, validate_tls

    if args.seed < 0:
        raise ConfigError(f"--seed: expected a non-negative integer, got {args.seed}")
    if args.interface == "opcua":
        raise ConfigError("--interface: serve a cell backend (pybullet, kinematic), not opcua")
    if args.gui and args.interface != "pybullet":
        raise ConfigError("--gui: only the pybullet interface has a GUI")
    host, _ = m.parse_endpoint(args.endpoint)
    if args.insecure and (args.user or args.password_file):
        raise ConfigError("--insecure accepts anyone; drop --user/--password-file")
    credentials = None if args.insecure else server_credentials(args.user, args.password_file)

    product, cell = load_product(args.product)
    if args.tls is not None:
        tls = validate_tls(args.tls, "--tls")
    else:
        # The paper's three-TL cell, like 'sbc demo' and a control model from
        # 'sbc learn --tls 3'; a product file's own [cell] wins.
        tls = cell.tls if cell is not None and args.product is not None else 3
    pm = ProcessModel.create(product, tls, robot=args.robot, layout_path=args.layout)
    server = CellServer(
        args.interface,
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        seed=args.seed,
        endpoint=args.endpoint,
        credentials=credentials,
        backend_options={"gui": True} if args.gui else {},
    )

    def on_ready() -> None:
        if credentials is not None and credentials.generated:
            # The one place a secret is ever shown: the operator's terminal, once.
            _say(
                f"generated a password for user {credentials.user!r} (shown once; clients "
                f"take it from SBC_OPCUA_PASSWORD): {credentials.password}"
            )
        if credentials is None:
            _say("warning: --insecure: any client can drive this cell, anonymous included")
            if not _loopback(host):
                _say(f"warning: --insecure on {host}, reachable beyond this machine")
        who = "no login" if credentials is None else f"user {credentials.user!r}"
        _say(
            f"listening on {server.endpoint} ({args.interface} cell, {tls} TLs, robot "
            f"{pm.robot.name}, seed {args.seed}; {who}; Ctrl-C stops)"
        )

    async def main() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            # Not available off the main thread or on Windows: Ctrl-C still interrupts.
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, stop.set)
        await serve(server, stop, on_ready)

    asyncio.run(main())
    _say("stopped")
    return {
        "endpoint": server.endpoint,
        "interface": args.interface,
        "calls": server.calls,
        "seed": server.seed,
    }


def _say(message: str) -> None:
    sys.stderr.write(f"sbc serve: {message}\n")
    sys.stderr.flush()


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
