"""The ``sbc`` program's own process: numba's probes kept lean, the end without teardown."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest


def _python(code: str, tmp_path: Path) -> subprocess.CompletedProcess[str]:
    script = tmp_path / "script.py"
    script.write_text(textwrap.dedent(code))
    return subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120
    )


@pytest.mark.slow
def test_numba_probes_do_not_import_scipy_or_cffi_but_others_still_can(tmp_path: Path) -> None:
    pytest.importorskip("scipy.linalg")
    pytest.importorskip("cffi")
    done = _python(
        f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parents[2])!r})
        from sbc.cli import _process
        _process.start_lean()
        _process.start_lean()  # idempotent
        import numpy as np
        from numba import njit

        @njit
        def total(a):
            s = 0.0
            for x in a:
                s += x
            return s

        assert total(np.ones(4)) == 4.0
        from numba.np import arraymath
        from numba.core.typing import cffi_utils
        print("probed", "scipy.linalg" in sys.modules, "cffi" in sys.modules,
              arraymath._HAVE_BLAS, cffi_utils.SUPPORTED)
        import scipy.linalg, cffi  # anyone else still imports them
        print("imported", scipy.linalg.norm([3.0, 4.0]), cffi.FFI is not None)
        """,
        tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:2] == ["probed False False False False", "imported 5.0 True"]


def test_end_now_runs_exit_handlers_and_flushes_output(tmp_path: Path) -> None:
    marker = tmp_path / "handler-ran"
    done = _python(
        f"""
        import atexit, sys
        sys.path.insert(0, {str(Path(__file__).parents[2])!r})
        from sbc.cli import _process
        atexit.register(lambda: open({str(marker)!r}, "w").close())
        sys.stdout.write("results without a newline")
        _process.end_now(3)
        """,
        tmp_path,
    )
    assert done.returncode == 3
    assert done.stdout == "results without a newline"
    assert marker.exists()


def test_end_now_waits_for_a_running_thread_as_a_normal_exit_would(tmp_path: Path) -> None:
    done = _python(
        f"""
        import sys, threading, time
        sys.path.insert(0, {str(Path(__file__).parents[2])!r})
        from sbc.cli import _process
        threading.Thread(target=lambda: (time.sleep(0.3), print("thread finished"))).start()
        _process.end_now(5)
        """,
        tmp_path,
    )
    assert done.returncode == 5
    assert done.stdout == "thread finished\n"
