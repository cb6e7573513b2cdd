"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sbc.kernel.errors import ConfigError
from sbc.kernel.feed import check_seed
from sbc.kernel.ranges import Range

if TYPE_CHECKING:
    from sbc.kernel.product import Product
    from sbc.kernel.timing import CellTiming


def add_product_args(p: argparse.ArgumentParser, tls_required: bool = False) -> None:
    """``--product FILE`` and ``--tls C`` (without ``--tls``: the product's own c)."""
    p.add_argument("--product", metavar="FILE", help="product TOML (default: the paper's module)")
    p.add_argument(
        "--tls",
        type=int,
        required=tls_required,
        metavar="C",
        help="transfer locations c (default: the product file's [cell] tls, 3 for the "
        "built-in module, else 1)",
    )


def add_time_args(p: argparse.ArgumentParser) -> None:
    """``--objective``, and the cell whose robot time and belt clock it needs."""
    p.add_argument(
        "--objective",
        choices=["cycles", "time"],
        help="cycles per module (default, the paper's model) or seconds per module "
        "(the time-aware model of --layout and --robot)",
    )
    p.add_argument("--layout", metavar="FILE", help="--objective time: cell layout TOML")
    p.add_argument("--robot", help="--objective time: panda (default), ur5 or a robot TOML")


def timing_from_args(args: argparse.Namespace, product: Product, tls: int) -> CellTiming | None:
    """The cell timing ``--objective``, ``--layout`` and ``--robot`` ask for
    (:func:`sbc.api.cell_timing`)."""
    from sbc.api import cell_timing

    return cell_timing(
        product, tls, getattr(args, "objective", None), getattr(args, "layout", None),
        getattr(args, "robot", None),
    )  # fmt: skip


def with_references(
    inputs: Iterable[tuple[str, str | Path | None]],
) -> list[tuple[str, str | Path | None]]:
    """A command's input files and the files named inside them, which no output may
    replace either: a ``--line`` file's trace, a ``--layout``'s ``cell.product_file``,
    a robot TOML's URDF and SRDF (``--robot``)."""
    out: list[tuple[str, str | Path | None]] = []
    for label, path in inputs:
        out.append((label, path))
        if path is None:
            continue
        if label == "--line":
            from line_models.config import referenced_files as line_files

            out.extend(line_files(path))
        elif label == "--layout":
            from process_models.layout import referenced_files as layout_files

            out.extend(layout_files(path))
        elif label == "--robot":
            from process_models.robot import referenced_files as robot_files

            out.extend(robot_files(path))
    return out


def product_and_tls(args: argparse.Namespace) -> tuple[Product, int]:
    """The product and c the arguments ask for (:func:`sbc.api.product_and_tls`)."""
    from sbc.api import product_and_tls as from_api

    return from_api(args.product, args.tls, "--tls")


#: Largest counts the commands accept (far beyond use, well inside 64-bit arithmetic).
MAX_EPISODES = 10**12
#: Most belt cycles of one run or one episode (sbc run, sbc learn --max-cycles).
MAX_RUN_CYCLES = 10**7
#: Longest simulated horizon of sbc simulate (a year).
MAX_HOURS = 24 * 366

#: The numbers of the command line (seeds: integers 0..2^63-1, ``sbc.kernel.feed``;
#: recording flags: ``interfaces.recording``).
RANGES: dict[str, Range] = {
    "--episodes": Range(1, MAX_EPISODES, integer=True),
    "--steps": Range(1, MAX_EPISODES, integer=True),
    "--checkpoint-every": Range(1, MAX_EPISODES, integer=True),
    "--max-cycles": Range(1, MAX_RUN_CYCLES, integer=True),  # run, learn
    "evaluate --max-cycles": Range(1, MAX_EPISODES, integer=True),
    "evaluate --episodes": Range(1, MAX_EPISODES, integer=True),
    "simulate --hours": Range(0, MAX_HOURS, "h", open_low=True),
    "study --seeds": Range(1, 1000, integer=True),
    "study --workers": Range(1, 1024, integer=True),
}


class CommandResult(dict):
    """A command's result mapping, with the process exit code it asks for."""

    def __init__(self, values: dict[str, Any], exit_code: int = 0) -> None:
        super().__init__(values)
        self.exit_code = exit_code


def in_range(flag: str, value: Any, key: str | None = None) -> Any:
    """Check a number of the command line against :data:`RANGES` (``key``: its entry,
    default ``flag``).

    Raises:
        ConfigError: naming the flag, the value and the range.
    """
    return RANGES[key or flag].check(value, flag, ConfigError)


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


def progress_bar(total: int | None, desc: str, unit: str = "ep"):  # noqa: ANN201
    """A tqdm bar on stderr (hidden when stderr is not a terminal)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, unit_scale=True, disable=None, leave=False)


_announced = False


def _default_kernels() -> tuple[Any, ...]:
    from learning import deferral, dyna

    return (dyna.train_dyna, deferral.train_deferral)


def announce_compilation(use: str = "learning") -> None:
    """One line on stderr (terminal or not) before the first run compiles the kernels
    a command needs (``use``: ``"learning"``, ``"exact"`` or ``"sampled"``), so a
    first-time user knows what the wait is. Printed at most once per process."""
    global _announced
    import sys

    from learning import exact
    from learning import kernel as K

    kernels = {
        "learning": (K.train_single, K.train_multi, *_default_kernels()),
        "exact": (exact.dense_policy, exact._iterate),
        "sampled": (K.evaluate,),
    }[use]
    if not _announced and K.cache_is_cold(*kernels):
        _announced = True
        what = "exact evaluator" if use == "exact" else "learning kernels"
        sys.stderr.write(f"sbc: compiling the {what} (first run after installing)...\n")
        sys.stderr.flush()
