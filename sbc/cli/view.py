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
from typing import TYPE_CHECKING, Any

from sbc.cli._common import add_product_args, product_and_tls
from sbc.cli._view import add_view_arguments, check_view_arguments

if TYPE_CHECKING:
    from interfaces.viewer.picture import CellPicture
    from process_models import ProcessModel
    from process_models.layout_check import PointReport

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
    from interfaces.viewer.picture import CellPicture
    from interfaces.viewer.scene import TaughtPointView
    from process_models import ProcessModel, load_layout, load_robot
    from process_models.layout_check import check_process_model
    from sbc.cli._view import hold, say, start_scene

    product, tls = product_and_tls(args, layout=args.layout)
    layout = load_layout(args.layout, product, tls)
    pm = ProcessModel(product, layout, load_robot(args.robot), teach=False)
    report = check_process_model(pm)
    cell, robot = pm.cell_spec(), pm.robot_spec()
    n = product.n_parts
    title = f"{args.layout or 'built-in layout'} ({product.name}, {tls} TLs, {robot.name})"
    scene = start_scene(args, cell, robot, n, title)
    try:
        picture = CellPicture(cell, robot, n)
        # The finished product at the station: what the layout is for.
        picture.mounted = tuple(range(1, n + 1))
        problems = report.problems
        status = (
            f"all {len(report.points)} taught points reachable and clear"
            if not problems
            else f"{len(problems)} of {len(report.points)} taught points not usable"
        )
        panel: dict[str, Any] = {"title": title, "status": status}
        if problems:
            panel["note"] = f"{problems[0].name}: {problems[0].reason}"
        points = [
            TaughtPointView(
                p.name,
                None if p.q is None else tuple(float(x) for x in p.q),
                p.pose,
                p.ok,
                p.reason or f"clearance {p.clearance_m * 1000:.1f} mm",
                p.part,
            )
            for p in report.points
        ]
        where = {p.name: p for p in report.points}

        def select(view: TaughtPointView) -> None:
            _show_point(picture, pm, where[view.name], n)
            scene.draw(picture, {**panel, "point": view.name, "note": view.note})

        scene.show_taught_points(points, select)
        scene.draw(picture, panel)
        say(args, status)
        hold(args, scene, "layout shown")
    finally:
        scene.close()
    return {**report.summary(), "url": scene.url}


def _show_point(picture: CellPicture, pm: ProcessModel, point: PointReport, n: int) -> None:
    """The robot at ``point`` with the part it serves: on its TL, or in the gripper
    above the parts mounted before it."""
    import numpy as np

    from interfaces._cell import pose

    lay = pm.layout
    picture.reset()
    if point.q is not None:
        picture.set_joints(point.q)
    part = point.part
    if point.tl and part:
        picture.belt = tuple(part if k == point.tl else 0 for k in range(1, lay.tls + 1))
        picture.mounted = ()
    elif part:
        order = lay.mount_order
        picture.mounted = tuple(sorted(order[: order.index(part)]))
        picture.held = part
        picture.closed = True
        picture.held_offset = np.linalg.inv(lay.mount_pose(part)) @ pose(
            lay.mount_part_center_m(part)
        )
    else:
        picture.mounted = tuple(range(1, n + 1))
