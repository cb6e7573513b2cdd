"""Reading the text files users give us (TOML, JSON) with one-line errors."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from sbc.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_text(path: str | Path, error: type[InputError], what: str) -> str:
    """The UTF-8 text of ``path``.

    Raises:
        error: naming the file when it cannot be read or is not UTF-8 text.
    """
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{p}: cannot read {what} ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise error(f"{p}: cannot read {what} (not UTF-8 text)") from None


def parse_toml(text: str, source: str, error: type[InputError]) -> dict[str, Any]:
    """Parse TOML text, reporting syntax errors as one line naming ``source``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{source}: TOML syntax error: {' '.join(str(exc).split())}") from None


def load_toml(path: str | Path, error: type[InputError], what: str) -> dict[str, Any]:
    """Read and parse a TOML file (see :func:`read_text`, :func:`parse_toml`)."""
    return parse_toml(read_text(path, error, what), str(path), error)
