"""The ``opcua`` backend: the :class:`~sbc.contracts.Interface` contract over OPC UA.

:class:`OpcUaInterface` drives any controller that exposes the information model of
:mod:`interfaces.opcua.model` (``sbc serve`` is one). The contract is synchronous, so
``asyncua``'s client runs in a private event-loop thread; every call waits at most
``timeout_s`` (a trajectory: ``timeout_s + 2 x its duration``, because a real controller
executes it in real time).

Failures: a lost connection, a timeout or a server whose backend lost its connection
raise :class:`~sbc.errors.ConnectionLostError` (after that every call fails fast until
``close()``/``connect()``); a refused login, a missing model or a command the controller
refuses raise :class:`~sbc.errors.InterfaceError` with the controller's ``LastError``.

The seed: the server's backend owns the part feed. ``connect()`` calls the controller's
``Reset(seed)``, which rebuilds the cell with this client's seed, so ``sbc run --seed S``
gives the same run as a direct backend. With ``reset=False`` the client attaches to the
cell as it is and requires the controller's ``Seed`` to equal its own.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import logging
import math
import threading
from collections.abc import Coroutine, Sequence
from typing import Any

from interfaces.opcua import model as m
from interfaces.opcua.security import (
    CLIENT_APPLICATION_URI,
    client_credentials,
    ephemeral_certificate,
)
from sbc.contracts import CellObservation, Interface, JointState, TrajectorySegment
from sbc.errors import ConfigError, ConnectionLostError, InterfaceError, SBCError
from sbc.feed import check_seed

log = logging.getLogger("sbc.interfaces.opcua.client")

#: Security modes of the channel: ``none`` (the password token is still RSA-encrypted
#: with the server's certificate) or ``sign-encrypt`` (Basic256Sha256, ephemeral client
#: certificate).
SECURITY_MODES = ("none", "sign-encrypt")

#: Interval of asyncua's keep-alive probe [s] (see ``_aconnect``).
WATCHDOG_S = 60.0

# Status codes (by name, resolved lazily) that mean the link or the cell is gone ...
_LOST = {
    "BadConnectionClosed",
    "BadSecureChannelClosed",
    "BadSecureChannelIdInvalid",
    "BadSessionClosed",
    "BadSessionIdInvalid",
    "BadCommunicationError",
    "BadNotConnected",
    "BadServerNotConnected",
    "BadServerHalted",
    "BadShutdown",
    "BadTimeout",
    "BadNoCommunication",
    "BadDisconnect",
    "BadTcpInternalError",
}
# ... and those that mean the server refused who we are.
_REFUSED = {
    "BadUserAccessDenied",
    "BadIdentityTokenRejected",
    "BadIdentityTokenInvalid",
    "BadSecurityPolicyRejected",
    "BadCertificateInvalid",
    "BadCertificateUntrusted",
    "BadSecurityChecksFailed",
}


class _LoopThread:
    """A private asyncio loop in a daemon thread; :meth:`run` blocks with a timeout."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(
            target=self.loop.run_forever, name="sbc-opcua-client", daemon=True
        )
        self.thread.start()

    def run(self, coro: Coroutine[Any, Any, Any], timeout_s: float) -> Any:
        """Run ``coro`` on the loop; raise ``TimeoutError`` after ``timeout_s``."""
        fut = asyncio.run_coroutine_threadsafe(asyncio.wait_for(coro, timeout_s), self.loop)
        try:
            # The inner wait_for cancels the coroutine; this outer bound only guards
            # against a loop that no longer runs at all.
            return fut.result(timeout_s + 2.0)
        except concurrent.futures.TimeoutError:
            fut.cancel()
            raise asyncio.TimeoutError from None

    def stop(self) -> None:
        """Cancel what still runs (asyncua's watchdogs), stop and close the loop."""

        async def cancel_all() -> None:
            me = asyncio.current_task()
            tasks = [t for t in asyncio.all_tasks() if t is not me]
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

        if self.loop.is_running():
            with contextlib.suppress(Exception):
                asyncio.run_coroutine_threadsafe(cancel_all(), self.loop).result(2.0)
            self.loop.call_soon_threadsafe(self.loop.stop)
            self.thread.join(2.0)
        if not self.loop.is_running():
            self.loop.close()


