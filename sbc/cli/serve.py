"""``sbc serve``: a virtual robot controller -- a backend behind an OPC UA server.

The server exposes the cell (robot, gripper, belt, assembly station, clock) through the
information model of :mod:`interfaces.opcua.model` until Ctrl-C or SIGTERM; ``sbc run
--interface opcua`` (or any OPC UA client) drives it. It listens on 127.0.0.1 unless
``--endpoint`` says otherwise and, unless ``--insecure``, admits one user with a
password from ``SBC_OPCUA_PASSWORD`` or ``--password-file`` (none given: a random one,
printed once to stderr). See ``docs/opcua.md``.

Stopping, as systemd expects of a service: the first SIGTERM or SIGINT stops gracefully
(the running motion is aborted, clients get ``BadShutdown``, the backend closes; exit 0
with the usual summary); if that takes longer than :data:`~interfaces.opcua.server.
STOP_GRACE_S`, or a second signal comes, the process exits at once with
:data:`EXIT_FORCED`, whatever the backend is doing.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import sys
import threading
from collections.abc import Callable
from types import ModuleType
from typing import TYPE_CHECKING, Any

from sbc.cli._common import add_product_args, product_and_tls
from sbc.cli._view import add_view_arguments, check_view_arguments
from sbc.kernel.errors import ConfigError

if TYPE_CHECKING:
    from interfaces.opcua.security import Credentials
    from interfaces.viewer.scene import CellScene
    from process_models import ProcessModel
    from sbc.kernel.contracts import Interface

HELP = "serve a cell backend as an OPC UA robot controller (virtual controller)"

#: Exit code of a forced stop: the graceful stop did not finish in time (a backend stuck
#: in a call) or a second SIGTERM/SIGINT came (3 is ``sbc run``'s "not assembled").
EXIT_FORCED = 4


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
    # c: the product file's [cell] tls, else 3 (sbc.DEFAULT_TLS), as on every command.
    add_product_args(p)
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
    p.add_argument(
        "--cert-dir",
        metavar="DIR",
        help="keep the server's certificate and key here (made on first start), so clients "
        "can trust it; default: an ephemeral certificate, new at every start",
    )
    p.add_argument(
        "--trust-dir",
        metavar="DIR",
        help="folder of trusted client certificates; given, only signed+encrypted channels "
        "with one of them are accepted",
    )
    p.add_argument("--gui", action="store_true", help="open the PyBullet GUI (needs a display)")
    add_view_arguments(p)


def execute(args: argparse.Namespace) -> dict[str, Any]:
    """Serve until interrupted; returns what was served.

    Raises:
        SBCError subclasses for bad flags, a missing extra, a busy port or a backend that
        cannot start.
    """
    from interfaces.opcua import model as m

    m.require_asyncua()
    from interfaces.opcua.security import server_credentials
    from process_models import ProcessModel
    from sbc.kernel.feed import check_seed

    # Every flag is checked before anything starts (a seed that does not fit the model's
    # Int64 would otherwise surface as an internal error in every client).
    seed = check_seed(args.seed, "--seed")
    if args.interface == "opcua":
        raise ConfigError("--interface: serve a cell backend (pybullet, kinematic), not opcua")
    if args.gui and args.interface != "pybullet":
        raise ConfigError("--gui: only the pybullet interface has a GUI")
    check_view_arguments(args)
    host, _ = m.parse_endpoint(args.endpoint)
    if args.insecure and (args.user or args.password_file):
        raise ConfigError("--insecure accepts anyone; drop --user/--password-file")
    credentials = None if args.insecure else server_credentials(args.user, args.password_file)

    product, tls = product_and_tls(args, layout=getattr(args, "layout", None))
    pm = ProcessModel.create(product, tls, robot=args.robot, layout_path=args.layout)
    scene, wrap = _view(args, pm) if args.view else (None, None)
    try:
        return _serve(args, m, pm, tls, seed, host, credentials, scene, wrap)
    finally:
        if scene is not None:
            scene.close()


def _view(
    args: argparse.Namespace, pm: ProcessModel
) -> tuple[CellScene, Callable[[Interface], Interface]]:
    """The 3D view of the served cell: a scene, and the wrapper that feeds it."""
    from interfaces.viewer.observer import ViewedInterface
    from sbc.cli._view import start_scene

    n = pm.product.n_parts
    cell, robot = pm.cell_spec(), pm.robot_spec()
    title = f"{pm.product.name}: served {args.interface} cell"
    scene = start_scene(args, cell, robot, pm.motion_model(), n, title)

    def wrap(backend: Interface) -> Interface:
        return ViewedInterface(backend, scene, n, args.view_speed, state_of=pm.state_vector)

    return scene, wrap


def _serve(
    args: argparse.Namespace,
    m: ModuleType,
    pm: ProcessModel,
    tls: int,
    seed: int,
    host: str,
    credentials: Credentials | None,
    scene: CellScene | None,
    wrap: Callable[[Interface], Interface] | None,
) -> dict[str, Any]:
    from interfaces.opcua.server import STOP_GRACE_S, CellServer, serve

    server = CellServer(
        args.interface,
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
        seed=seed,
        endpoint=args.endpoint,
        credentials=credentials,
        backend_options={"gui": True} if args.gui else {},
        cert_dir=args.cert_dir,
        trust_dir=args.trust_dir,
        wrap_backend=wrap,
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
            from interfaces.viewer.scene import is_loopback

            if not is_loopback(host):
                _say(f"warning: --insecure on {host}, reachable beyond this machine")
        assert server.identity is not None
        _say(f"server certificate {server.identity.describe()}")
        if server.trust is not None:
            _say(f"clients need --security sign-encrypt and a certificate in {args.trust_dir}")
        who = "no login" if credentials is None else f"user {credentials.user!r}"
        _say(
            f"listening on {server.endpoint} ({args.interface} cell, {tls} TLs, robot "
            f"{pm.robot.name}, seed {seed}; {who}; Ctrl-C stops)"
        )

    disarm = _Disarm()

    async def main() -> bool:
        stop = asyncio.Event()
        _install_stop_signals(asyncio.get_running_loop(), stop, STOP_GRACE_S, disarm)
        return await serve(server, stop, on_ready)

    try:
        clean = asyncio.run(main())
    finally:
        disarm()
    if not clean:
        _force_exit("the backend did not stop in time; stopped by force")
    _say("stopped")
    return {
        "endpoint": server.endpoint,
        "interface": args.interface,
        "calls": server.calls,
        "seed": server.seed,
    }


class _Disarm:
    """Undo :func:`_install_stop_signals` once the server has stopped: the deadline
    timer, the alarm and the signal handlers."""

    def __init__(self) -> None:
        self.timer: threading.Timer | None = None
        self.previous: dict[int, Any] = {}

    def __call__(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
        if self.previous and hasattr(signal, "alarm"):
            signal.alarm(0)
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        self.previous = {}


def _install_stop_signals(
    loop: asyncio.AbstractEventLoop, stop: asyncio.Event, grace_s: float, disarm: _Disarm
) -> None:
    """SIGTERM/SIGINT: the first stops gracefully, with a deadline; a second at once.

    Plain ``signal.signal`` handlers, not the event loop's: they run in the main thread
    between any two bytecodes, so they work whatever the loop is waiting for. The
    deadline is a daemon timer thread (it needs no event loop), backed by ``alarm()``,
    whose default action ends the process even if no Python code can run any more.
    """
    if threading.current_thread() is not threading.main_thread():
        return  # signals reach only the main thread; an embedding caller stops us itself

    def on_signal(signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        if stop.is_set():
            _force_exit(f"second {name}: stopped at once")
        _say(f"{name}: stopping (at most {grace_s:g} s)")
        disarm.timer = threading.Timer(
            grace_s, _force_exit, (f"not stopped {grace_s:g} s after {name}; stopped by force",)
        )
        disarm.timer.daemon = True
        disarm.timer.start()
        if hasattr(signal, "alarm"):
            signal.alarm(int(grace_s) + 2)
        loop.call_soon_threadsafe(stop.set)

    for sig in (signal.SIGINT, signal.SIGTERM):
        disarm.previous[sig] = signal.signal(sig, on_signal)


def _force_exit(message: str) -> None:
    """Exit now with :data:`EXIT_FORCED` (no cleanup: whatever hangs stays hung)."""
    _say(message)
    os._exit(EXIT_FORCED)


def _say(message: str) -> None:
    sys.stderr.write(f"sbc serve: {message}\n")
    sys.stderr.flush()
