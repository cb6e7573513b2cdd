"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING, Any

from sbc.errors import ConfigError
from sbc.feed import check_seed

if TYPE_CHECKING:
    from learning.exact import ExactEvaluation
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


#: Largest counts the commands accept (far beyond use, well inside 64-bit arithmetic).
MAX_EPISODES = 10**12
MAX_RUN_CYCLES = 10**7


class CommandResult(dict):
    """A command's result mapping, with the process exit code it asks for."""

    def __init__(self, values: dict[str, Any], exit_code: int = 0) -> None:
        super().__init__(values)
        self.exit_code = exit_code


def bounded(name: str, value: Any, high: int, low: int = 1) -> int:
    """Check an integer argument in ``low..high``."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(f"{name}: expected an integer {low}..{high:,}, got {value}")
    return int(value)


def positive(name: str, value: Any) -> int:
    """Check a positive integer argument (at most :data:`MAX_EPISODES`)."""
    return bounded(name, value, MAX_EPISODES)


def non_negative(name: str, value: Any) -> int:
    """Check a seed argument: an integer 0..2^63-1."""
    return check_seed(value, name)


def exact_figures(ev: ExactEvaluation, optimum: float | None) -> dict[str, Any]:
    """The figures of merit every command prints for a strategy, from one exact
    evaluation, so that the same strategy shows the same numbers everywhere."""
    g = ev.gap(optimum)
    return {
        "success_probability": ev.success_probability,
        "mean_cycles": ev.mean_cycles if math.isfinite(ev.mean_cycles) else "n/a",
        "optimal_mean_cycles": "n/a" if optimum is None else optimum,
        # No gap for a strategy that can fail: its conditional mean says nothing.
        "gap": "n/a" if g is None else g,
    }


def exact_record(ev: ExactEvaluation) -> dict[str, Any]:
    """An exact evaluation as a control model's metadata records it."""
    return {
        "method": "exact",
        "max_cycles": ev.max_cycles,
        "success_probability": ev.success_probability,
        "mean_cycles": ev.mean_cycles,
        "forbidden_probability": ev.forbidden_probability,
        "missing_probability": ev.missing_probability,
        "truncated_probability": ev.truncated_probability,
        "reachable_states": ev.reachable_states,
    }


def progress_bar(total: int, desc: str):  # noqa: ANN201
    """A tqdm bar on stderr (hidden when stderr is not a terminal)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="ep", unit_scale=True, disable=None, leave=False)


_announced = False


def announce_compilation(use: str = "learning") -> None:
    """One line on stderr (terminal or not) before the first run compiles the kernels
    a command needs (``use``: ``"learning"``, ``"exact"`` or ``"sampled"``), so a
    first-time user knows what the wait is. Printed at most once per process."""
    global _announced
    import sys

    from learning import exact
    from learning import kernel as K

    kernels = {
        "learning": (K.train_single, K.train_multi),
        "exact": (exact.dense_policy, exact._iterate),
        "sampled": (K.evaluate,),
    }[use]
    if not _announced and K.cache_is_cold(*kernels):
        _announced = True
        what = "exact evaluator" if use == "exact" else "learning kernels"
        sys.stderr.write(f"sbc: compiling the {what} (first run after installing)...\n")
        sys.stderr.flush()
