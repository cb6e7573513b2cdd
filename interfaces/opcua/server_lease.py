"""The control lease of the virtual controller: one session commands at a time (the
first commanding call of a session takes the lease; it is released when that session
ends), and the client certificates a trust list admits. The third layer of
:class:`~interfaces.opcua.server.CellServer`.
"""

from __future__ import annotations

import asyncio
import contextvars
import logging
from typing import Any

from interfaces.opcua import model as m
from interfaces.opcua.security import describe_certificate
from interfaces.opcua.server_space import _AddressSpace

log = logging.getLogger("sbc.interfaces.opcua.server")

#: Interval at which the server notices that the lease holder's session ended [s].
LEASE_POLL_S = 0.2

#: The asyncua session a method call came in on (set for the duration of each Call).
_CALLER: contextvars.ContextVar[Any] = contextvars.ContextVar("sbc_opcua_caller", default=None)


class _Lease(_AddressSpace):
    """Certificates and the control lease."""

    async def _validate_client(self, certificate: Any, description: Any) -> None:
        """asyncua's CreateSession hook: refuse an untrusted client certificate (the
        channel's certificate is checked again at ActivateSession, by the user manager)."""
        from asyncua import ua
        from asyncua.common.utils import ServiceError

        from interfaces.opcua.security import _der

        assert self.trust is not None
        der = _der(certificate) or b""
        problem = self.trust.problem(der)
        if problem is not None:
            log.warning(
                "refused the client certificate %s (%s): %s; to trust it, %s",
                describe_certificate(der),
                getattr(description, "ApplicationUri", "?"),
                problem,
                self.trust.where(),
            )
            raise ServiceError(ua.StatusCodes.BadCertificateUntrusted)

    async def _take_control(self, session: Any) -> str | None:
        """Give ``session`` the control lease if nobody else holds it; None if it holds
        it now, else why it cannot have it."""
        if session is None:
            return "the call came in on no client session"
        holder = self._holder
        if holder is session:
            return None
        if holder is not None and not _ended(holder):
            return f"the controller is commanded by {self._owner}; read-only until it disconnects"
        if holder is not None:
            log.info("control released: the session of %s ended", self._owner)
        self._holder, self._owner = session, _describe(session)
        await self._write("owner", self._owner)
        log.info("control taken by %s", self._owner)
        return None

    async def _watch_lease(self) -> None:
        """Release the lease (and stop its motion) once the holder's session has ended:
        closed, timed out, or its connection lost."""
        while True:
            await asyncio.sleep(LEASE_POLL_S)
            holder = self._holder
            if holder is None or not _ended(holder):
                continue
            if self._moving:
                self._stop.set(f"the session of {self._owner} ended")
            log.info("control released: the session of %s ended", self._owner)
            self._holder, self._owner = None, ""
            try:
                await self._write("owner", "")
            except Exception as exc:  # the server is going down
                log.debug("lease release: %r", exc)


def _track_callers(iserver: Any) -> None:
    """Make every session asyncua creates record itself in :data:`_CALLER` while its Call
    requests run: asyncua passes a method callback no session, and the control lease is
    a matter of sessions."""
    create = iserver.create_session

    def create_session(*args: Any, **kwargs: Any) -> Any:
        session = create(*args, **kwargs)
        call = session.call

        async def call_as_session(params: Any) -> Any:
            token = _CALLER.set(session)
            try:
                return await call(params)
            finally:
                _CALLER.reset(token)

        session.call = call_as_session
        return session

    iserver.create_session = create_session


def _ended(session: Any) -> bool:
    """Whether an asyncua session is closed (by the client, a timeout, a lost link)."""
    state = getattr(session, "state", None)
    return getattr(state, "name", "") == "Closed"


def _describe(session: Any) -> str:
    """``user 'sbc' at 127.0.0.1:50312`` (never a secret)."""
    user = getattr(getattr(session, "user", None), "name", None) or "anonymous"
    peer = getattr(session, "name", "")
    if isinstance(peer, tuple) and len(peer) >= 2:
        peer = m.format_endpoint(str(peer[0]), int(peer[1])).removeprefix("opc.tcp://")
    return f"user {user!r} at {peer}" if peer else f"user {user!r}"
