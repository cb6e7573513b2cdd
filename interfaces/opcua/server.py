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
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import contextvars
import logging
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from interfaces.opcua import model as m
from interfaces.opcua.loop import LoopThread
from interfaces.opcua.security import (
    SERVER_APPLICATION_URI,
    Credentials,
    Identity,
    TrustList,
    check_cert_dir,
    describe_certificate,
    load_identity,
    make_user_manager,
)
from sbc.kernel.contracts import Interface, check_segment
from sbc.kernel.errors import (
    ConfigError,
    ConnectionLostError,
    InterfaceError,
    SBCError,
    SegmentError,
)
from sbc.kernel.feed import check_seed

log = logging.getLogger("sbc.interfaces.opcua.server")

#: How long a stopping server waits for each of: the running command to end, asyncua to
#: close its connections, the backend to close [s]. ``sbc serve`` exits by force after
#: :data:`STOP_GRACE_S` whatever happens.
STOP_STEP_S = 1.0
#: Longest graceful stop of ``sbc serve`` before it exits by force [s] (its three steps
#: take at most 3 x STOP_STEP_S).
STOP_GRACE_S = 4.0
#: How long ``Abort()`` waits for the motion to stop before it reports failure [s].
ABORT_WAIT_S = 5.0
#: Interval at which the server notices that the lease holder's session ended [s].
LEASE_POLL_S = 0.2

#: The asyncua session a method call came in on (set for the duration of each Call).
_CALLER: contextvars.ContextVar[Any] = contextvars.ContextVar("sbc_opcua_caller", default=None)

#: Argument names of ExecuteTrajectory by :attr:`sbc.kernel.errors.SegmentError.field`.
_SEGMENT_FIELDS = {"joint_names": 0, "times": 1, "positions": 2, "velocities": 3}


def quiet_asyncua() -> None:
    """Keep asyncua's own logging at ERROR: at DEBUG it dumps whole requests (user
    tokens included), at INFO it reports every node it creates, and its warnings repeat
    what our one-line errors say (a refused login, a closed connection)."""
    lg = logging.getLogger("asyncua")
    if lg.level == logging.NOTSET or lg.level < logging.ERROR:
        lg.setLevel(logging.ERROR)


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
class AbortableSegment(m.WireSegment):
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


