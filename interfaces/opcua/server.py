"""The virtual controller: an OPC UA server that exposes a backend through the model.

:class:`CellServer` owns one backend (PyBullet, kinematic, any registered
:class:`~sbc.kernel.contracts.Interface`), connected at start with the seed it was given, and
serves it through the information model of :mod:`interfaces.opcua.model` (its address
space is built from :data:`~interfaces.opcua.model.NODES`). Every command runs the
backend in one private worker thread (backends are not thread-safe, and a PyBullet
segment must not block the server's event loop), then refreshes every variable from the
backend's *measurements* before it returns, so a client that reads after a call sees the
cell as it is after that command.

Rules (``docs/opcua.md``):

- **Arguments** are type-, count- and range-checked (:func:`~interfaces.opcua.model.
  parse_arguments`), trajectories also against the robot's joints, position and velocity
  limits (:func:`sbc.kernel.contracts.check_segment`); anything malformed is
  ``BadInvalidArgument`` with ``LastError`` naming the argument, and one log line.
- **The control lease**: one session commands at a time. The first commanding call of a
  session takes the lease; another session's commands are refused with ``BadLocked``
  (``ControlOwner`` says who holds it) until the holder's session ends. Reading and
  browsing stay open to every session.
- **Abort**: ``Abort()`` (any session, no lease needed: stopping is always allowed) stops
  the running motion at the backend's next sample; so do the end of the commanding
  session and the server's own stop. The aborted ``ExecuteTrajectory`` returns
  ``BadOperationAbandoned`` (``BadShutdown`` when the server stops).

A failed command sets ``State = Error`` and ``LastError`` (one line); the next
successful command clears both. Status codes: ``BadInvalidArgument`` (malformed
arguments, a segment outside the robot's limits), ``BadLocked`` (another session holds
the lease), ``BadInvalidState`` (the backend refused, e.g. a segment that does not start
at the joint state, a target it did not reach), ``BadOperationAbandoned`` /
``BadShutdown`` (aborted), ``BadNoCommunication`` (the backend lost its connection),
``BadInternalError`` (anything else).

:class:`ServerThread` runs a server on a background event loop (tests, benchmarks);
``sbc serve`` runs :func:`serve` in the foreground.

The server is built in layers, one file each: the backend and its worker thread
(:mod:`~interfaces.opcua.server_backend`, :mod:`~interfaces.opcua.server_worker`), the
address space (:mod:`~interfaces.opcua.server_space`), the control lease
(:mod:`~interfaces.opcua.server_lease`) and the methods
(:mod:`~interfaces.opcua.server_methods`); this module puts them together and starts
and stops the server.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from typing import Any

from interfaces.opcua import model as m
from interfaces.opcua.loop import LoopThread
from interfaces.opcua.security import (
    SERVER_APPLICATION_URI,
    Credentials,
    Identity,
    TrustList,
    check_cert_dir,
    load_identity,
    make_user_manager,
)
from interfaces.opcua.server_backend import STOP_GRACE_S, STOP_STEP_S
from interfaces.opcua.server_lease import LEASE_POLL_S, _track_callers
from interfaces.opcua.server_methods import ABORT_WAIT_S, _Methods
from interfaces.opcua.server_worker import (
    YIELD_EVERY_S,
    AbortableSegment,
    MotionAborted,
    _StopFlag,
    _Worker,
)
from sbc.kernel.contracts import Interface
from sbc.kernel.errors import ConfigError
from sbc.kernel.feed import check_seed

__all__ = [
    "ABORT_WAIT_S",
    "LEASE_POLL_S",
    "STOP_GRACE_S",
    "STOP_STEP_S",
    "YIELD_EVERY_S",
    "AbortableSegment",
    "CellServer",
    "MotionAborted",
    "ServerThread",
    "quiet_asyncua",
    "serve",
]

log = logging.getLogger("sbc.interfaces.opcua.server")


def quiet_asyncua() -> None:
    """Keep asyncua's own logging at ERROR: at DEBUG it dumps whole requests (user
    tokens included), at INFO it reports every node it creates, and its warnings repeat
    what our one-line errors say (a refused login, a closed connection)."""
    lg = logging.getLogger("asyncua")
    if lg.level == logging.NOTSET or lg.level < logging.ERROR:
        lg.setLevel(logging.ERROR)


class CellServer(_Methods):
    """An OPC UA server in front of one backend.

    Args:
        interface: Registered name of the backend to serve (``pybullet``, ``kinematic``).
        product: The product (``sbc.kernel.product.Product``).
        cell: The cell (:class:`~sbc.kernel.contracts.CellSpec`).
        robot: The robot (:class:`~sbc.kernel.contracts.RobotSpec`: its name names the motion
            device, its joints the axes, its limits bound every trajectory).
        motion: The process model's motion model, for the backend it serves
            (``ProcessModel.motion_model()``; the kinematic and PyBullet backends need it).
        seed: Seed of the belt's part feed at start (a client's ``Reset`` replaces it).
        endpoint: ``opc.tcp://HOST:PORT`` to listen on (port 0: any free port).
        credentials: The one user accepted; None accepts anyone, anonymous included
            (``--insecure``).
        backend_options: Extra options for the backend (e.g. ``gui=True``).
        cert_dir: Folder of the server's certificate and key (made on first use); None:
            an ephemeral certificate.
        trust_dir: Folder of trusted client certificates; given, only signed and
            encrypted channels with a trusted client certificate are accepted.
        wrap_backend: Called with the new backend (not yet connected); what it returns
            is served instead (``sbc serve --view`` shows the cell with it).

    Raises:
        ConfigError: for a bad seed, endpoint or folder -- before anything starts.
    """

    def __init__(
        self,
        interface: str,
        *,
        product: Any,
        cell: Any,
        robot: Any,
        motion: Any = None,
        seed: int,
        endpoint: str = m.DEFAULT_ENDPOINT,
        credentials: Credentials | None,
        backend_options: dict[str, Any] | None = None,
        cert_dir: str | None = None,
        trust_dir: str | None = None,
        wrap_backend: Callable[[Interface], Interface] | None = None,
    ) -> None:
        if interface == "opcua":
            raise ConfigError("--interface: the server cannot serve the opcua client itself")
        self.seed = check_seed(seed, "--seed")
        self.host, self.port = m.parse_endpoint(endpoint)
        self.cert_dir = check_cert_dir(cert_dir)
        self.trust = (
            TrustList(folders=[trust_dir], flags=("--trust-dir", "--trust-dir"))
            if trust_dir is not None
            else None
        )
        self.interface = interface
        self.product = product
        self.cell = cell
        self.robot = robot
        self.motion = motion
        self.credentials = credentials
        self.backend_options = dict(backend_options or {})
        self.wrap_backend = wrap_backend
        self.joint_names = tuple(robot.joint_names)
        self.robot_name = str(getattr(robot, "name", "robot")) or "robot"
        #: Number of method calls served (successful or not).
        self.calls = 0
        #: The server's own certificate (after :meth:`start`).
        self.identity: Identity | None = None
        self._backend: Interface | None = None
        self._seeded = False
        self._server: Any = None
        self._worker: _Worker | None = None
        self._lock: asyncio.Lock | None = None
        self._nodes: dict[str, Any] = {}
        self._stop = _StopFlag()
        self._stopping = False
        self._moving = False
        self._idle: asyncio.Event | None = None
        self._holder: Any = None  # the asyncua session holding the control lease
        self._owner = ""
        self._watch: asyncio.Task[None] | None = None

    @property
    def endpoint(self) -> str:
        """The endpoint clients connect to (the actual port once started)."""
        return m.format_endpoint(self.host, self.port)

    # -- lifecycle -------------------------------------------------------------------
    async def start(self) -> None:
        """Connect the backend, build the address space and start listening.

        Raises:
            ConfigError: if asyncua is missing, the certificate folder is unusable or the
                endpoint cannot be bound.
            InterfaceError: if the backend cannot be created or connected.
        """
        m.require_asyncua()
        from asyncua import Server, ua

        quiet_asyncua()
        self._lock = asyncio.Lock()
        self._idle = asyncio.Event()
        self._idle.set()
        self._worker = _Worker("sbc-opcua-backend")
        self.identity = await asyncio.get_running_loop().run_in_executor(
            None, lambda: load_identity(self.cert_dir, "server", SERVER_APPLICATION_URI, self.host)
        )
        await self._in_worker(self._new_backend)
        server = Server(user_manager=make_user_manager(self.credentials, self.trust))
        await server.init()
        _track_callers(server.iserver)
        server.set_endpoint(f"{self.endpoint}/")
        server.set_server_name(f"SBC virtual controller ({self.interface})")
        await server.set_application_uri(SERVER_APPLICATION_URI)
        server.product_uri = "urn:sbc"
        server.manufacturer_name = "SBC"
        tokens: list[type] = [ua.UserNameIdentityToken]
        if self.credentials is None:
            tokens.insert(0, ua.AnonymousIdentityToken)
        server.set_identity_tokens(tokens)
        # The password token is RSA-encrypted with this certificate even on the unsigned
        # channel, and clients may choose a signed and encrypted one.
        server.iserver.certificate = self.identity.certificate
        server.iserver.private_key = self.identity.key
        policies = [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt]
        if self.trust is None:
            policies.insert(0, ua.SecurityPolicyType.NoSecurity)
        else:
            # Only channels signed with a client certificate can be checked against it.
            server.set_certificate_validator(self._validate_client)
        server.set_security_policy(policies)
        self._server = server
        await self._build(server)
        await self._refresh()
        # asyncua logs a traceback before it re-raises a bind failure; we report it once.
        start_log = logging.getLogger("asyncua.server.server")
        level = start_log.level
        start_log.setLevel(logging.CRITICAL)
        try:
            await server.start()
        except OSError as exc:
            self._server = None
            await self._close_backend()
            raise ConfigError(
                f"--endpoint: cannot listen on {self.endpoint}: {exc.strerror}"
            ) from None
        finally:
            start_log.setLevel(level)
        if self.port == 0 and server.bserver is not None:
            self.port = int(server.bserver.port)
        self._watch = asyncio.create_task(self._watch_lease())
        log.info("serving %s on %s (seed %d)", self.interface, self.endpoint, self.seed)

    async def stop(self) -> bool:
        """Stop the motion, stop listening, close the backend (idempotent).

        Every step is bounded (:data:`STOP_STEP_S`), so this returns in a few seconds
        whatever the backend does.

        Returns:
            True if everything stopped; False if the backend's worker was still busy and
            had to be abandoned (a backend stuck in a call).
        """
        self._stopping = True
        self._stop.set("the server is stopping", shutdown=True)
        if self._watch is not None:
            self._watch.cancel()
            self._watch = None
        if self._lock is not None and self._lock.locked():
            # Let the aborted command answer its client before the connections close.
            try:
                await asyncio.wait_for(self._lock.acquire(), STOP_STEP_S)
                self._lock.release()
            except asyncio.TimeoutError:
                log.warning("stopping: the running command did not end within %.0f s", STOP_STEP_S)
        server, self._server = self._server, None
        if server is not None:
            # asyncua's stop waits for its once-a-second clock task to wake up; end it now.
            clock = getattr(server.iserver, "time_task", None)
            if clock is not None:
                clock.cancel()
                server.iserver.time_task = None
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await clock
            try:
                await asyncio.wait_for(server.stop(), STOP_STEP_S)
            except Exception as exc:  # a half-started or hanging server; nothing to save
                log.debug("server stop: %r", exc)
        return await self._close_backend()


class ServerThread:
    """A :class:`CellServer` running on a background event loop.

    For tests and benchmarks: ``with ServerThread(...) as endpoint: ...``. Arguments are
    those of :class:`CellServer`.
    """

    def __init__(self, interface: str, **kwargs: Any) -> None:
        self.server = CellServer(interface, **kwargs)
        self._loop: LoopThread | None = None

    def start(self, timeout_s: float = 60.0) -> str:
        """Start and wait until the server listens; returns its endpoint.

        Raises:
            SBCError: whatever :meth:`CellServer.start` raised.
        """
        self._loop = LoopThread("sbc-opcua-server")
        try:
            self._loop.run(self.server.start(), timeout_s)
        except BaseException:
            self.stop()
            raise
        return self.server.endpoint

    def stop(self, timeout_s: float = 30.0) -> bool:
        """Stop the server and its loop (idempotent); True if it stopped cleanly."""
        loop, self._loop = self._loop, None
        if loop is None:
            return True
        try:
            return bool(loop.run(self.server.stop(), timeout_s))
        finally:
            loop.stop()

    def __enter__(self) -> str:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


async def serve(server: CellServer, stop: asyncio.Event, on_ready: Callable[[], None]) -> bool:
    """Start ``server``, call ``on_ready()``, serve until ``stop`` is set, then stop.

    Returns:
        :meth:`CellServer.stop`'s verdict: True if everything stopped cleanly.
    """
    try:
        await server.start()
        on_ready()
        await stop.wait()
    finally:
        clean = await server.stop()
    return clean
