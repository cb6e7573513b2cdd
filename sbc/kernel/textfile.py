"""Reading the files users give us (TOML, JSON) with one-line errors.

Every read checks that the path is a regular file (not a FIFO or a device, which could
block or never end) no larger than a stated cap, accepts a UTF-8 byte-order mark, and
turns every parse failure (syntax, nesting too deep, numbers JSON cannot hold, duplicate
keys) into the caller's error type naming the file. :func:`check_keys` refuses unknown
keys with the closest valid one, so a typo never silently drops a setting.
"""

from __future__ import annotations

import difflib
import json
import math
import os
import re
import stat
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from sbc.kernel.errors import InputError
from sbc.kernel.ranges import Range

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Default cap on a user text file (products, layouts, robots: a few kB in practice).
MAX_TEXT_BYTES = 4 * 1024 * 1024


def _size_text(n: int) -> str:
    return f"{n / 1024 / 1024:.0f} MiB" if n >= 1024 * 1024 else f"{n:,} bytes"


def read_text(
    path: str | Path, error: type[InputError], what: str, max_bytes: int = MAX_TEXT_BYTES
) -> str:
    """The UTF-8 text of ``path`` (a byte-order mark is accepted and dropped).

    Raises:
        error: naming the file when it is not a regular file, is larger than
            ``max_bytes``, cannot be read or is not UTF-8 text.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except OSError as exc:
        raise error(f"{p}: cannot read {what} ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise error(f"{p}: cannot read {what} ({kind})")
    if st.st_size > max_bytes:
        raise error(
            f"{p}: {what} is {_size_text(st.st_size)}, more than the {_size_text(max_bytes)} "
            "a file of this kind may have"
        )
    try:
        with open(p, "rb") as fh:
            raw = fh.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{p}: cannot read {what} ({exc.strerror or exc})") from None
    if len(raw) > max_bytes:  # it grew while we looked
        raise error(f"{p}: {what} is larger than {_size_text(max_bytes)}")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise error(f"{p}: cannot read {what} (not UTF-8 text)") from None


def parse_toml(
    text: str, source: str, error: type[InputError], ranges: Mapping[str, Range] | None = None
) -> dict[str, Any]:
    """Parse TOML text, reporting syntax errors as one line naming ``source``.

    An integer with more digits than Python converts (4300) is one line naming the line,
    the key and, if ``ranges`` (dotted keys, ``parts.size_m`` for ``[[parts]]``) holds
    the key, its range.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{source}: TOML syntax error: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise error(f"{source}: TOML nested too deeply") from None
    except ValueError:  # int() of a number beyond the int-conversion limit
        raise error(_huge_integer(text, source, ranges or {})) from None


_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?")
_KEY = re.compile(r"^\s*([A-Za-z0-9_.\"' -]+?)\s*=")
_DIGITS = re.compile(r"[0-9][0-9_]*")


def _huge_integer(text: str, source: str, ranges: Mapping[str, Range]) -> str:
    """The one-line message for an integer too long to convert: where it is and what the
    key accepts."""
    limit = sys.get_int_max_str_digits() if hasattr(sys, "get_int_max_str_digits") else 4300
    table, lookup, key = "", "", ""
    counts: dict[str, int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        head = _HEADER.match(line)
        if head:
            name = head.group(2).replace('"', "").replace("'", "").strip()
            table = lookup = name
            if head.group(1) == "[[":
                counts[name] = counts.get(name, -1) + 1
                table = f"{name}[{counts[name]}]"
            continue
        found = _KEY.match(line)
        if found:
            key = found.group(1).strip().strip("\"'")
        for run in _DIGITS.findall(line):
            digits = len(run.replace("_", ""))
            if digits > limit:
                field = f"{table}.{key}" if table else key
                known = ranges.get(f"{lookup}.{key}" if lookup else key)
                expected = (
                    f"expected {known.kind} {known.phrase}"
                    if known is not None
                    else "expected a number in the range this field documents"
                )
                return (
                    f"{source}:{number}: field '{field}': {expected}, got an integer of "
                    f"{digits} digits"
                )
    return f"{source}: a number is too large to read (integers have at most {limit} digits)"


def load_toml(
    path: str | Path, error: type[InputError], what: str, ranges: Mapping[str, Range] | None = None
) -> dict[str, Any]:
    """Read and parse a TOML file (see :func:`read_text`, :func:`parse_toml`)."""
    return parse_toml(read_text(path, error, what), str(path), error, ranges)


def _no_constant(name: str) -> Any:
    raise ValueError(f"non-finite number {name} is not allowed")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text[:20]} is out of range")
    return value


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


def parse_json(text: str, source: str, error: type[InputError]) -> Any:
    """Parse strict JSON: no NaN/Infinity, no number beyond a float (``1e999``), no
    duplicate keys; every failure one line naming ``source``."""
    try:
        return json.loads(
            text,
            parse_constant=_no_constant,
            parse_float=_finite_float,
            object_pairs_hook=_unique_keys,
        )
    except RecursionError:
        raise error(f"{source}: not valid JSON (nested too deeply)") from None
    except ValueError as exc:  # JSONDecodeError included; int() of a 5,000-digit number too
        raise error(f"{source}: not valid JSON ({' '.join(str(exc).split())[:200]})") from None


def json_safe(value: Any) -> Any:
    """``value`` ready for strict JSON: a non-finite float (JSON has no such number)
    becomes None, in nested dicts, lists and tuples too."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def missing_hint(table: Any, key: str) -> str:
    """``"; did you mean to write 'key' for 'kye'?"`` when ``table`` holds a key close to
    the missing ``key`` (a typo of a required key), else ``""``."""
    if not isinstance(table, dict):
        return ""
    near = difflib.get_close_matches(key, [str(k) for k in table], n=1)
    return f"; is {near[0]!r} a typo of {key!r}?" if near else ""


def check_keys(
    table: Any,
    allowed: Iterable[str],
    where: str,
    error: type[InputError],
    required: Iterable[str] = (),
) -> dict[str, Any]:
    """``table`` as a dict whose keys are all ``allowed`` (and include ``required``).

    Raises:
        error: for a non-table, a missing key, or an unknown key (naming the closest
            valid one: "did you mean ...?").
    """
    if not isinstance(table, dict):
        raise error(f"{where}: expected a table, got {type(table).__name__}")
    allowed = tuple(allowed)
    for key in table:
        if key not in allowed:
            near = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else f"; expected one of {allowed}"
            raise error(f"{where}: unknown key {str(key)[:60]!r}{hint}")
    for key in required:
        if key not in table:
            raise error(f"{where}: key {key!r} is missing")
    return table


#: Top-level tables that tell the kinds of SBC's TOML files apart.
_KIND_MARKS = {
    "layout": ("belt", "station", "motion", "table"),
    "robot": ("limits", "gripper"),
    "line": ("arrivals", "buffer"),
}


def file_kind(data: Any) -> str | None:
    """What kind of SBC file a parsed TOML document looks like (``"layout"``,
    ``"robot"``, ``"line"``, ``"product"``), or None when it shows no marks."""
    if not isinstance(data, dict):
        return None
    for kind, marks in _KIND_MARKS.items():
        if any(m in data for m in marks):
            return kind
    if "parts" in data and ("product" in data or "robot" not in data):
        return "product"
    return None
