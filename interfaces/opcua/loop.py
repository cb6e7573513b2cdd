"""One private asyncio event loop in a daemon thread, for synchronous callers.

The :class:`~sbc.kernel.contracts.Interface` contract is synchronous and asyncua is not: the
client runs its session on a :class:`LoopThread`, and :class:`~interfaces.opcua.server.
ServerThread` runs a whole server on one (tests, benchmarks). Plain asyncio, no asyncua.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import threading
from collections.abc import Coroutine
from typing import Any


class LoopThread:
    """An event loop running in a daemon thread until :meth:`stop`.

    Args:
        name: The thread's name (shows in stack dumps).
    """

    def __init__(self, name: str) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, name=name, daemon=True)
        self.thread.start()

    def submit(self, coro: Coroutine[Any, Any, Any]) -> concurrent.futures.Future[Any]:
        """Schedule ``coro`` on the loop; its result arrives in the returned future."""
        return asyncio.run_coroutine_threadsafe(coro, self.loop)

    def run(self, coro: Coroutine[Any, Any, Any], timeout_s: float) -> Any:
        """Run ``coro`` on the loop and return its result.

        Raises:
            TimeoutError: (``asyncio.TimeoutError``) after ``timeout_s``; the coroutine
                is cancelled.
            Whatever ``coro`` raised.
        """
        fut = self.submit(asyncio.wait_for(coro, timeout_s))
        try:
            # The inner wait_for cancels the coroutine; this outer bound only guards
            # against a loop that no longer runs at all.
            return fut.result(timeout_s + 2.0)
        except concurrent.futures.TimeoutError:
            fut.cancel()
            raise asyncio.TimeoutError from None

    def stop(self, timeout_s: float = 2.0) -> None:
        """Cancel every task still running (asyncua's watchdogs), stop and close the
        loop (idempotent; gives up on a loop that does not stop within ``timeout_s``)."""

        async def cancel_all() -> None:
            me = asyncio.current_task()
            tasks = [t for t in asyncio.all_tasks() if t is not me]
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

        if self.loop.is_closed():
            return
        if self.loop.is_running():
            with contextlib.suppress(Exception):
                self.submit(cancel_all()).result(timeout_s)
            self.loop.call_soon_threadsafe(self.loop.stop)
            self.thread.join(timeout_s)
        if not self.loop.is_running():
            self.loop.close()
