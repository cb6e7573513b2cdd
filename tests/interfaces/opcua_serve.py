"""``sbc serve`` as a real subprocess for the OPC UA tests, and its test-only backend.

:class:`Serve` starts ``python -m tests.interfaces.opcua_serve serve ...``: the real
command line, after registering :class:`Stuck` as the backend ``test-stuck`` (the same
cell as ``kinematic`` until the file named by ``SBC_TEST_STUCK_FILE`` exists; then its
belt hangs in ``advance_belt``, like a controller stuck in a driver call that no abort
reaches; it touches ``<file>.hanging`` when it starts to hang). Its stderr is collected line by line, so a test can assert what the server
logged.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

from interfaces.kinematic import KinematicInterface

REPO = Path(__file__).resolve().parents[2]


class Stuck(KinematicInterface):
    """A kinematic cell whose belt hangs (for a minute) once the trigger file exists."""

    def advance_belt(self) -> None:
        trigger = os.environ.get("SBC_TEST_STUCK_FILE")
        if trigger and Path(trigger).exists():
            Path(trigger + ".hanging").touch()  # a test waits for this, not for a time
            time.sleep(60.0)
        super().advance_belt()


class Serve:
    """``sbc serve ARGS`` on a free loopback port, started at construction.

    Args:
        *args: Flags of ``sbc serve``.
        password: ``SBC_OPCUA_PASSWORD`` of the server.
        env: Further environment variables.
    """

    def __init__(self, *args: str, password: str, env: dict[str, str] | None = None) -> None:
        environment = dict(os.environ, SBC_OPCUA_PASSWORD=password, PYTHONUNBUFFERED="1")
        environment["PYTHONPATH"] = os.pathsep.join(
            [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])]
        )
        environment.update(env or {})
        self.args = args
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tests.interfaces.opcua_serve", "serve"]
            + ["--endpoint", "opc.tcp://127.0.0.1:0", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=environment,
            cwd=str(REPO),
        )
        self.lines: list[str] = []
        self.stdout = ""
        self._changed = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._endpoint: str | None = None

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            with self._changed:
                self.lines.append(line.rstrip("\n"))
                self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    def wait_for(self, pattern: str, timeout_s: float = 60.0, start: int = 0) -> re.Match[str]:
        """The first stderr line from index ``start`` on that matches ``pattern``.

        Raises:
            AssertionError: if none does within ``timeout_s`` (with everything logged).
        """
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                for line in self.lines[start:]:
                    found = re.search(pattern, line)
                    if found:
                        return found
                left = deadline - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    raise AssertionError(
                        f"sbc serve never logged {pattern!r}:\n" + "\n".join(self.lines)
                    )
                self._changed.wait(min(left, 0.2))

    @property
    def endpoint(self) -> str:
        """The endpoint, once the server listens."""
        if self._endpoint is None:
            self._endpoint = self.wait_for(r"listening on (opc\.tcp://\S+)").group(1)
        return self._endpoint

    def alive(self) -> bool:
        return self.proc.poll() is None

    def finish(self, timeout_s: float) -> int:
        """Wait for the exit; returns the exit code (stdout in :attr:`stdout`)."""
        assert self.proc.stdout is not None
        code = self.proc.wait(timeout_s)  # the summary is a few lines: the pipe never fills
        self.stdout = self.proc.stdout.read()
        self._reader.join(5.0)
        return code

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
        self._reader.join(5.0)


def main() -> int:
    """Register the test backend, then run the real command line."""
    from interfaces import register_interface
    from sbc.cli import main as sbc_main

    register_interface("test-stuck", Stuck, replace=True)
    return sbc_main(sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())
