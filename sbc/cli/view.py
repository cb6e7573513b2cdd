"""``sbc view [LAYOUT]``: a layout and its taught points in the browser, no control model.

Shows the cell of a layout (table, belt, station, obstacles), the robot at home and the
finished product at the station, and marks every taught point the cell uses -- above
and at each TL, above and at each part's mount pose, the approach waypoints between --
with a small frame: green if reachable and clear, red (and named) if not. Choosing a
point in the panel puts the robot there, with the part it grasps or places. Serves
until Ctrl-C, then prints the layout check's figures.
"""

from __future__ import annotations

import argparse
from typing import Any

from sbc.cli._common import add_product_args, product_and_tls
from sbc.cli._view import add_view_arguments, check_view_arguments

HELP = "show a layout and its taught points in a 3D view in the browser"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``sbc view``."""
    p.add_argument("layout", nargs="?", help="layout TOML (default: the built-in layout)")
    add_product_args(p)
    p.add_argument("--robot", default="panda", help="robot: panda, ur5 or a robot TOML file")
    add_view_arguments(p, optional=False)


def execute(args: argparse.Namespace) -> dict[str, Any]:
    """Serve the view until Ctrl-C; returns the layout check's figures.

    Raises:
        SBCError subclasses for bad flags or files, a missing extra or a busy address.
    """
    check_view_arguments(args, optional=False)
    from interfaces.viewer.scene import is_loopback
    from sbc.api.layouts import view
    from sbc.cli._view import hold, say

    product, tls = product_and_tls(args, layout=args.layout)
    shown = view(args.layout, product, tls, robot=args.robot, host=args.view_host,
                 port=args.view_port)  # fmt: skip
    try:
        moved = (
            f" (port {args.view_port} was taken)"
            if args.view_port not in (0, shown.scene.port)
            else ""
        )
        say(args, f"3D view on {shown.url}{moved}")
        if not is_loopback(args.view_host):
            say(args, f"warning: --view-host {args.view_host}: the view is reachable beyond "
                "this machine")  # fmt: skip
        say(args, shown.status)
        hold(args, shown.scene, "layout shown")
    finally:
        shown.close()
    return {**shown.report.summary(), "url": shown.url}
