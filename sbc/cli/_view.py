"""The viewer's flags and life cycle, shared by ``sbc run --view``, ``sbc serve --view``
and ``sbc view``.

viser is imported only here, inside the functions, and only when a viewer is asked for:
every other command (and these without ``--view``) runs without the extra installed.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from interfaces.viewer import DEFAULT_HOST, DEFAULT_PORT

if TYPE_CHECKING:
    from interfaces.viewer.scene import CellScene
    from sbc.kernel.contracts import CellSpec, MotionModel, RobotSpec


def add_view_arguments(p: argparse.ArgumentParser, *, optional: bool = True) -> None:
    """``--view`` (when ``optional``), ``--view-host``, ``--view-port``, ``--view-speed``."""
    g = p.add_argument_group("3D view in the browser (extra 'view')")
    if optional:
        g.add_argument(
            "--view",
            action="store_true",
            help=f"serve a live 3D view of the cell on http://{DEFAULT_HOST}:{DEFAULT_PORT}",
        )
    g.add_argument(
        "--view-host",
        default=DEFAULT_HOST,
        metavar="HOST",
        help=f"address the view listens on (default {DEFAULT_HOST}: this machine only)",
    )
    g.add_argument(
        "--view-port",
        type=int,
        default=DEFAULT_PORT,
        metavar="PORT",
        help=f"port of the view (default {DEFAULT_PORT}; 0: any free port)",
    )
    if optional:
        g.add_argument(
            "--view-speed",
            type=float,
            default=1.0,
            metavar="X",
            help="playback speed, a multiple of real time (default 1; the run waits for "
            "the view; 0: no animation, the run is not slowed down)",
        )


def check_view_arguments(args: argparse.Namespace, *, optional: bool = True) -> None:
    """Check the view flags before anything is built (and refuse them without --view).

    Raises:
        ConfigError: naming the flag and the value.
    """
    from sbc.kernel.errors import ConfigError

    wanted = getattr(args, "view", True)
    given = [
        flag
        for flag, key, default in (
            ("--view-host", "view_host", DEFAULT_HOST),
            ("--view-port", "view_port", DEFAULT_PORT),
            ("--view-speed", "view_speed", 1.0),
        )
        if getattr(args, key, default) != default
    ]
    if optional and not wanted:
        if given:
            raise ConfigError(f"{', '.join(given)}: only with --view")
        return
    from interfaces.viewer import require_viser

    require_viser()
    from interfaces.viewer.player import check_speed
    from interfaces.viewer.scene import check_host, check_port

    check_host(args.view_host)
    check_port(args.view_port)
    if optional:
        check_speed(args.view_speed)


def start_scene(
    args: argparse.Namespace,
    cell: CellSpec,
    robot: RobotSpec,
    motion: MotionModel,
    n_parts: int,
    title: str,
) -> CellScene:
    """Start the viser server and build the cell; tells the user where it is."""
    from interfaces.viewer.scene import CellScene, is_loopback

    scene = CellScene(
        cell, robot, n_parts, motion, host=args.view_host, port=args.view_port, title=title
    )
    moved = f" (port {args.view_port} was taken)" if args.view_port not in (0, scene.port) else ""
    say(args, f"3D view on {scene.url}{moved}")
    if not is_loopback(args.view_host):
        say(
            args,
            f"warning: --view-host {args.view_host}: the view is reachable beyond this machine",
        )
    return scene


def hold(args: argparse.Namespace, scene: CellScene, what: str) -> None:
    """Keep serving ``scene`` until Ctrl-C (SIGINT) or SIGTERM; then return normally."""
    say(args, f"{what}; the view stays on {scene.url} until Ctrl-C")
    with interruptible():
        try:
            while True:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """SIGINT and SIGTERM raise KeyboardInterrupt in the main thread meanwhile, also
    where the process was started with SIGINT ignored (in the background of a shell)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def say(args: argparse.Namespace, message: str) -> None:
    """One line on standard error (standard output keeps the results)."""
    sys.stderr.write(f"sbc {getattr(args, 'command', 'run')}: {message}\n")
    sys.stderr.flush()
