"""Reading a command's stderr in tests: the error lines, without the progress."""

from __future__ import annotations

import re

#: A stage line of :class:`sbc.cli._common.Stages` (``sbc run: [1/2] building ...``).
STAGE_LINE = re.compile(r"sbc [\w ]+: \[\d+/\d+\] ")


def error_lines(err: str) -> list[str]:
    """stderr without the compile notice and the stage lines (progress, not errors)."""
    return [
        ln for ln in err.strip().splitlines()
        if not ln.startswith("sbc: compiling") and not STAGE_LINE.match(ln)
    ]  # fmt: skip
