"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Callable, Iterable, Iterator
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
        help="transfer locations c (default: the product file's [cell] tls, else 3)",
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


#: Input files a command reads only after slow work (imports, the robot, planning):
#: their absence is reported at once instead.
_LOADED_LATE = ("--layout", "--line", "--robot")


def check_readable(label: str, path: str | Path | None) -> None:
    """Report a missing or unreadable input file before any slow work starts.

    Raises:
        ConfigError: naming the flag, the file and why it cannot be read.
    """
    import os
    import stat

    if path is None:
        return
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ConfigError(f"{label} {path}: cannot read the file ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise ConfigError(f"{label} {path}: cannot read the file ({kind})")
    if not os.access(path, os.R_OK):
        raise ConfigError(f"{label} {path}: cannot read the file (permission denied)")


def check_inputs(args: argparse.Namespace) -> None:
    """Every command's layout, line and robot files, checked before its work starts
    (:func:`check_readable`); ``sbc layout`` and ``sbc view`` take the layout as
    their positional ``LAYOUT``."""
    layout_label = "LAYOUT" if args.command in ("layout", "view") else "--layout"
    robot = getattr(args, "robot", None)
    for label, path in (
        (layout_label, getattr(args, "layout", None)),
        ("--line", getattr(args, "line", None)),
        ("--robot", robot if isinstance(robot, str) and robot.endswith(".toml") else None),
    ):
        if isinstance(path, str):
            check_readable(label, path)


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
        if label in _LOADED_LATE:
            check_readable(label, path)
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


def product_and_tls(
    args: argparse.Namespace, layout: str | Path | None = None
) -> tuple[Product, int]:
    """The product and c the arguments ask for (:func:`sbc.api.product_and_tls`):
    without ``--tls``, a ``layout`` file's own c comes before the product's."""
    from sbc.api import product_and_tls as from_api

    return from_api(args.product, args.tls, "--tls", layout=layout)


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
    "study --max-parts": Range(1, 64, integer=True),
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


class Stages:
    """One line on stderr per stage of a command's work, terminal or not (a log or a
    pipe sees the wait too): ``sbc learn: [2/3] learning 100,000,000 steps ...``.

    Args:
        command: The command's name as the user typed it (``"layout check"``).
        total: How many stages the command has.
    """

    def __init__(self, command: str, total: int) -> None:
        self.command = command
        self.total = total
        self.done = 0

    def __call__(self, what: str) -> None:
        """Announce the next stage (``what``: what it does, in a few words)."""
        import sys

        self.done = min(self.done + 1, self.total)
        sys.stderr.write(f"sbc {self.command}: [{self.done}/{self.total}] {what}\n")
        sys.stderr.flush()


def progress_bar(total: int | None, desc: str, unit: str = "ep"):  # noqa: ANN201
    """A tqdm bar on stderr with its total (hidden when stderr is not a terminal, where
    :class:`Stages` lines say what is going on)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, unit_scale=True, disable=None, leave=False)


_announced = False

#: What each use compiles, as the user is told.
_COMPILED = {
    "learning": "the learning kernels",
    "exact": "the exact evaluator",
    "sampled": "the episode sampler of --sampled",
}


def compilation_message(use: str) -> str:
    """The line :func:`announce_compilation` prints: what is compiled, and that it is
    once (each kernel is compiled on its own first use, then cached on disk)."""
    return f"compiling {_COMPILED[use]} (its first use; cached for later runs)..."


def announce_compilation(use: str = "learning", kernels: tuple[Any, ...] = ()) -> bool:
    """One line on stderr (terminal or not) before the first run compiles the kernels
    a command needs (``use``: ``"learning"``, ``"exact"`` or ``"sampled"``; ``kernels``:
    the ones it will call, default those of the default learner), so a first-time user
    knows what the wait is. Printed at most once per process, and only when one of them
    is not in numba's cache; returns whether one is not."""
    global _announced
    import sys

    from learning import exact
    from learning import kernel as K
    from learning.engines import DeferralEngine

    kernels = (
        kernels
        or {
            "learning": (*DeferralEngine.KERNELS, exact._iterate),  # the default learner
            "exact": (exact.dense_policy, exact._iterate),
            "sampled": (K.evaluate,),
        }[use]
    )
    cold = K.cache_is_cold(*kernels)
    if cold and not _announced:
        _announced = True
        sys.stderr.write(f"sbc: {compilation_message(use)}\n")
        sys.stderr.flush()
    return cold


@contextlib.contextmanager
def parts_progress(parts: int) -> Iterator[Callable[[int, Any, int], None]]:
    """A run's bar on stderr, parts mounted of ``parts`` with the cycle beside it (only
    on a terminal: elsewhere the stage lines say what the run is doing); yields the
    runtime's ``on_cycle`` callback that moves it."""
    import sys

    from tqdm import tqdm

    with tqdm(total=parts, unit="part", desc="run: parts mounted", leave=False,
              disable=not sys.stderr.isatty()) as bar:  # fmt: skip

        def on_cycle(cycle: int, state: Any, action: int) -> None:
            bar.n = sum(1 for a in state[:parts] if a)  # parts mounted (of n, the total)
            bar.set_postfix_str(f"cycle {cycle}", refresh=False)
            bar.refresh()

        yield on_cycle
