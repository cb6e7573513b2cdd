"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import math
from typing import Any

from sbc.errors import ConfigError
from sbc.product import Product, load_product, validate_tls


def add_product_args(p: argparse.ArgumentParser, tls_required: bool = False) -> None:
    """``--product FILE`` and ``--tls C``."""
    p.add_argument("--product", metavar="FILE", help="product TOML (default: the paper's module)")
    p.add_argument(
        "--tls",
        type=int,
        required=tls_required,
        metavar="C",
        help="transfer locations c (default: the product file's [cell] tls, else 1)",
    )


def product_and_tls(args: argparse.Namespace) -> tuple[Product, int]:
    """The product and c the arguments ask for."""
    product, cell = load_product(args.product)
    if args.tls is not None:
        tls = validate_tls(args.tls, "--tls")
    else:
        tls = cell.tls if cell is not None and args.product is not None else 1
    return product, tls


def positive(name: str, value: Any) -> int:
    """Check a positive integer argument."""
    if value is None or value < 1:
        raise ConfigError(f"{name}: expected a positive integer, got {value}")
    return int(value)


def non_negative(name: str, value: Any) -> int:
    """Check a non-negative integer argument (seeds)."""
    if value is None or value < 0:
        raise ConfigError(f"{name}: expected a non-negative integer, got {value}")
    return int(value)


def gap(mean_cycles: float, optimum: float | None) -> float | str:
    """Relative gap of a mean to the optimum; "n/a" when there is no optimum or no mean."""
    if optimum is None or math.isnan(mean_cycles) or optimum <= 0:
        return "n/a"
    return mean_cycles / optimum - 1.0


def progress_bar(total: int, desc: str):  # noqa: ANN201
    """A tqdm bar on stderr (hidden when stderr is not a terminal)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="ep", unit_scale=True, disable=None, leave=False)
