"""pybullet without its banner.

pybullet's C code prints "pybullet build time: ..." when it is imported (to stderr, the
wheels of 3.2.x) or on its first ``connect`` (to stdout, older builds); the one would
clutter every PyBullet command's stderr, the other end up among the CLI's ``key:
value`` result lines (and break ``--json``). This module imports pybullet with file
descriptors 1 and 2 pointed at /dev/null, and :func:`connect` silences 1 around the
call, flushing C stdio before restoring them (the banner sits in C's buffer until then).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from types import ModuleType
from typing import Any


@contextlib.contextmanager
def _silenced(*fds: int) -> Iterator[None]:
    """File descriptors ``fds`` (1: stdout, 2: stderr) at /dev/null meanwhile."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    try:
        with open(os.devnull, "wb") as devnull:
            for fd in fds:
                os.dup2(devnull.fileno(), fd)
            try:
                yield
            finally:
                with contextlib.suppress(OSError, AttributeError):
                    ctypes.CDLL(None).fflush(None)
    finally:
        for fd, copy in zip(fds, saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)


def _stdout_silenced() -> contextlib.AbstractContextManager[None]:
    return _silenced(1)


def _import_quietly() -> ModuleType:
    """pybullet, imported without its banner (already imported: as it is)."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    with _silenced(1, 2):
        import pybullet

    return pybullet


pb: Any = _import_quietly()


def connect(*args: Any, **kwargs: Any) -> int:
    """``pybullet.connect`` without the banner on stdout."""
    with _stdout_silenced():
        return pb.connect(*args, **kwargs)


__all__ = ["connect", "pb"]
