"""The backend a :class:`~interfaces.opcua.server.CellServer` serves: created, connected
and reset in the server's one worker thread, closed within a bound when the server
stops. :class:`_BackendHost` is the first layer of ``CellServer`` (the address space,
the control lease and the methods build on it) and declares the state they share.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import Any

from interfaces.opcua.security import TrustList
from interfaces.opcua.server_worker import _StopFlag, _Worker
from sbc.kernel.contracts import Interface
from sbc.kernel.errors import InterfaceError

log = logging.getLogger("sbc.interfaces.opcua.server")

#: How long a stopping server waits for each of: the running command to end, asyncua to
#: close its connections, the backend to close [s]. ``sbc serve`` exits by force after
#: :data:`STOP_GRACE_S` whatever happens.
STOP_STEP_S = 1.0
#: Longest graceful stop of ``sbc serve`` before it exits by force [s] (its three steps
#: take at most 3 x STOP_STEP_S).
STOP_GRACE_S = 4.0


class _BackendHost:
    """The backend and its worker thread, and the state every layer of
    :class:`~interfaces.opcua.server.CellServer` shares (set by its ``__init__``)."""

    interface: str
    product: Any
    cell: Any
    robot: Any
    motion: Any
    seed: int
    trust: TrustList | None
    backend_options: dict[str, Any]
    wrap_backend: Callable[[Interface], Interface] | None
    joint_names: tuple[str, ...]
    robot_name: str
    calls: int
    _backend: Interface | None
    _seeded: bool
    _server: Any
    _worker: _Worker | None
    _lock: asyncio.Lock | None
    _nodes: dict[str, Any]
    _stop: _StopFlag
    _stopping: bool
    _moving: bool
    _idle: asyncio.Event | None
    _holder: Any  # the asyncua session holding the control lease
    _owner: str

    async def _close_backend(self) -> bool:
        worker, self._worker = self._worker, None
        if worker is None:
            return True

        def close() -> None:
            if self._backend is not None:
                self._backend.close()
                self._backend = None

        fut = worker.submit(close)
        try:
            await asyncio.wait_for(asyncio.wrap_future(fut), STOP_STEP_S)
        except asyncio.TimeoutError:
            log.warning("stopping: the backend did not close within %.0f s", STOP_STEP_S)
        except Exception as exc:
            log.warning("stopping: closing the backend failed: %s", _one_line(exc))
        return await asyncio.get_running_loop().run_in_executor(None, worker.stop, 0.1)

    async def _in_worker(self, fn: Callable[[], Any]) -> Any:
        if self._worker is None:
            raise InterfaceError("the controller is stopping")
        return await asyncio.wrap_future(self._worker.submit(fn))

    def _new_backend(self) -> None:
        """(worker thread) Create and connect the backend, and start its first run."""
        from interfaces import create_interface

        backend = create_interface(
            self.interface, product=self.product, cell=self.cell, robot=self.robot,
            motion=self.motion, **self.backend_options,
        )  # fmt: skip
        if self.wrap_backend is not None:
            backend = self.wrap_backend(backend)
        if tuple(backend.joint_names) != self.joint_names:
            raise InterfaceError(
                f"backend joints {tuple(backend.joint_names)} differ from the robot's "
                f"{self.joint_names}"
            )
        backend.connect()
        self._backend = backend
        self._reset(self.seed)

    def _reset(self, seed: int) -> None:
        """(worker thread) Start a new run of the cell with ``seed``."""
        backend = self._require_backend()
        self._seeded = False
        backend.reset(seed)
        self._seeded = True
        self.seed = seed

    def _require_backend(self) -> Interface:
        if self._backend is None:
            raise InterfaceError("no cell: the backend could not be started")
        return self._backend

    def _require_run(self) -> Interface:
        if not self._seeded:
            raise InterfaceError("no cell: the last Reset failed; call Reset again")
        return self._require_backend()


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
