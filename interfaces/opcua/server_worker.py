"""The virtual controller's backend thread and its aborts: one daemon worker thread
that runs every backend call in order (:class:`_Worker`), and the segments it follows,
which stop at their next sample once their stop flag is set
(:class:`AbortableSegment`, :class:`MotionAborted`). Used by
:class:`interfaces.opcua.server.CellServer`, which re-exports the public names.
"""

from __future__ import annotations

import concurrent.futures
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from interfaces.opcua.wire import WireSegment
from sbc.kernel.errors import InterfaceError


class MotionAborted(InterfaceError):
    """A running segment was stopped: ``Abort()``, the commanding session ended, or the
    server is stopping."""


class _StopFlag:
    """Set (with a reason) to stop the running segment at its next sample; thread-safe."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.reason = ""
        self.shutdown = False

    def set(self, reason: str, *, shutdown: bool = False) -> None:
        if not self._event.is_set():
            self.reason = reason
            self._event.set()
        self.shutdown = self.shutdown or shutdown

    def clear(self) -> None:
        self._event.clear()
        self.reason, self.shutdown = "", False

    def is_set(self) -> bool:
        return self._event.is_set()


#: A segment being followed yields the GIL this often [s] (:class:`AbortableSegment`).
YIELD_EVERY_S = 0.002
_last_yield = 0.0  # one worker thread follows segments: no lock needed


@dataclass(frozen=True)
class AbortableSegment(WireSegment):
    """A :class:`~interfaces.opcua.model.WireSegment` that raises :class:`MotionAborted`
    from :meth:`sample` once its stop flag is set.

    A backend samples its segment as it follows it (PyBullet at every simulation step),
    so this stops any such backend at its next step without the backend knowing about
    aborts; the robot holds the last sample it was given.

    Sampling also yields the interpreter lock, at most every :data:`YIELD_EVERY_S`: a
    backend that follows a segment as fast as it can (PyBullet: thousands of steps a
    second) would otherwise let the server's event loop run only once per switch
    interval (5 ms), and a client's connect (dozens of round trips) took ~5 s while a
    segment ran. (Yielding at every sample cost the kinematic backend, which samples
    densely, 20 ms per cycle.)
    """

    stop: _StopFlag | None = None

    def sample(self, time_s: float) -> Any:
        if self.stop is not None and self.stop.is_set():
            raise MotionAborted(f"motion aborted at t={time_s:.3f} s: {self.stop.reason}")
        global _last_yield
        now = time.perf_counter()
        if now - _last_yield >= YIELD_EVERY_S:
            _last_yield = now
            time.sleep(0)  # let the event loop's thread have the GIL if it waits for it
        return super().sample(time_s)


class _Worker:
    """One daemon thread that runs backend calls in order.

    Not a ``ThreadPoolExecutor``: its threads are joined at interpreter exit, so a backend
    stuck in a call would keep a stopping server alive for ever; a daemon thread is
    abandoned instead (``sbc serve`` then exits by force).
    """

    def __init__(self, name: str) -> None:
        self._jobs: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._serve, name=name, daemon=True)
        self._thread.start()

    def submit(self, fn: Callable[[], Any]) -> concurrent.futures.Future[Any]:
        fut: concurrent.futures.Future[Any] = concurrent.futures.Future()
        self._jobs.put((fut, fn))
        return fut

    def _serve(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            fut, fn = job
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fut.set_result(fn())
            except BaseException as exc:  # handed to the caller, never lost
                fut.set_exception(exc)

    def stop(self, timeout_s: float) -> bool:
        """Let the queued jobs finish, then end; True if the thread ended in time."""
        self._jobs.put(None)
        self._thread.join(timeout_s)
        return not self._thread.is_alive()
