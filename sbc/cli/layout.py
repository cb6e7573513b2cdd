"""``sbc layout init|check``: a layout written from a product, and a layout checked point
by point.

``sbc layout init --product P --tls C [--robot R] --out L.toml`` sizes the parts from the
product's precedence rules and places the belt and the station within the robot's reach,
trying candidate places until every taught point is reachable and clear and every
Pick&Place plans in the most crowded cell it can meet
(:mod:`process_models.layout_init`); the file is commented like the examples.

``sbc layout check L.toml [--product P] [--tls C] [--robot R]`` prints one line per
taught point (reachable, clearance, verdict), then the figures; exit code 3 when a
point is not usable, and ``first_problem`` names it and why.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from sbc.cli._common import (
    CommandResult,
    Stages,
    add_product_args,
    product_and_tls,
    with_references,
)

HELP = "write a layout for a product (init) or check a layout's taught points (check)"

#: Exit code of a check that found a taught point the cell cannot use.
EXIT_NOT_USABLE = 3


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Subcommands ``init`` and ``check``."""
    sub = p.add_subparsers(dest="layout_command", required=True, parser_class=type(p))
    init = sub.add_parser("init", help="write a layout for a product, checked by IK and planning")
    init.add_argument("--out", required=True, metavar="L.toml", help="the layout file to write")
    check = sub.add_parser("check", help="reachability and clearance of every taught point")
    check.add_argument("layout", help="layout TOML")
    check.add_argument("--table", action="store_true", help="print every taught point")
    for q in (init, check):
        add_product_args(q)
        q.add_argument("--robot", default="panda", help="robot: panda, ur5 or a robot TOML file")


def execute(args: argparse.Namespace) -> dict[str, Any]:
    """Write or check a layout.

    Raises:
        SBCError subclasses for bad flags or files; CellError if no layout is found.
    """
    from sbc.api.layouts import layout_check, layout_init
    from sbc.kernel.atomic import Outputs

    robot_file = args.robot if args.robot.endswith(".toml") else None
    if args.layout_command == "init":
        from process_models.layout_init import design_summary, layout_toml

        outs = Outputs(with_references([("--product", args.product), ("--robot", robot_file)]))
        out = outs.add("--out", args.out)
        product, tls = product_and_tls(args)
        Stages("layout init", 1)(
            f"searching a layout for {product.name!r} on {tls} TLs (every taught point by IK, "
            "every Pick&Place planned)"
        )
        design = layout_init(product, tls, robot=args.robot)
        with outs.commit() as stage:
            stage.text(out, layout_toml(design))
        return {**design_summary(design), "out": str(out)}

    from process_models import load_layout
    from process_models.layout_init import table_rows

    product, tls = product_and_tls(args, layout=args.layout)
    layout = load_layout(args.layout, product, tls)  # a bad file: refused before the work
    Stages("layout check", 1)(f"checking the taught points of {tls} TLs and the station")
    report = layout_check(layout, product, robot=args.robot)
    rows = table_rows(report)
    if args.table:
        sys.stdout.write("\n".join(rows) + "\n")
    elif not report.ok:
        # Without --table, the points that fail (the header first).
        sys.stdout.write(
            "\n".join(
                [rows[0], *(r for r, p in zip(rows[1:], report.points, strict=True) if not p.ok)]
            )
            + "\n"
        )
    return CommandResult(report.summary(), exit_code=0 if report.ok else EXIT_NOT_USABLE)
