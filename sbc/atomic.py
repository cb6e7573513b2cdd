"""Atomic file writes: write to a temporary name in the same folder, flush, rename.

A crash or Ctrl-C leaves either the old file or the new one, never half of one.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from sbc.errors import ConfigError


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO]:
    """Open a temporary sibling of ``path`` for writing; rename it over ``path`` on success.

    Raises:
        ConfigError: if the folder does not exist or is not writable.
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise ConfigError(f"{target}: cannot write here ({exc.strerror})") from None
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates 0600; give the file the permissions a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def check_writable(path: str | Path) -> Path:
    """Fail early (before long work) if ``path`` cannot be written.

    Raises:
        ConfigError: if its folder is missing or not writable, or it is a folder.
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise ConfigError(f"{target}: is a folder; expected a file name")
    if not folder.is_dir():
        raise ConfigError(f"{target}: cannot write here (folder {folder} does not exist)")
    if not os.access(folder, os.W_OK):
        raise ConfigError(f"{target}: cannot write here (folder {folder} is not writable)")
    return target


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path, "w") as fh:
        fh.write(text)


def atomic_write_with(path: str | Path, writer: Callable[[IO], None], binary: bool = True) -> None:
    """Let ``writer`` fill a temporary file, then rename it to ``path``."""
    with atomic_open(path, "wb" if binary else "w") as fh:
        writer(fh)