class CellServer:
    """An OPC UA server in front of one backend.

    Args:
        interface: Registered name of the backend to serve (``pybullet``, ``kinematic``).
        product: The product (``sbc.kernel.product.Product``).
        cell: The cell (:class:`~sbc.kernel.contracts.CellSpec`).
        robot: The robot (:class:`~sbc.kernel.contracts.RobotSpec`: its name names the motion
            device, its joints the axes, its limits bound every trajectory).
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
        tokens = [ua.UserNameIdentityToken]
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
            **self.backend_options,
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

    # -- address space ---------------------------------------------------------------
    def _initial(self, key: str) -> Any:
        """The value a variable starts with (the measured ones follow at refresh)."""
        values = {
            "joint_names": list(self.joint_names),
            "lower": [float(x) for x in self.robot.lower_rad],
            "upper": [float(x) for x in self.robot.upper_rad],
            "max_velocity": [float(x) for x in self.robot.max_velocity_rad_s],
            "state": m.STATE_IDLE,
            "held": 0,
            "backend": self.interface,
            "seed": self.seed,
            "error": "",
            "owner": "",
            "n_parts": int(self.product.n_parts),
            "n_tls": int(self.cell.tls),
            "tl": [0] * int(self.cell.tls),
            "mounted": [0],  # placeholders fix the array type; refresh writes the values
            "time": 0.0,
        }
        return values.get(key.split(":")[0], 0.0)

    async def _build(self, server: Any) -> None:
        """The address space, row by row from :data:`~interfaces.opcua.model.NODES`."""
        from asyncua import ua

        idx = await server.register_namespace(m.NAMESPACE_URI)
        vt = ua.VariantType

        def nid(path: Sequence[str]) -> Any:
            return ua.NodeId(m.node_id_string(path), idx)

        def arg(a: m.Arg) -> Any:
            out = ua.Argument()
            out.Name = a.name
            out.DataType = ua.NodeId(getattr(ua.ObjectIds, a.vtype))
            out.ValueRank = 1 if a.array else -1
            out.ArrayDimensions = [0] if a.array else []
            out.Description = ua.LocalizedText(a.doc)
            return out

        async def unit(node: Any, path: tuple[str, ...], spec: tuple[str, str, str]) -> None:
            code, short, long_name = spec
            eu = ua.EUInformation(
                NamespaceUri=m.UNECE_NAMESPACE,
                UnitId=m.unece_unit_id(code),
                DisplayName=ua.LocalizedText(short),
                Description=ua.LocalizedText(long_name),
            )
            await node.add_property(
                nid((*path, "EngineeringUnits")), ua.QualifiedName("EngineeringUnits", 0), eu
            )

        by_path: dict[tuple[str, ...], Any] = {}
        for key, row, path in m.address_space(self.robot_name, self.joint_names):
            parent = by_path.get(path[:-1], server.nodes.objects)
            name = ua.QualifiedName(path[-1], idx)
            if row.kind == m.FOLDER:
                node = await parent.add_folder(nid(path), name)
            elif row.kind == m.OBJECT:
                node = await parent.add_object(nid(path), name)
            elif row.kind == m.VARIABLE:
                vtype = getattr(vt, row.vtype)
                node = await parent.add_variable(
                    nid(path), name, ua.Variant(self._initial(key), vtype)
                )
                if row.array:
                    await node.write_value_rank(1)
                    await node.write_array_dimensions([0])
                if row.unit is not None:
                    await unit(node, path, row.unit)
            else:
                node = await parent.add_method(
                    nid(path), name, self._handler(row), [arg(a) for a in row.args], []
                )
            if row.doc:
                await node.write_attribute(
                    ua.AttributeIds.Description,
                    ua.DataValue(ua.Variant(ua.LocalizedText(row.doc), vt.LocalizedText)),
                )
            by_path[path] = node
            self._nodes[key] = (node, row)

    def _handler(self, row: m.Node) -> Callable[..., Any]:
        # asyncua awaits a method callback only if it is a coroutine function, and passes
        # the arguments as they came: any count, any type (checked in _dispatch).
        async def call(parent: Any, *args: Any) -> Any:
            return await self._dispatch(row, args)

        return call

    async def _write(self, key: str, value: Any) -> None:
        from asyncua import ua

        node, row = self._nodes[key]
        await self._server.write_attribute_value(
            node.nodeid, ua.DataValue(ua.Variant(value, getattr(ua.VariantType, row.vtype)))
        )

    async def _refresh(self) -> None:
        """Copy the backend's measurements into the variables."""
        backend = self._require_backend()

        def measure() -> tuple[Any, Any, float]:
            return backend.read_joint_state(), backend.observe(), float(backend.sim_time_s)

        js, obs, t = await self._in_worker(measure)
        for joint, q, dq in zip(
            self.joint_names, js.positions_rad, js.velocities_rad_s, strict=True
        ):
            await self._write(f"q:{joint}", float(q))
            await self._write(f"dq:{joint}", float(dq))
        await self._write("tl", [int(p) for p in obs.tl_parts])
        await self._write("mounted", [int(p) for p in obs.mounted_parts])
        await self._write("held", int(obs.held_part))
        await self._write("time", t)
        await self._write("seed", self.seed)

    # -- certificates and the control lease ------------------------------------------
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

    # -- methods ---------------------------------------------------------------------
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
            return ua.StatusCode(ua.StatusCodes.BadLocked)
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
        result.StatusCode = ua.StatusCode(code)
        if row.args:
            required = sum(1 for a in row.args if not a.optional)
            n = sent if sent is not None and required <= sent <= len(row.args) else len(row.args)
            results = [ua.StatusCode(ua.StatusCodes.Good) for _ in range(n)]
            if index is not None and index < len(results):
                results[index] = ua.StatusCode(getattr(ua.StatusCodes, arg_code))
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
            return ua.StatusCode(ua.StatusCodes.BadInvalidArgument)
        assert self._idle is not None
        if not self._moving:
            return []
        self._stop.set(f"Abort() by {who}")
        log.warning("motion aborted by %s", who)
        try:
            await asyncio.wait_for(self._idle.wait(), ABORT_WAIT_S)
        except asyncio.TimeoutError:
            log.warning("Abort: the backend did not stop within %.0f s", ABORT_WAIT_S)
            return ua.StatusCode(ua.StatusCodes.BadInvalidState)
        return []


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


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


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
