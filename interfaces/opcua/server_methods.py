"""The methods of the virtual controller: every call's lease check, argument check,
backend job, variable refresh and status (:meth:`_Methods._dispatch`), and
``Abort()``. The fourth layer of :class:`~interfaces.opcua.server.CellServer`.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from interfaces.opcua import model as m
from interfaces.opcua.server_backend import _one_line
from interfaces.opcua.server_lease import _CALLER, _describe, _Lease
from interfaces.opcua.server_worker import AbortableSegment, MotionAborted
from sbc.kernel.contracts import check_segment
from sbc.kernel.errors import (
    ConfigError,
    ConnectionLostError,
    InterfaceError,
    SBCError,
    SegmentError,
)
from sbc.kernel.feed import check_seed

if TYPE_CHECKING:
    from asyncua import ua

log = logging.getLogger("sbc.interfaces.opcua.server")

#: How long ``Abort()`` waits for the motion to stop before it reports failure [s].
ABORT_WAIT_S = 5.0


#: Argument names of ExecuteTrajectory by :attr:`sbc.kernel.errors.SegmentError.field`.
_SEGMENT_FIELDS = {"joint_names": 0, "times": 1, "positions": 2, "velocities": 3}


def _status(code: int) -> ua.StatusCode:
    """``ua.StatusCode(code)`` for a code of ``ua.StatusCodes``."""
    from asyncua import ua

    # asyncua annotates the value with its ua.UInt32 class; it takes the plain ints of
    # ua.StatusCodes (as its own code does).
    return ua.StatusCode(code)  # type: ignore[arg-type]


class _Methods(_Lease):
    """The method calls."""

    async def _dispatch(self, row: m.Node, raw: Sequence[Any]) -> Any:
        """Every method call: lease, arguments, the backend, the variables, the status."""
        from asyncua import ua

        self.calls += 1
        session = _CALLER.get()
        if row.key == "abort":
            return await self._abort(row, session, raw)
        refusal = await self._take_control(session)
        if refusal is not None:
            # Not the cell's error: State and LastError stay the lease holder's.
            log.warning("%s refused: %s", row.label, refusal)
            return _status(ua.StatusCodes.BadLocked)
        assert self._lock is not None and self._idle is not None
        async with self._lock:
            fut: concurrent.futures.Future[Any] | None = None
            try:
                job = self._job(row, m.parse_arguments(row, raw))
                if self._worker is None or self._stopping:
                    raise MotionAborted("the server is stopping")
                if row.key == "trajectory":
                    self._stop.clear()
                    self._moving = True
                    self._idle.clear()
                    await self._write("state", m.STATE_MOVING)
                fut = self._worker.submit(job)
                await asyncio.wrap_future(fut)
                self._end_motion()
                await self._refresh()
            except asyncio.CancelledError:
                # The caller's connection went away mid-command (asyncua cancels its
                # request): stop the motion, and record the outcome once it has stopped.
                self._stop.set(f"the connection of {self._owner} was lost")
                asyncio.get_running_loop().create_task(self._after_cancel(row, fut))
                raise
            except Exception as exc:
                self._end_motion()
                return await self._failed(row, exc, len(raw))
            await self._write("error", "")
            await self._write("state", m.STATE_IDLE)
            return []

    def _end_motion(self) -> None:
        self._moving = False
        if self._idle is not None:
            self._idle.set()

    async def _after_cancel(self, row: m.Node, fut: concurrent.futures.Future[Any] | None) -> None:
        assert self._lock is not None
        async with self._lock:
            exc: BaseException | None = None
            if fut is not None:
                try:
                    await asyncio.wait_for(asyncio.wrap_future(fut), ABORT_WAIT_S)
                except asyncio.TimeoutError:
                    exc = InterfaceError(f"the backend did not stop within {ABORT_WAIT_S:.0f} s")
                except asyncio.CancelledError:  # the job never started
                    exc = MotionAborted(self._stop.reason or "cancelled")
                except Exception as err:
                    exc = err
            self._end_motion()
            try:
                if exc is None:
                    await self._refresh()
                    await self._write("error", "")
                    await self._write("state", m.STATE_IDLE)
                else:
                    await self._failed(row, exc)
            except Exception as again:  # the server is stopping
                log.debug("after a cancelled call: %r", again)

    async def _failed(self, row: m.Node, exc: BaseException, sent: int | None = None) -> Any:
        """Map ``exc`` to a status; set LastError and State; log one line (``sent``: how
        many arguments the call had: one result each, an optional one left out)."""
        from asyncua import ua

        code, message, index, arg_code = _status_of(exc, self._stop.shutdown)
        log.warning("%s failed: %s", row.label, message)
        if code == ua.StatusCodes.BadInternalError:
            log.debug("%s failed", row.label, exc_info=exc)
        try:
            await self._write("error", f"{row.label}: {message}")
            await self._write("state", m.STATE_ERROR)
            await self._refresh()  # what the cell looks like after the failure
        except Exception as again:
            log.debug("refresh after a failure: %r", again)
        result = ua.CallMethodResult()
        result.StatusCode = _status(code)
        if row.args:
            required = sum(1 for a in row.args if not a.optional)
            n = sent if sent is not None and required <= sent <= len(row.args) else len(row.args)
            results = [_status(ua.StatusCodes.Good) for _ in range(n)]
            if index is not None and index < len(results):
                results[index] = _status(getattr(ua.StatusCodes, arg_code))
            result.InputArgumentResults = results
        return result

    def _job(self, row: m.Node, args: list[Any]) -> Callable[[], Any]:
        """The backend call of a commanding method, its arguments checked.

        Raises:
            ArgumentError: for a value out of range.
        """
        key = row.key
        if key == "trajectory":
            seg = m.decode_segment(*args[:4])
            contact_move = bool(args[4])  # None (left out): a transit move
            stop = self._stop

            def execute() -> None:
                backend = self._require_run()
                # The robot's limits (BadInvalidArgument), then its state (BadInvalidState).
                check_segment(seg, self.robot, backend.read_joint_state().positions_rad)
                backend.execute_segment(
                    AbortableSegment(
                        seg.joint_names,
                        seg.times_s,
                        seg.positions_rad,
                        seg.velocities_rad_s,
                        stop,
                        contact_move=contact_move,  # as the client said
                    )
                )

            return execute
        if key == "close":
            (part,) = args
            n = int(self.product.n_parts)
            if not 0 <= part <= n:
                raise m.ArgumentError(f"Part: expected 0..{n}, got {part}", 0, "BadOutOfRange")
            return lambda: self._require_run().close_gripper(part)
        if key == "open":
            return lambda: self._require_run().open_gripper()
        if key == "advance":
            return lambda: self._require_run().advance_belt()
        if key == "reset":
            (raw_seed,) = args
            try:
                seed = check_seed(raw_seed, "Seed")
            except ConfigError as exc:
                raise m.ArgumentError(str(exc), 0, "BadOutOfRange") from None

            def reset() -> None:
                self._reset(seed)
                log.info("reset: seed %d", seed)

            return reset
        raise InterfaceError(f"{row.label}: not a command")  # the table and this disagree

    async def _abort(self, row: m.Node, session: Any, raw: Sequence[Any]) -> Any:
        """``Abort()``: stop the running motion; Good once nothing moves."""
        from asyncua import ua

        who = _describe(session) if session is not None else "the server"
        try:
            m.parse_arguments(row, raw)
        except m.ArgumentError as exc:
            if self._holder in (None, session):
                return await self._failed(row, exc)
            # LastError and State are the lease holder's: only the log hears of it.
            log.warning("%s refused: %s", row.label, exc)
            return _status(ua.StatusCodes.BadInvalidArgument)
        assert self._idle is not None
        if not self._moving:
            return []
        self._stop.set(f"Abort() by {who}")
        log.warning("motion aborted by %s", who)
        try:
            await asyncio.wait_for(self._idle.wait(), ABORT_WAIT_S)
        except asyncio.TimeoutError:
            log.warning("Abort: the backend did not stop within %.0f s", ABORT_WAIT_S)
            return _status(ua.StatusCodes.BadInvalidState)
        return []


def _status_of(exc: BaseException, shutdown: bool) -> tuple[int, str, int | None, str]:
    """``(status code, one-line message, argument index, argument status name)`` of a
    failed command."""
    from asyncua import ua

    codes = ua.StatusCodes
    message = _one_line(exc)
    if isinstance(exc, m.ArgumentError):
        return codes.BadInvalidArgument, message, exc.index, exc.code
    if isinstance(exc, SegmentError):
        index = _SEGMENT_FIELDS.get(exc.field)
        name = m.node("trajectory").args[index].name if index is not None else ""
        return (
            codes.BadInvalidArgument,
            f"{name}: {message}" if name else message,
            index,
            "BadOutOfRange",
        )
    if isinstance(exc, MotionAborted):
        return (codes.BadShutdown if shutdown else codes.BadOperationAbandoned), message, None, ""
    if isinstance(exc, ConnectionLostError):
        return codes.BadNoCommunication, message, None, ""
    if isinstance(exc, SBCError):
        return codes.BadInvalidState, message, None, ""
    return codes.BadInternalError, f"{type(exc).__name__}: {message}", None, ""
