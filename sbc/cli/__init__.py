"""The ``sbc`` command line, the top layer: one entry point, one module per subcommand.

It composes every other layer and nothing imports it (checked by ``lint-imports``, see
``pyproject.toml``). Each subcommand module in this package exposes ``HELP`` (one line), ``add_arguments(parser)``
and ``execute(args) -> dict``; the returned mapping is printed last as ``key: value``
lines (or one JSON object with ``--json``). Errors derived from :class:`sbc.kernel.errors.SBCError`
become one line on stderr and exit code 2 (tracebacks only with ``--debug``).

Exit codes: 0 success; 2 bad input or a failure of the cell, the planner or a file;
3 ``sbc run`` ended without the assembly; 4 ``sbc serve`` stopped by force (its
graceful stop did not finish in time); 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from collections.abc import Sequence
from typing import Any, NoReturn

__all__ = ["COMMANDS", "build_parser", "format_value", "main", "one_line"]

from sbc.cli._console import (
    format_value,
    one_line,
    process_started,
    suggest_in_message,
    suggest_unknown,
    with_wall_seconds,
)
from sbc.kernel.errors import SBCError
from sbc.kernel.textfile import json_safe

#: Subcommand name -> module under sbc.cli (imported lazily: fast --help, and a
#: command whose optional dependency is missing does not break the others).
COMMANDS: dict[str, str] = {
    "states": "states",
    "solve": "solve",
    "learn": "learn",
    "evaluate": "evaluate",
    "run": "run",
    "demo": "demo",
    "study": "study",
    "serve": "serve",
    "simulate": "simulate",
    "view": "view",
    "layout": "layout",
}


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad arguments as one line with exit code 2 (with "did you
    mean" for a mistyped choice)."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"sbc: error: {suggest_in_message(message)}\n")
        raise SystemExit(2)


def _available(only: str | None = None) -> dict[str, Any]:
    """The command modules (``only``: just that one, if it is a command)."""
    names = [only] if only in COMMANDS else list(COMMANDS)
    mods = {}
    for name in names:
        mod = COMMANDS[name]
        try:
            mods[name] = importlib.import_module(f"sbc.cli.{mod}")
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("sbc.cli"):
                continue  # not built yet
            raise
    return mods


def _command_in(argv: Sequence[str] | None) -> str | None:
    """The command ``argv`` names (its first word that is not an option), if any."""
    words = sys.argv[1:] if argv is None else list(argv)
    return next((w for w in words if not w.startswith("-")), None)


def build_parser(
    argv: Sequence[str] | None = (),
) -> tuple[argparse.ArgumentParser, dict[str, Any]]:
    """The argument parser and the command modules it dispatches to.

    Args:
        argv: The arguments to be parsed (None: ``sys.argv[1:]``). When they name a
            command, only its module is imported (each command pays only for what it
            uses); otherwise (``sbc -h``, a typo) every command is.
    """
    parser = _Parser(prog="sbc", description="Simulation-Based Control of robot assembly cells.")
    parser.add_argument("--json", action="store_true", help="print the results as one JSON object")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    mods = _available(_command_in(argv))
    for name, mod in mods.items():
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        p.add_argument(
            "--json", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS
        )
        p.add_argument(
            "--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS
        )
        mod.add_arguments(p)
    return parser, mods


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code.

    ``wall_seconds`` in the results is the whole command: from the process's start for
    the ``sbc`` program (``argv`` None: interpreter start-up and imports included), from
    this call when ``argv`` is given (a call from Python). The program (``argv`` None)
    ends its process itself once the results are out, without returning.
    """
    if argv is None:  # the program: its process is its own (see sbc.cli._process)
        from learning import first_compile
        from sbc.cli import _process

        _process.start_lean()
        first_compile.allow_fork()
        _process.end_now(_main(None, process_started()))
    return _main(argv, time.time())


def _main(argv: Sequence[str] | None, started: float) -> int:
    parser, mods = build_parser(argv)
    args, extras = parser.parse_known_args(argv)
    if extras:
        words = sys.argv[1:] if argv is None else list(argv)
        parser.error(suggest_unknown(parser, words, extras))
    try:
        from sbc.cli._common import check_inputs

        check_inputs(args)  # a missing file is told at once, not after the slow work
        result = mods[args.command].execute(args)
    except SBCError as exc:
        if args.debug:
            raise
        sys.stderr.write(f"sbc {args.command}: error: {one_line(str(exc))}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"sbc {args.command}: interrupted\n")
        return 130
    with_wall_seconds(result, started)
    try:
        if args.json:
            print(json.dumps(json_safe(result), allow_nan=False))
        else:
            for key, value in result.items():
                print(f"{key}: {format_value(value, key)}")
        sys.stdout.flush()
    except BrokenPipeError:
        # The reader (e.g. `| head`) went away: not an error of ours.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return int(getattr(result, "exit_code", 0))
