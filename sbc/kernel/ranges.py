"""Documented ranges of the numbers and names in the files users give us.

Each input kind keeps its ranges in one table next to its schema (``RANGES`` in
:mod:`sbc.kernel.product`, ``process_models.layout``, ``line_models.config`` and
``sbc.cli._common``); the checks here turn a value outside its range into one line that
names the file, the key, the value and the range::

    layout.toml: field 'belt.pitch_m': expected a number > 0 and <= 2 m, got nan

Numbers must be finite (TOML's ``nan`` and ``inf`` are refused, as is an integer too
large for a float); names that end up in a ``key: value`` line or a picture must be one
line of printable characters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sbc.kernel.errors import InputError

#: Longest value shown in a message.
_SHOWN = 40


def shown(value: Any) -> str:
    """``value`` for a message: short, on one line (a huge integer by its digit count)."""
    if isinstance(value, int) and not isinstance(value, bool):
        digits = len(str(abs(value)))
        if digits > _SHOWN:
            return f"an integer of {digits} digits"
    text = repr(value)
    return text if len(text) <= _SHOWN else text[: _SHOWN - 3] + "..."


@dataclass(frozen=True)
class Range:
    """The values a number may take: ``low..high`` (``open_low``: above ``low``).

    Attributes:
        low: Smallest value (excluded if ``open_low``).
        high: Largest value.
        unit: Shown after the range (``"m"``, ``"s"``).
        integer: Only integers (TOML integers; ``2.0`` is refused).
        open_low: ``low < value`` instead of ``low <= value``.
    """

    low: float
    high: float
    unit: str = ""
    integer: bool = False
    open_low: bool = False

    @property
    def text(self) -> str:
        """The range in words: ``0.001..3600 s``, ``> 0 and <= 2 m``."""
        unit = f" {self.unit}" if self.unit else ""
        low, high = (f"{int(x):,}" if self.integer else f"{x:g}" for x in (self.low, self.high))
        if self.open_low:
            return f"> {low} and <= {high}{unit}"
        return f"{low}..{high}{unit}"

    @property
    def kind(self) -> str:
        return "an integer" if self.integer else "a number"

    def contains(self, value: Any) -> bool:
        """Whether ``value`` is a finite number (an int if ``integer``) in the range."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False
        if self.integer and not isinstance(value, int):
            return False
        if isinstance(value, float) and not math.isfinite(value):
            return False
        # int against float compares exactly, without converting a huge int to float
        above = self.low < value if self.open_low else self.low <= value
        return above and value <= self.high

    def check(self, value: Any, where: str, error: type[InputError], hint: str = "") -> Any:
        """``value`` if it is in the range.

        Raises:
            error: ``"{where}: expected a number in {range}, got {value}{hint}"``.
        """
        if not self.contains(value):
            raise error(f"{where}: expected {self.kind} {self.phrase}, got {shown(value)}{hint}")
        return value

    @property
    def phrase(self) -> str:
        """``in 0.001..3600 s`` or ``> 0 and <= 2 m``."""
        return self.text if self.open_low else f"in {self.text}"


def check_name(
    value: Any, where: str, error: type[InputError], max_chars: int = 200, empty: bool = False
) -> str:
    """A name that ends up in a ``key: value`` line or a picture: a string of 1 (0 if
    ``empty``) to ``max_chars`` printable characters on one line.

    Raises:
        error: naming ``where`` and the value.
    """
    ok = isinstance(value, str) and (empty or value.strip() != "") and len(value) <= max_chars
    if ok and not value.isprintable():
        raise error(
            f"{where}: expected one line of printable characters (no newline, tab or "
            f"control character), got {shown(value)}"
        )
    if not ok:
        least = 0 if empty else 1
        raise error(
            f"{where}: expected a text of {least}..{max_chars} printable characters, "
            f"got {shown(value)}"
        )
    return value
