"""pybullet without its banner.

pybullet's C code prints "pybullet build time: ..." to the process's stdout on its first
``connect``; that would end up among the CLI's ``key: value`` result lines (and break
``--json``). :func:`connect` points file descriptor 1 at /dev/null around the call and
flushes C stdio before restoring it (the banner sits in C's buffer until then).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from typing import Any

import pybullet as pb


@contextlib.contextmanager
def _stdout_silenced() -> Iterator[None]:
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 1)
            try:
                yield
            finally:
                with contextlib.suppress(OSError, AttributeError):
                    ctypes.CDLL(None).fflush(None)
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def connect(*args: Any, **kwargs: Any) -> int:
    """``pybullet.connect`` without the banner on stdout."""
    with _stdout_silenced():
        return pb.connect(*args, **kwargs)


__all__ = ["connect", "pb"]
