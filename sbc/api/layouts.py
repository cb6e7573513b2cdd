"""Layouts: one written for a product, one checked point by point (``sbc layout``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from sbc.api.cell import DEFAULT_ROBOT, product_and_tls

if TYPE_CHECKING:
    from process_models.layout_check import LayoutReport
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
    layout: str | Path | None,
    product: str | Path | Product | None = None,
    tls: int | None = None,
    *,
    robot: str = DEFAULT_ROBOT,
) -> LayoutReport:
    """Check every taught point of a layout: reachable by IK, clear of the cell by the
    margin the planner applies, and every approach move free.

    Args:
        layout: The layout TOML (None: the built-in layout).
        product: The product (None: the paper's module; a TOML file; a Product).
        tls: Transfer locations c (None: the product file's).
        robot: ``"panda"``, ``"ur5"`` or a robot TOML.

    Returns:
        The report: ``.ok``, ``.problems``, ``.points``, ``.summary()``.
    """
    from process_models import load_layout, load_robot
    from process_models.layout_check import check_layout

    prod, c = product_and_tls(product, tls)
    return check_layout(prod, load_layout(layout, prod, c), load_robot(robot))
