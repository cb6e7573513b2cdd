"""What the command line prints around a command's results: how long the whole command
took, how each value is written, and "did you mean" for a mistyped word.

Kept apart from :mod:`sbc.cli` so that the entry point stays one short dispatcher.
"""

from __future__ import annotations

import argparse
import difflib
import math
import os
import re
import time
from collections.abc import Iterable, Sequence
from typing import Any

#: When this module was imported: the fallback start of a command where the process's
#: own start time cannot be read (no /proc).
_IMPORTED = time.time()


def process_started() -> float:
    """When this process started (``time.time()`` scale): from ``/proc/self/stat`` on
    Linux (so interpreter start-up and every import count), else when the command line
    was first imported."""
    try:
        with open("/proc/self/stat", encoding="ascii") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        with open("/proc/uptime", encoding="ascii") as fh:
            uptime = float(fh.read().split()[0])
        ticks = os.sysconf("SC_CLK_TCK")
        started_after_boot = int(fields[19]) / ticks  # field 22 of stat, starttime
        started = time.time() - (uptime - started_after_boot)
    except (OSError, ValueError, IndexError):
        return _IMPORTED
    return min(started, _IMPORTED)


def format_value(value: Any, key: str = "") -> str:
    """How one result value is printed in ``key: value`` form: percentages (keys ending
    in ``_percent``) with four decimals, other floats with six significant digits."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "n/a"
        if key.endswith("_percent"):
            text = f"{value:.4f}"
            return "0.0000" if text == "-0.0000" else text
        return f"{value:.6g}"
    return one_line(str(value))


def one_line(text: str) -> str:
    """``text`` with its line breaks and control characters escaped (``\\n``), so a
    value or a message is always one line and never forges another."""
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)


def with_wall_seconds(result: dict[str, Any], started: float) -> None:
    """Set ``wall_seconds`` to the whole command's time, from ``started`` (in place: a
    command that prints its own keeps its position, the others get it last)."""
    result["wall_seconds"] = time.time() - started


def _closest(word: str, candidates: Iterable[str]) -> str | None:
    found = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return found[0] if found else None


_INVALID_CHOICE = re.compile(r"invalid choice: '([^']*)' \(choose from (.*)\)")


def suggest_in_message(message: str) -> str:
    """An argparse error message with "did you mean ...?" for an invalid choice."""
    m = _INVALID_CHOICE.search(message)
    if m is None:
        return message
    choices = re.findall(r"'([^']*)'", m.group(2))
    best = _closest(m.group(1), choices)
    return message if best is None else f"{message}; did you mean '{best}'?"


def _options(parser: argparse.ArgumentParser) -> list[str]:
    return [s for a in parser._actions for s in a.option_strings if s.startswith("--")]


def _subparser(parser: argparse.ArgumentParser, words: Sequence[str]) -> argparse.ArgumentParser:
    """The innermost subcommand parser ``words`` select (``layout check`` ...)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for i, word in enumerate(words):
                if word in action.choices:
                    return _subparser(action.choices[word], words[i + 1 :])
    return parser


def suggest_unknown(parser: argparse.ArgumentParser, argv: Sequence[str], extras: list[str]) -> str:
    """The error for arguments no parser took, with the closest flag of the command
    that was asked for (``--seeed`` -> ``--seed``)."""
    sub = _subparser(parser, list(argv))
    options = _options(sub) + _options(parser)
    hints = []
    for word in extras:
        if word.startswith("--"):
            best = _closest(word.split("=", 1)[0], options)
            if best is not None:
                hints.append(f"did you mean '{best}' for '{word}'?")
    message = f"unrecognized arguments: {' '.join(extras)}"
    return f"{message}; {'; '.join(hints)}" if hints else message
