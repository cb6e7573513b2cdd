"""The virtual controller: an OPC UA server that exposes a backend through the model.

:class:`CellServer` owns one backend (PyBullet, kinematic, any registered
:class:`~sbc.contracts.Interface`), connected at start with the seed it was given, and
serves it through the information model of :mod:`interfaces.opcua.model`. Every method
call runs the backend in one private worker thread (backends are not thread-safe and a
PyBullet segment must not block the server's event loop), then refreshes every variable
from the backend's *measurements* before it returns, so a client that reads after a
call sees the cell as it is after that command.

A failed command sets ``State = Error`` and ``LastError`` (one line) and returns a Bad
status code: ``BadInvalidArgument`` (malformed arguments), ``BadOutOfRange`` (a bad
seed), ``BadNoCommunication`` (the backend's connection is lost), ``BadInvalidState``
(the backend refused: :class:`~sbc.errors.InterfaceError`), ``BadInternalError``
(anything else). The next successful command clears both.

:class:`ServerThread` runs a server in a background thread (tests, benchmarks); ``sbc
serve`` runs :func:`serve` in the foreground.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import threading
from collections.abc import Callable, Sequence
from typing import Any

from interfaces.opcua import model as m
from interfaces.opcua.security import (
    SERVER_APPLICATION_URI,
    Credentials,
    ephemeral_certificate,
    make_user_manager,
)
from sbc.contracts import Interface
from sbc.errors import ConfigError, ConnectionLostError, InterfaceError, SBCError

log = logging.getLogger("sbc.interfaces.opcua.server")


def quiet_asyncua() -> None:
    """Keep asyncua's own logging at ERROR: at DEBUG it dumps whole requests (user
    tokens included), at INFO it reports every node it creates, and its warnings repeat
    what our one-line errors say (a refused login, a closed connection)."""
    lg = logging.getLogger("asyncua")
    if lg.level == logging.NOTSET or lg.level < logging.ERROR:
        lg.setLevel(logging.ERROR)


class CellServer:
    """An OPC UA server in front of one backend.

    Args:
        interface: Registered name of the backend to serve (``pybullet``, ``kinematic``).
        product: The product (``sbc.product.Product``).
        layout: The cell layout.
        robot: The robot model (its name names the motion device, its joints the axes).
        seed: Seed of the belt's part feed at start (a client's ``Reset`` replaces it).
        endpoint: ``opc.tcp://HOST:PORT`` to listen on (port 0: any free port).
        credentials: The one user accepted; None accepts anyone, anonymous included
            (``--insecure``).
        backend_options: Extra options for the backend (e.g. ``gui=True``).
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
    ) -> None:
        if interface == "opcua":
            raise ConfigError("--interface: the server cannot serve the opcua client itself")
        if type(seed) is not int or seed < 0:
            raise ConfigError(f"--seed: expected a non-negative integer, got {seed!r}")
        self.host, self.port = m.parse_endpoint(endpoint)
        self.interface = interface
        self.product = product
        self.cell = cell
        self.robot = robot
        self.seed = seed
        self.credentials = credentials
        self.backend_options = dict(backend_options or {})
        self.joint_names = tuple(robot.joint_names)
        self.robot_name = str(getattr(robot, "name", "robot")) or "robot"
        #: Number of method calls served (successful or not).
        self.calls = 0
        self._backend: Interface | None = None
        self._seeded = False
        self._server: Any = None
        self._worker: concurrent.futures.ThreadPoolExecutor | None = None
        self._lock: asyncio.Lock | None = None
        self._vars: dict[str, Any] = {}
        self._axis_vars: list[tuple[Any, Any]] = []

    @property
    def endpoint(self) -> str:
        """The endpoint clients connect to (the actual port once started)."""
        return m.format_endpoint(self.host, self.port)

    # -- lifecycle -------------------------------------------------------------------
    async def start(self) -> None:
        """Connect the backend, build the address space and start listening.

        Raises:
            ConfigError: if asyncua is missing or the endpoint cannot be bound.
            InterfaceError: if the backend cannot be created or connected.
        """
        m.require_asyncua()
        from asyncua import Server, ua

        quiet_asyncua()
        self._lock = asyncio.Lock()
        self._worker = concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix="sbc-opcua-backend"
        )
        await self._in_worker(self._new_backend)
        server = Server(user_manager=make_user_manager(self.credentials))
        await server.init()
        server.set_endpoint(f"{self.endpoint}/")
        server.set_server_name(f"SBC virtual controller ({self.interface})")
        await server.set_application_uri(SERVER_APPLICATION_URI)
        server.product_uri = "urn:sbc"
        server.manufacturer_name = "SBC"
        tokens = [ua.UserNameIdentityToken]
        if self.credentials is None:
            tokens.insert(0, ua.AnonymousIdentityToken)
        server.set_identity_tokens(tokens)
        # An ephemeral certificate: the password token is RSA-encrypted with it even on
        # the unsigned channel, and clients may choose a signed+encrypted channel.
        cert, key = await asyncio.get_running_loop().run_in_executor(
            None, lambda: ephemeral_certificate(SERVER_APPLICATION_URI, self.host, server=True)
        )
        server.iserver.certificate = cert
        server.iserver.private_key = key
        server.set_security_policy(
            [
                ua.SecurityPolicyType.NoSecurity,
                ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt,
            ]
        )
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
            await self._close_backend()
            raise ConfigError(
                f"--endpoint: cannot listen on {self.endpoint}: {exc.strerror}"
            ) from None
        finally:
            start_log.setLevel(level)
        if self.port == 0 and server.bserver is not None:
            self.port = int(server.bserver.port)
        log.info("serving %s on %s (seed %d)", self.interface, self.endpoint, self.seed)

    async def stop(self) -> None:
        """Stop listening and close the backend (idempotent)."""
        server, self._server = self._server, None
        if server is not None:
            try:
                await server.stop()
            except Exception as exc:  # a half-started server; nothing left to save
                log.debug("server stop: %r", exc)
        await self._close_backend()

    async def _close_backend(self) -> None:
        worker, self._worker = self._worker, None
        if worker is None:
            return

        def close() -> None:
            if self._backend is not None:
                self._backend.close()
                self._backend = None

        try:
            await asyncio.get_running_loop().run_in_executor(worker, close)
        finally:
            worker.shutdown(wait=True)

    async def _in_worker(self, fn: Callable[[], Any]) -> Any:
        assert self._worker is not None
        return await asyncio.get_running_loop().run_in_executor(self._worker, fn)

    def _new_backend(self) -> None:
        """(worker thread) Create and connect the backend, and start its first run."""
        from interfaces import create_interface

        backend = create_interface(
            self.interface, product=self.product, cell=self.cell, robot=self.robot,
            **self.backend_options,
        )  # fmt: skip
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
    async def _build(self, server: Any) -> None:
        from asyncua import ua

        idx = await server.register_namespace(m.NAMESPACE_URI)
        vt = ua.VariantType

        def nid(path: Sequence[str]) -> Any:
            return ua.NodeId(m.node_id_string(path), idx)

        async def obj(parent: Any, path: tuple[str, ...], folder: bool = False) -> Any:
            if folder:
                return await parent.add_folder(nid(path), ua.QualifiedName(path[-1], idx))
            return await parent.add_object(nid(path), ua.QualifiedName(path[-1], idx))

        async def var(
            parent: Any, path: tuple[str, ...], value: Any, vtype: Any, key: str | None = None
        ) -> Any:
            node = await parent.add_variable(
                nid(path), ua.QualifiedName(path[-1], idx), ua.Variant(value, vtype)
            )
            if isinstance(value, list):
                await node.write_value_rank(1)
                await node.write_array_dimensions([0])
            if key is not None:
                self._vars[key] = (node, vtype)
            return node

        def arg(name: str, vtype: Any, array: bool, doc: str) -> Any:
            a = ua.Argument()
            a.Name = name
            a.DataType = ua.NodeId(getattr(ua.ObjectIds, vtype.name))
            a.ValueRank = 1 if array else -1
            a.ArrayDimensions = [0] if array else []
            a.Description = ua.LocalizedText(doc)
            return a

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

        objects = server.nodes.objects
        # OPC 40010: MotionDeviceSystem / MotionDevices / <robot> / Axes / <joint>.
        mds = await obj(objects, (m.MOTION_DEVICE_SYSTEM,))
        devices = await obj(mds, (m.MOTION_DEVICE_SYSTEM, m.MOTION_DEVICES), folder=True)
        rpath = m.robot_path(self.robot_name)
        robot = await obj(devices, rpath)
        rps = await obj(robot, (*rpath, m.PARAMETER_SET))
        await var(
            rps, (*rpath, m.PARAMETER_SET, m.V_JOINT_NAMES), list(self.joint_names), vt.String
        )
        await var(rps, (*rpath, m.PARAMETER_SET, m.V_STATE), m.STATE_IDLE, vt.String, "state")
        axes = await obj(robot, (*rpath, m.AXES), folder=True)
        for joint in self.joint_names:
            apath = (*rpath, m.AXES, joint)
            axis = await obj(axes, apath)
            aps = await obj(axis, (*apath, m.PARAMETER_SET))
            pos = await var(aps, (*apath, m.PARAMETER_SET, m.V_ACTUAL_POSITION), 0.0, vt.Double)
            spd = await var(aps, (*apath, m.PARAMETER_SET, m.V_ACTUAL_SPEED), 0.0, vt.Double)
            await unit(pos, (*apath, m.PARAMETER_SET, m.V_ACTUAL_POSITION), m.UNIT_RAD)
            await unit(spd, (*apath, m.PARAMETER_SET, m.V_ACTUAL_SPEED), m.UNIT_RAD_S)
            self._axis_vars.append((pos, spd))
        await robot.add_method(
            nid((*rpath, m.M_EXECUTE_TRAJECTORY)),
            ua.QualifiedName(m.M_EXECUTE_TRAJECTORY, idx),
            self._m_execute_trajectory,
            [
                arg("JointNames", vt.String, True, "joint order of every sample"),
                arg("Times", vt.Double, True, "sample times [s], 0 first, strictly increasing"),
                arg("Positions", vt.Double, True, "positions [rad], sample-major"),
                arg("Velocities", vt.Double, True, "velocities [rad/s], sample-major"),
            ],
            [],
        )
        gpath = (*rpath, m.GRIPPER)
        gripper = await obj(robot, gpath)
        gps = await obj(gripper, (*gpath, m.PARAMETER_SET))
        await var(gps, (*gpath, m.PARAMETER_SET, m.V_HELD_PART), 0, vt.Int32, "held")
        await gripper.add_method(
            nid((*gpath, m.M_OPEN)), ua.QualifiedName(m.M_OPEN, idx), self._m_open, [], []
        )
        await gripper.add_method(
            nid((*gpath, m.M_CLOSE)),
            ua.QualifiedName(m.M_CLOSE, idx),
            self._m_close,
            [arg("Part", vt.Int32, False, "the part expected under the TCP (0: none)")],
            [],
        )
        # OPC 40010: MotionDeviceSystem / Controllers / <controller>.
        controllers = await obj(mds, (m.MOTION_DEVICE_SYSTEM, m.CONTROLLERS), folder=True)
        cpath = m.CONTROLLER_PATH
        ctrl = await obj(controllers, cpath)
        cps = await obj(ctrl, (*cpath, m.PARAMETER_SET))
        await var(cps, (*cpath, m.PARAMETER_SET, m.V_BACKEND), self.interface, vt.String)
        await var(cps, (*cpath, m.PARAMETER_SET, m.V_SEED), self.seed, vt.Int64, "seed")
        await var(cps, (*cpath, m.PARAMETER_SET, m.V_LAST_ERROR), "", vt.String, "error")
        await ctrl.add_method(
            nid((*cpath, m.M_RESET)),
            ua.QualifiedName(m.M_RESET, idx),
            self._m_reset,
            [arg("Seed", vt.Int64, False, "seed of the belt's part feed (>= 0)")],
            [],
        )
        # The cell's peripherals (not in OPC 40010): belt, assembly station, clock.
        cell = await obj(objects, m.CELL_PATH)
        cellps = await obj(cell, (*m.CELL_PATH, m.PARAMETER_SET))
        await var(
            cellps, (*m.CELL_PATH, m.PARAMETER_SET, m.V_NUM_PARTS), self.product.n_parts, vt.Int32
        )
        await var(
            cellps, (*m.CELL_PATH, m.PARAMETER_SET, m.V_NUM_TLS), int(self.cell.tls), vt.Int32
        )
        belt = await obj(cell, m.BELT_PATH)
        bps = await obj(belt, (*m.BELT_PATH, m.PARAMETER_SET))
        await var(bps, (*m.BELT_PATH, m.PARAMETER_SET, m.V_TL_PARTS), [0], vt.Int32, "tl")
        await belt.add_method(
            nid((*m.BELT_PATH, m.M_ADVANCE)),
            ua.QualifiedName(m.M_ADVANCE, idx),
            self._m_advance,
            [],
            [],
        )
        station = await obj(cell, m.STATION_PATH)
        sps = await obj(station, (*m.STATION_PATH, m.PARAMETER_SET))
        await var(
            sps, (*m.STATION_PATH, m.PARAMETER_SET, m.V_MOUNTED_PARTS), [0], vt.Int32, "mounted"
        )
        clock = await obj(cell, m.CLOCK_PATH)
        kps = await obj(clock, (*m.CLOCK_PATH, m.PARAMETER_SET))
        await var(kps, (*m.CLOCK_PATH, m.PARAMETER_SET, m.V_SIM_TIME), 0.0, vt.Double, "time")
        # Placeholders above only fix the array types; the real values follow.

    async def _write(self, key: str, value: Any) -> None:
        from asyncua import ua

        node, vtype = self._vars[key]
        await self._server.write_attribute_value(
            node.nodeid, ua.DataValue(ua.Variant(value, vtype))
        )

    async def _refresh(self) -> None:
        """Copy the backend's measurements into the variables."""
        from asyncua import ua

        backend = self._require_backend()

        def measure() -> tuple[Any, Any, float]:
            return backend.read_joint_state(), backend.observe(), float(backend.sim_time_s)

        js, obs, t = await self._in_worker(measure)
        dbl = ua.VariantType.Double
        for (pos, spd), q, dq in zip(
            self._axis_vars, js.positions_rad, js.velocities_rad_s, strict=True
        ):
            await self._server.write_attribute_value(
                pos.nodeid, ua.DataValue(ua.Variant(float(q), dbl))
            )
            await self._server.write_attribute_value(
                spd.nodeid, ua.DataValue(ua.Variant(float(dq), dbl))
            )
        await self._write("tl", [int(p) for p in obs.tl_parts])
        await self._write("mounted", [int(p) for p in obs.mounted_parts])
        await self._write("held", int(obs.held_part))
        await self._write("time", t)
        await self._write("seed", self.seed)

    # -- methods ---------------------------------------------------------------------
    async def _command(self, what: str, fn: Callable[[], Any], *, moving: bool = False) -> Any:
        """Run ``fn`` on the backend, refresh the variables, map failures to a status."""
        from asyncua import ua

        assert self._lock is not None
        self.calls += 1
        async with self._lock:
            try:
                if moving:
                    await self._write("state", m.STATE_MOVING)
                await self._in_worker(fn)
                await self._refresh()
            except Exception as exc:
                code, message = _status_of(exc)
                log.warning("%s failed: %s", what, message)
                await self._write("error", f"{what}: {message}")
                await self._write("state", m.STATE_ERROR)
                try:
                    await self._refresh()  # what the cell looks like after the failure
                except Exception as again:
                    log.debug("refresh after a failure: %r", again)
                return ua.StatusCode(code)
            await self._write("error", "")
            await self._write("state", m.STATE_IDLE)
            return []

    async def _m_execute_trajectory(
        self, parent: Any, names: Any, times: Any, positions: Any, velocities: Any
    ) -> Any:
        def execute() -> None:
            # Malformed arrays raise ValueError -> BadInvalidArgument.
            seg = m.decode_segment(
                _value(names), _value(times), _value(positions), _value(velocities)
            )
            self._require_run().execute_segment(seg)

        return await self._command(m.M_EXECUTE_TRAJECTORY, execute, moving=True)

    async def _m_open(self, parent: Any) -> Any:
        return await self._command("Gripper.Open", lambda: self._require_run().open_gripper())

    async def _m_close(self, parent: Any, part: Any) -> Any:
        p = _value(part)
        p = int(p) if p is not None else 0
        return await self._command("Gripper.Close", lambda: self._require_run().close_gripper(p))

    async def _m_advance(self, parent: Any) -> Any:
        return await self._command("Belt.Advance", lambda: self._require_run().advance_belt())

    async def _m_reset(self, parent: Any, seed: Any) -> Any:
        s = _value(seed)

        def reset() -> None:
            if type(s) is not int or s < 0:
                raise ConfigError(f"Seed must be a non-negative integer, got {s!r}")
            self._reset(s)
            log.info("reset: seed %d", s)

        return await self._command(m.M_RESET, reset)


