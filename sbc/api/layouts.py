"""Layouts: one written for a product, one checked point by point (``sbc layout``), one
shown in the browser (``sbc view``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sbc.api.cell import DEFAULT_ROBOT, product_and_tls

if TYPE_CHECKING:
    from interfaces.viewer.picture import CellPicture
    from interfaces.viewer.scene import CellScene
    from process_models import ProcessModel
    from process_models.layout import CellLayout
    from process_models.layout_check import LayoutReport, PointReport
    from process_models.layout_init import LayoutDesign
    from sbc.kernel.product import Product


def layout_init(
    product: str | Path | Product | None = None,
    tls: int | None = None,
    *,
    robot: str = DEFAULT_ROBOT,
    out: str | Path | None = None,
) -> LayoutDesign:
    """A layout for a product: parts sized from its rules, belt and station placed in
    the robot's reach until every taught point is reachable and clear and every
    Pick&Place plans in the most crowded cell the product can meet.

    Args:
        product: The product (None: the paper's module; a TOML file; a Product).
        tls: Transfer locations c (None: the product file's).
        robot: ``"panda"``, ``"ur5"`` or a robot TOML.
        out: Write the commented layout TOML here (atomically), or None.

    Returns:
        The design (:class:`process_models.layout_init.LayoutDesign`): where belt,
        station and parts go, ``.report`` (the check of the chosen candidate) and
        ``.tried`` (the candidates rejected before it).

    Raises:
        CellError: if no candidate place works for this robot.
    """
    from process_models import load_robot
    from process_models.layout_init import design_layout, layout_toml
    from sbc.kernel.atomic import atomic_write_text

    prod, c = product_and_tls(product, tls)
    design = design_layout(prod, c, load_robot(robot))
    if out is not None:
        atomic_write_text(Path(out), layout_toml(design))
    return design


def layout_check(
    layout: str | Path | CellLayout | None,
    product: str | Path | Product | None = None,
    tls: int | None = None,
    *,
    robot: str = DEFAULT_ROBOT,
) -> LayoutReport:
    """Check every taught point of a layout: reachable by IK, clear of the cell by the
    margin the planner applies, and every approach move free.

    Args:
        layout: The layout TOML (None: the built-in layout) or a loaded layout.
        product: The product (None: the paper's module; a TOML file; a Product).
        tls: Transfer locations c (None: the layout's, else the product file's).
        robot: ``"panda"``, ``"ur5"`` or a robot TOML.

    Returns:
        The report: ``.ok``, ``.problems``, ``.points``, ``.summary()``.
    """
    from process_models import load_layout, load_robot
    from process_models.layout import CellLayout
    from process_models.layout_check import check_layout

    if isinstance(layout, CellLayout):
        prod, _ = product_and_tls(product, layout.tls)
        return check_layout(prod, layout, load_robot(robot))
    prod, c = product_and_tls(product, tls, layout=layout)
    return check_layout(prod, load_layout(layout, prod, c), load_robot(robot))


@dataclass
class LayoutView:
    """A layout served in the browser (:func:`view`): ``url``, the layout ``report``;
    serving stops at :meth:`close` (or the end of a ``with`` block)."""

    scene: CellScene
    report: LayoutReport
    status: str

    @property
    def url(self) -> str:
        """Where the browser finds the view."""
        return self.scene.url

    def close(self) -> None:
        """Stop serving."""
        self.scene.close()

    def __enter__(self) -> LayoutView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def view(
    layout: str | Path | None = None,
    product: str | Path | Product | None = None,
    tls: int | None = None,
    *,
    robot: str = DEFAULT_ROBOT,
    host: str | None = None,
    port: int | None = None,
) -> LayoutView:
    """Serve a layout and its taught points as a 3D view in the browser (extra ``view``).

    The cell (table, belt, station, obstacles), the robot at home and the finished
    product at the station; every taught point the cell uses is marked, green if it is
    reachable and clear, red and named if not; choosing one in the panel puts the robot
    there with the part it grasps or places.

    Args:
        layout: The layout TOML (None: the built-in layout).
        product: The product (None: the paper's module; a TOML file; a Product).
        tls: Transfer locations c (None: the product file's).
        robot: ``"panda"``, ``"ur5"`` or a robot TOML.
        host: Address to listen on (None: this machine only).
        port: Port (None: the viewer's default; 0: any free port).

    Raises:
        ConfigError: without the ``view`` extra, or for a bad host or port.
    """
    from interfaces.viewer import DEFAULT_HOST, DEFAULT_PORT, require_viser
    from interfaces.viewer.picture import CellPicture
    from interfaces.viewer.scene import CellScene, TaughtPointView, check_host, check_port
    from process_models import ProcessModel, load_layout, load_robot
    from process_models.layout_check import check_process_model

    require_viser()
    host = check_host(DEFAULT_HOST if host is None else host, "host")
    port = check_port(DEFAULT_PORT if port is None else port, "port")
    prod, c = product_and_tls(product, tls, layout=layout)
    pm = ProcessModel(prod, load_layout(layout, prod, c), load_robot(robot), teach=False)
    report = check_process_model(pm)
    cell, robot_spec = pm.cell_spec(), pm.robot_spec()
    n = prod.n_parts
    title = f"{layout or 'built-in layout'} ({prod.name}, {c} TLs, {robot_spec.name})"
    motion = pm.motion_model()
    scene = CellScene(cell, robot_spec, n, motion, host=host, port=port, title=title)
    try:
        picture = CellPicture(cell, robot_spec, n, motion)
        picture.mounted = tuple(range(1, n + 1))  # the finished product: what it is for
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

        def select(point: TaughtPointView) -> None:
            _show_point(picture, pm, where[point.name], n)
            scene.draw(picture, {**panel, "point": point.name, "note": point.note})

        scene.show_taught_points(points, select)
        scene.draw(picture, panel)
    except BaseException:
        scene.close()
        raise
    return LayoutView(scene, report, status)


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
