"""What only the ``sbc`` program does to its own process: start lean, end at once.

Two costs of a command are not its work. numba's first use in a process probes for
scipy's BLAS (importing all of ``scipy.linalg``, ~0.1 s) and builds a cffi parser
(~0.06 s), though no SBC kernel calls ``np.dot``, ``np.linalg`` or a cffi function; and
the interpreter's teardown of a process that has loaded compiled kernels takes ~0.25 s
after the results are printed. The program hides scipy and cffi from those two probes
(from nothing else: trimesh or a user's script still import them) and, once its output
is flushed and its exit handlers have run, ends the process without the teardown.

Only the program does this (:func:`sbc.cli.main` with ``argv=None``): a call from Python
leaves the process, its imports and its numba as they are.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.abc
import os
import sys
import threading
from types import FrameType
from typing import Any, NoReturn

#: The module whose code runs a probe -> the package it is not shown.
_PROBES: dict[str, str] = {
    "numba.np.linalg": "scipy",  # ensure_blas(): `import scipy.linalg.cython_blas`
    "numba.core.typing.cffi_utils": "cffi",  # `import cffi; ffi = cffi.FFI()`
}


def _importer(frame: FrameType | None) -> str:
    """The module whose code runs the import being resolved (importlib's frames skipped)."""
    while frame is not None:
        if not frame.f_code.co_filename.startswith("<frozen importlib"):
            return str(frame.f_globals.get("__name__", ""))
        frame = frame.f_back
    return ""


class _HiddenFromNumbaProbes(importlib.abc.MetaPathFinder):
    """Fails the imports numba's probes make, as if the package were not installed."""

    def find_spec(self, fullname: str, path: Any, target: Any = None) -> None:
        top = fullname.partition(".")[0]
        if top in _PROBES.values() and _PROBES.get(_importer(sys._getframe(1))) == top:
            raise ModuleNotFoundError(f"{top} is not shown to numba's probe", name=fullname)
        return None


def start_lean() -> None:
    """Hide scipy and cffi from numba's probes in this process (idempotent)."""
    if not is_program():
        sys.meta_path.insert(0, _HiddenFromNumbaProbes())


def is_program() -> bool:
    """Whether this process is the ``sbc`` program's own (:func:`start_lean` ran): only
    then may a command fork it (a first run's parallel compile)."""
    return any(isinstance(f, _HiddenFromNumbaProbes) for f in sys.meta_path)


def end_now(code: int) -> NoReturn:
    """End the process with ``code`` once its output is flushed and its exit handlers
    (``atexit``: logging, temporary directories, pools) have run, without the teardown
    of the interpreter. Falls back to a normal exit while a non-daemon thread still
    runs (a normal exit waits for it) and under a profiler or tracer (cProfile, coverage:
    they write their results at the normal exit)."""
    others = [t for t in threading.enumerate() if t is not threading.main_thread()]
    watched = sys.getprofile() is not None or sys.gettrace() is not None
    if watched or any(t.is_alive() and not t.daemon for t in others):
        raise SystemExit(code)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # closed or broken: nothing to say
            stream.flush()
    os._exit(code)