class OpcUaInterface(Interface):
    """A robot cell behind an OPC UA controller (``--interface opcua``).

    Args:
        product: The product (must match the controller's ``NumParts``).
        cell: The cell (its TL count must match ``NumTransferLocations``).
        robot: The robot (its joint names must match the controller's).
        endpoint: ``opc.tcp://HOST:PORT`` of the controller.
        user: User name (default ``SBC_OPCUA_USER``, else ``sbc`` when a password is
            available; neither: an anonymous session).
        password: Password, for programmatic use only (the CLI never takes one).
        password_file: File whose first line is the password (else
            ``SBC_OPCUA_PASSWORD``).
        timeout_s: Longest wait for any one call [s] (trajectories get more).
        rate_hz: Rate at which segments are sampled for the wire.
        reset: ``reset(seed)`` calls the controller's ``Reset(seed)`` (default); False
            attaches to the running cell and requires its seed to be ``seed``.
        security: ``none`` or ``sign-encrypt`` (see :data:`SECURITY_MODES`).

    Raises:
        ConfigError: for a bad endpoint, timeout, rate, security mode or credentials.
    """

    name = "opcua"

    def __init__(
        self,
        *,
        product: Any,
        cell: Any,
        robot: Any,
        endpoint: str = m.DEFAULT_ENDPOINT,
        user: str | None = None,
        password: str | None = None,
        password_file: str | None = None,
        timeout_s: float = 5.0,
        rate_hz: float = m.DEFAULT_RATE_HZ,
        reset: bool = True,
        security: str = "none",
    ) -> None:
        self.host, self.port = m.parse_endpoint(endpoint)
        if not (isinstance(timeout_s, (int, float)) and math.isfinite(timeout_s) and timeout_s > 0):
            raise ConfigError(
                f"--call-timeout: expected a positive number of seconds, got {timeout_s!r}"
            )
        if not (isinstance(rate_hz, (int, float)) and 10.0 <= rate_hz <= 10000.0):
            raise ConfigError(f"opcua interface: rate_hz must lie in 10..10000, got {rate_hz!r}")
        if security not in SECURITY_MODES:
            raise ConfigError(
                f"--security: expected one of {', '.join(SECURITY_MODES)}, got {security!r}"
            )
        self.endpoint = m.format_endpoint(self.host, self.port)
        self.product = product
        self.tls = int(cell.tls)
        self.seed: int | None = None
        self.timeout_s = float(timeout_s)
        self.rate_hz = float(rate_hz)
        self.reset_cell = bool(reset)
        self._controller_seed: int | None = None
        self.security = security
        self._names = tuple(robot.joint_names)
        self._robot_name = str(getattr(robot, "name", "") or "")
        self._credentials = client_credentials(user, password, password_file)
        #: Requests sent to the controller since construction (benchmarks).
        self.round_trips = 0
        self._loop: _LoopThread | None = None
        self._client: Any = None
        self._nodes: dict[str, Any] = {}
        self._axes: list[tuple[Any, Any]] = []
        self._broken: str | None = None

    # -- lifecycle -------------------------------------------------------------------
    def connect(self) -> None:
        """Open a session and check the controller's cell. Idempotent while connected.

        Raises:
            ConfigError: if asyncua is missing.
            ConnectionLostError: if the controller cannot be reached.
            InterfaceError: if the login is refused or the cell does not match.
        """
        if self._client is not None and self._broken is None:
            return
        self.close()
        m.require_asyncua()
        self._loop = _LoopThread()
        try:
            # Connecting takes several round trips (and a key for sign-encrypt).
            self._run(self._aconnect(), 3 * self.timeout_s, "connect")
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """End the session and stop the loop thread (idempotent, never raises)."""
        self.seed = None
        loop, client = self._loop, self._client
        self._loop, self._client = None, None
        self._nodes, self._axes = {}, []
        broken, self._broken = self._broken, None
        if loop is None:
            return
        if client is not None and broken is None and _alive(client):
            try:
                loop.run(client.disconnect(), min(self.timeout_s, 2.0))
            except BaseException as exc:  # the server may be gone; nothing to save
                log.debug("disconnect: %r", exc)
        loop.stop()

    # -- plumbing --------------------------------------------------------------------
    def _run(self, coro: Coroutine[Any, Any, Any], timeout_s: float, what: str) -> Any:
        """Run ``coro`` on the private loop; map every failure to an SBC error."""
        if self._loop is None:
            coro.close()
            raise InterfaceError("opcua interface: not connected (call connect() first)")
        if self._broken is not None:
            coro.close()
            raise ConnectionLostError(
                f"opcua {self.endpoint}: {what}: the connection was lost earlier "
                f"({self._broken}); reconnect"
            )
        try:
            return self._loop.run(coro, timeout_s)
        except SBCError:
            raise
        except (asyncio.TimeoutError, concurrent.futures.TimeoutError):
            self._broken = f"no answer to {what} within {timeout_s:.1f} s"
            raise ConnectionLostError(f"opcua {self.endpoint}: {self._broken}") from None
        except Exception as exc:
            raise self._map(exc, what) from None

    def _map(self, exc: Exception, what: str) -> SBCError:
        from asyncua import ua

        where = f"opcua {self.endpoint}: {what}"
        if isinstance(exc, ua.UaStatusCodeError):
            name = ua.StatusCode(exc.code).name
            if name in _REFUSED:
                who = (
                    f"user {self._credentials.user!r}" if self._credentials else "anonymous client"
                )
                hint = (
                    "wrong user name or password"
                    if self._credentials
                    else f"the server refuses anonymous clients; set {_env_hint()}"
                )
                return InterfaceError(f"{where}: login refused for {who} ({name}): {hint}")
            if name in _LOST:
                self._broken = f"{name}"
                return ConnectionLostError(f"{where}: connection lost ({name})")
            return InterfaceError(f"{where}: {name}")
        if isinstance(exc, (ConnectionError, OSError, EOFError, asyncio.IncompleteReadError)):
            reason = " ".join(str(exc).split()) or type(exc).__name__
            self._broken = reason
            if what == "connect":
                return ConnectionLostError(
                    f"{where}: cannot reach the controller ({reason}); is 'sbc serve' running?"
                )
            return ConnectionLostError(f"{where}: connection lost ({reason})")
        return InterfaceError(f"{where}: {type(exc).__name__}: {exc}")

    def _call(
        self, obj: str, method: str, args: Sequence[Any], what: str, timeout_s: float
    ) -> None:
        """Call ``obj.method(*args)``; a Bad result raises with the controller's LastError."""
        self._run(self._acall(obj, method, args, what), timeout_s, what)

    async def _acall(self, obj: str, method: str, args: Sequence[Any], what: str) -> None:
        from asyncua import ua

        req = ua.CallMethodRequest()
        req.ObjectId = self._nodes[obj]
        req.MethodId = self._nodes[method]
        req.InputArguments = list(args)
        self.round_trips += 1
        res = (await self._client.uaclient.call([req]))[0]
        if res.StatusCode.is_good():
            return
        name = res.StatusCode.name
        self.round_trips += 1
        detail = await self._read([self._nodes["error"]])
        message = str(detail[0] or name)
        if name == "BadNoCommunication":
            # The server is up but its backend (simulator, drive) lost its connection.
            self._broken = message
            raise ConnectionLostError(f"opcua {self.endpoint}: controller: {message} ({name})")
        raise InterfaceError(f"opcua {self.endpoint}: controller refused {message} ({name})")

    async def _read(self, nodes: Sequence[Any]) -> list[Any]:
        """Values of ``nodes`` (NodeIds) in one Read request."""
        from asyncua import ua

        self.round_trips += 1
        params = ua.ReadParameters()
        for nid in nodes:
            rv = ua.ReadValueId()
            rv.NodeId = nid
            rv.AttributeId = ua.AttributeIds.Value
            params.NodesToRead.append(rv)
        results = await self._client.uaclient.read(params)
        values = []
        for nid, dv in zip(nodes, results, strict=True):
            if dv.StatusCode is not None and not dv.StatusCode.is_good():
                raise InterfaceError(
                    f"opcua {self.endpoint}: reading {nid.to_string()}: {dv.StatusCode.name}"
                )
            values.append(dv.Value.Value if dv.Value is not None else None)
        return values

    async def _resolve(self, ns: int, paths: dict[str, tuple[str, ...]]) -> dict[str, Any]:
        """NodeIds of browse paths from Objects, in one TranslateBrowsePaths request."""
        from asyncua import ua

        rpaths = []
        for path in paths.values():
            rp = ua.RelativePath()
            for name in path:
                el = ua.RelativePathElement()
                el.ReferenceTypeId = ua.NodeId(ua.ObjectIds.HierarchicalReferences)
                el.IsInverse = False
                el.IncludeSubtypes = True
                el.TargetName = ua.QualifiedName(name, ns)
                rp.Elements.append(el)
            rpaths.append(rp)
        self.round_trips += 1
        results = await self._client.translate_browsepaths(
            ua.NodeId(ua.ObjectIds.ObjectsFolder), rpaths
        )
        out = {}
        for (key, path), res in zip(paths.items(), results, strict=True):
            if not res.StatusCode.is_good() or not res.Targets:
                raise InterfaceError(
                    f"opcua {self.endpoint}: the controller has no node {'/'.join(path)} "
                    f"(is it an SBC cell controller, namespace {m.NAMESPACE_URI}?)"
                )
            out[key] = ua.NodeId(
                res.Targets[0].TargetId.Identifier, res.Targets[0].TargetId.NamespaceIndex
            )
        return out

    async def _aconnect(self) -> None:
        from asyncua import Client, ua
        from asyncua.crypto import security_policies

        from interfaces.opcua.server import quiet_asyncua

        quiet_asyncua()
        # A long inner request timeout: the outer wait_for of every call is what bounds it
        # (trajectories need longer than ordinary reads).
        # asyncua's watchdog probes the server every interval and declares the link dead
        # if the probe takes longer than the interval -- but the server answers nothing
        # else on a connection while a method runs, so a long trajectory would look like
        # a dead link. Our own per-call timeouts detect dead links; the probe only keeps
        # the session alive when the client idles (session timeout 10 min).
        client = Client(f"{self.endpoint}/", timeout=3600.0, watchdog_intervall=WATCHDOG_S)
        client.application_uri = CLIENT_APPLICATION_URI
        client.name = client.description = "SBC opcua interface"
        client.session_timeout = 600_000  # ms
        if self._credentials is not None:
            client.set_user(self._credentials.user)
            client.set_password(self._credentials.password)
        if self.security == "sign-encrypt":
            from cryptography.hazmat.primitives import serialization

            cert, key = await asyncio.get_running_loop().run_in_executor(
                None, lambda: ephemeral_certificate(CLIENT_APPLICATION_URI, self.host, server=False)
            )
            await client.set_security(
                security_policies.SecurityPolicyBasic256Sha256,
                cert.public_bytes(serialization.Encoding.DER),
                key.private_bytes(
                    serialization.Encoding.DER,
                    serialization.PrivateFormat.PKCS8,
                    serialization.NoEncryption(),
                ),
                mode=ua.MessageSecurityMode.SignAndEncrypt,
            )
        self.round_trips += 4  # hello, channel, session create + activate
        await client.connect()
        self._client = client
        self.round_trips += 1
        namespaces = await client.get_namespace_array()
        if m.NAMESPACE_URI not in namespaces:
            raise InterfaceError(
                f"opcua {self.endpoint}: the server does not expose the SBC cell model "
                f"(namespace {m.NAMESPACE_URI})"
            )
        ns = namespaces.index(m.NAMESPACE_URI)
        robot = await self._find_robot(ns)
        rp = m.robot_path(robot)
        nodes = await self._resolve(
            ns,
            {
                "joint_names": (*rp, m.PARAMETER_SET, m.V_JOINT_NAMES),
                "state": (*rp, m.PARAMETER_SET, m.V_STATE),
                "trajectory": (*rp, m.M_EXECUTE_TRAJECTORY),
                "robot": rp,
                "gripper": (*rp, m.GRIPPER),
                "open": (*rp, m.GRIPPER, m.M_OPEN),
                "close": (*rp, m.GRIPPER, m.M_CLOSE),
                "held": (*rp, m.GRIPPER, m.PARAMETER_SET, m.V_HELD_PART),
                "controller": m.CONTROLLER_PATH,
                "reset": (*m.CONTROLLER_PATH, m.M_RESET),
                "seed": (*m.CONTROLLER_PATH, m.PARAMETER_SET, m.V_SEED),
                "error": (*m.CONTROLLER_PATH, m.PARAMETER_SET, m.V_LAST_ERROR),
                "backend": (*m.CONTROLLER_PATH, m.PARAMETER_SET, m.V_BACKEND),
                "n_parts": (*m.CELL_PATH, m.PARAMETER_SET, m.V_NUM_PARTS),
                "n_tls": (*m.CELL_PATH, m.PARAMETER_SET, m.V_NUM_TLS),
                "belt": m.BELT_PATH,
                "advance": (*m.BELT_PATH, m.M_ADVANCE),
                "tl": (*m.BELT_PATH, m.PARAMETER_SET, m.V_TL_PARTS),
                "mounted": (*m.STATION_PATH, m.PARAMETER_SET, m.V_MOUNTED_PARTS),
                "time": (*m.CLOCK_PATH, m.PARAMETER_SET, m.V_SIM_TIME),
            },
        )
        self._nodes = nodes
        names, n_parts, n_tls, seed = await self._read(
            [nodes["joint_names"], nodes["n_parts"], nodes["n_tls"], nodes["seed"]]
        )
        names = tuple(names or ())
        if names != self._names:
            raise InterfaceError(
                f"opcua {self.endpoint}: the controller's robot has joints {names}, the "
                f"process model's {self._names} (start 'sbc serve' with the same --robot)"
            )
        if n_parts != self.product.n_parts or n_tls != self.tls:
            raise InterfaceError(
                f"opcua {self.endpoint}: the controller's cell has {n_parts} parts and "
                f"{n_tls} TLs, the control model {self.product.n_parts} and {self.tls} "
                f"(start 'sbc serve' with the same --product and --tls)"
            )
        axes = await self._resolve(
            ns,
            {
                f"{kind}:{j}": (*m.axis_path(robot, j), var)
                for j in names
                for kind, var in (("q", m.V_ACTUAL_POSITION), ("dq", m.V_ACTUAL_SPEED))
            },
        )
        self._axes = [(axes[f"q:{j}"], axes[f"dq:{j}"]) for j in names]
        self._controller_seed = seed

    def reset(self, seed: int) -> None:
        """Start a run: the controller's ``Reset(seed)`` rebuilds its cell (with
        ``reset=False``: the running cell must already run ``seed``).

        Raises:
            ConfigError: (``reset=False``) if the controller runs another seed.
        """
        self._require(run=False)
        self.seed = None
        if self.reset_cell:
            from asyncua import ua

            args = [ua.Variant(check_seed(seed), ua.VariantType.Int64)]
            # A reset rebuilds the cell (a simulator loads its robot): more than a call.
            self._call("controller", "reset", args, "Reset", 3 * self.timeout_s)
        elif seed != self._controller_seed:
            raise ConfigError(
                f"opcua {self.endpoint}: the controller's cell runs seed "
                f"{self._controller_seed}, this run asks for {seed} (use the same --seed, "
                "or let the client reset the cell)"
            )
        self.seed = seed

    async def _find_robot(self, ns: int) -> str:
        """The motion device to drive: the one named like the robot, else the only one."""
        from asyncua import ua

        found = await self._resolve(ns, {"devices": (m.MOTION_DEVICE_SYSTEM, m.MOTION_DEVICES)})
        devices = self._client.get_node(found["devices"])
        self.round_trips += 1
        descriptions = await devices.get_children_descriptions(nodeclassmask=ua.NodeClass.Object)
        names = [d.BrowseName.Name for d in descriptions]
        if self._robot_name in names:
            return self._robot_name
        if len(names) == 1:
            return names[0]
        raise InterfaceError(
            f"opcua {self.endpoint}: the controller has motion devices {names}; none is "
            f"the process model's robot {self._robot_name!r}"
        )

    # -- robot -----------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._names

    def read_joint_state(self) -> JointState:
        self._require()
        nodes = [n for pair in self._axes for n in pair]
        values = self._run(self._read(nodes), self.timeout_s, "read joint state")
        return JointState(
            tuple(float(v) for v in values[0::2]), tuple(float(v) for v in values[1::2])
        )

    def execute_segment(self, segment: TrajectorySegment) -> None:
        self._require()
        from asyncua import ua

        if tuple(segment.joint_names) != self._names:
            raise InterfaceError(
                f"segment joints {tuple(segment.joint_names)} do not match the robot's {self._names}"
            )  # the start is checked by the controller, against its measured joint state
        wire = m.wire_segment(segment, self.rate_hz)
        names, times, positions, velocities = m.encode_segment(wire)
        dbl = ua.VariantType.Double
        args = [
            ua.Variant(names, ua.VariantType.String),
            ua.Variant(times, dbl),
            ua.Variant(positions, dbl),
            ua.Variant(velocities, dbl),
        ]
        self._call(
            "robot",
            "trajectory",
            args,
            m.M_EXECUTE_TRAJECTORY,
            m.trajectory_timeout_s(self.timeout_s, wire.duration_s),
        )

    def close_gripper(self, part: int) -> None:
        self._require()
        from asyncua import ua

        args = [ua.Variant(int(part), ua.VariantType.Int32)]
        self._call("gripper", "close", args, "Gripper.Close", self.timeout_s)

    def open_gripper(self) -> None:
        self._require()
        self._call("gripper", "open", [], "Gripper.Open", self.timeout_s)

    # -- cell ------------------------------------------------------------------------
    def observe(self) -> CellObservation:
        self._require()
        nodes = [self._nodes["tl"], self._nodes["mounted"], self._nodes["held"]]
        tl, mounted, held = self._run(self._read(nodes), self.timeout_s, "observe")
        return CellObservation(
            tuple(int(p) for p in (tl or ())),
            tuple(sorted(int(p) for p in (mounted or ()))),
            int(held or 0),
        )

    def advance_belt(self) -> None:
        self._require()
        self._call("belt", "advance", [], "Belt.Advance", self.timeout_s)

    @property
    def sim_time_s(self) -> float:
        self._require()
        (t,) = self._run(self._read([self._nodes["time"]]), self.timeout_s, "SimTime")
        return float(t)

    def controller_state(self) -> str:
        """The motion device's ``State`` (Idle, Moving, Error), for diagnostics."""
        self._require(run=False)
        (s,) = self._run(self._read([self._nodes["state"]]), self.timeout_s, "State")
        return str(s)

    def _require(self, run: bool = True) -> None:
        if self._loop is None or not self._nodes:
            raise InterfaceError("opcua interface: not connected (call connect() first)")
        if run and self.seed is None:
            raise InterfaceError("opcua interface: no run started (call reset(seed) first)")


def _alive(client: Any) -> bool:
    """Whether the client's transport still looks connected (skip a doomed goodbye)."""
    try:
        from asyncua.client.ua_client import UaClientState

        return client.uaclient.state is UaClientState.CONNECTED
    except Exception:
        return False


def _env_hint() -> str:
    from interfaces.opcua.security import ENV_PASSWORD

    return f"{ENV_PASSWORD} (or --password-file) and optionally --user"