def _value(v: Any) -> Any:
    """The Python value of a method argument (asyncua passes Variants)."""
    return getattr(v, "Value", v)


def _status_of(exc: BaseException) -> tuple[int, str]:
    """The status code and one-line message a backend failure is reported with."""
    from asyncua import ua

    message = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, ConnectionLostError):
        return ua.StatusCodes.BadNoCommunication, message
    if isinstance(exc, ConfigError):
        return ua.StatusCodes.BadOutOfRange, message
    if isinstance(exc, SBCError):
        return ua.StatusCodes.BadInvalidState, message
    if isinstance(exc, (ValueError, TypeError)):
        return ua.StatusCodes.BadInvalidArgument, message
    return ua.StatusCodes.BadInternalError, f"{type(exc).__name__}: {message}"


class ServerThread:
    """A :class:`CellServer` running in a background thread with its own event loop.

    For tests and benchmarks: ``with ServerThread(...) as endpoint: ...``. Arguments are
    those of :class:`CellServer`.
    """

    def __init__(self, interface: str, **kwargs: Any) -> None:
        self.server = CellServer(interface, **kwargs)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._stopped: asyncio.Event | None = None

    def start(self, timeout_s: float = 60.0) -> str:
        """Start and wait until the server listens; returns its endpoint.

        Raises:
            SBCError: whatever :meth:`CellServer.start` raised.
        """
        ready: concurrent.futures.Future[None] = concurrent.futures.Future()

        async def main() -> None:
            self._stopped = asyncio.Event()
            try:
                await self.server.start()
            except BaseException as exc:
                ready.set_exception(exc)
                await self.server.stop()
                return
            ready.set_result(None)
            try:
                await self._stopped.wait()
            finally:
                await self.server.stop()

        def run() -> None:
            self._loop = asyncio.new_event_loop()
            try:
                self._loop.run_until_complete(main())
            finally:
                self._loop.close()

        self._thread = threading.Thread(target=run, name="sbc-opcua-server", daemon=True)
        self._thread.start()
        ready.result(timeout_s)
        return self.server.endpoint

    def stop(self, timeout_s: float = 30.0) -> None:
        """Stop the server and wait for its thread (idempotent)."""
        if self._thread is None:
            return
        loop, stopped = self._loop, self._stopped
        if loop is not None and stopped is not None and not loop.is_closed():
            loop.call_soon_threadsafe(stopped.set)
        self._thread.join(timeout_s)
        self._thread = None

    def __enter__(self) -> str:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


async def serve(server: CellServer, stop: asyncio.Event, on_ready: Callable[[], None]) -> None:
    """Start ``server``, call ``on_ready()``, serve until ``stop`` is set, then stop."""
    try:
        await server.start()
        on_ready()
        await stop.wait()
    finally:
        await server.stop()
