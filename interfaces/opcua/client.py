"""The ``opcua`` backend: the :class:`~sbc.kernel.contracts.Interface` contract over OPC UA.

:class:`OpcUaInterface` drives any controller that exposes the information model of
:mod:`interfaces.opcua.model` (``sbc serve`` is one). The contract is synchronous, so
``asyncua``'s client runs in a private event-loop thread; every call waits at most
``timeout_s`` (a trajectory: ``timeout_s + 2 x its duration``, because a real controller
executes it in real time).

Failures: a lost connection, a timeout or a server whose backend lost its connection
raise :class:`~sbc.kernel.errors.ConnectionLostError` (after that every call fails fast until
``close()``/``connect()``); a refused login, a missing model or a command the controller
refuses raise :class:`~sbc.kernel.errors.InterfaceError` with the controller's ``LastError``.

The seed: the server's backend owns the part feed. ``reset(seed)`` calls the
controller's ``Reset(seed)``, which rebuilds the cell with this client's seed, so ``sbc
run --seed S`` gives the same run as a direct backend. With ``reset=False`` the client
attaches to the cell as it is and requires the controller's ``Seed`` to equal its own.

The robot: the controller is the authority on its robot. At connect the client reads its
joint names and limits (``JointNames``, ``LowerLimits``, ``UpperLimits``,
``MaxVelocities``), requires the joint names to be the process model's, and checks every
segment against the *controller's* limits before sending it (the controller checks again).

Trust: with a trust list (``server_cert`` and/or ``trust_dir``) the server's certificate
must be in it before anything secret is sent (both security modes: the password is
encrypted with that certificate); ``sign-encrypt`` requires one.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import dataclasses
import logging
import math
from collections.abc import Coroutine, Sequence
from typing import Any

from interfaces.opcua import model as m
from interfaces.opcua.loop import LoopThread
from interfaces.opcua.security import (
    CERT_FILES,
    CLIENT_APPLICATION_URI,
    TrustList,
    check_cert_dir,
    client_credentials,
    describe_certificate,
    load_identity,
)
from sbc.kernel.contracts import (
    CellObservation,
    Interface,
    JointState,
    TrajectorySegment,
    check_segment_limits,
    is_contact_move,
)
from sbc.kernel.errors import ConfigError, ConnectionLostError, InterfaceError, SBCError
from sbc.kernel.feed import check_seed

log = logging.getLogger("sbc.interfaces.opcua.client")

#: Security modes of the channel: ``none`` (the password token is still RSA-encrypted
#: with the server's certificate) or ``sign-encrypt`` (Basic256Sha256; the server's
#: certificate must be trusted).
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
        server_cert: The server's certificate file (DER or PEM): trusted.
        trust_dir: A folder of trusted server certificates.
        cert_dir: Folder of this client's certificate and key (made on first use), for
            servers that trust client certificates; None: an ephemeral one.

    Raises:
        ConfigError: for a bad endpoint, timeout, rate, security mode, credentials or
            certificate file or folder, or ``sign-encrypt`` without a trust list.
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
        server_cert: str | None = None,
        trust_dir: str | None = None,
        cert_dir: str | None = None,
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
        self.trust = (
            TrustList(
                [server_cert] if server_cert is not None else [],
                [trust_dir] if trust_dir is not None else [],
            )
            if server_cert is not None or trust_dir is not None
            else None
        )
        if security == "sign-encrypt" and self.trust is None:
            raise ConfigError(
                "--security sign-encrypt: give --server-cert FILE or --trust-dir DIR (an "
                "encrypted channel to an unverified server protects nothing)"
            )
        self.cert_dir = check_cert_dir(cert_dir)
        self.endpoint = m.format_endpoint(self.host, self.port)
        self.product = product
        self.tls = int(cell.tls)
        self.seed: int | None = None
        self.timeout_s = float(timeout_s)
        self.rate_hz = float(rate_hz)
        self.reset_cell = bool(reset)
        self._controller_seed: int | None = None
        self.security = security
        self._robot = robot
        self._names = tuple(robot.joint_names)
        self._robot_name = str(getattr(robot, "name", "") or "")
        self._credentials = client_credentials(user, password, password_file)
        #: Requests sent to the controller since construction (benchmarks).
        self.round_trips = 0
        #: The controller's robot (the process model's, with the controller's limits).
        self.controller_robot: Any = None
        self._loop: LoopThread | None = None
        self._client: Any = None
        self._nodes: dict[str, Any] = {}
        self._axes: list[tuple[Any, Any]] = []
        self._broken: str | None = None
        self._untrusted: bytes | None = None
        self._client_cert: bytes | None = None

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
        self._loop = LoopThread("sbc-opcua-client")
        try:
            # Connecting takes several round trips (and a key for sign-encrypt).
            self._run(self._aconnect(), 3 * self.timeout_s, "connect")
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """End the session and stop the loop thread (idempotent, never raises).

        The socket is closed even when the goodbye fails (a server busy with a segment
        answers nothing else on the connection): a closed connection is what makes the
        controller stop the motion and release the control lease.
        """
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
        if client is not None:

            async def drop() -> None:
                client.disconnect_socket()

            try:
                loop.run(drop(), 1.0)
            except BaseException as exc:
                log.debug("disconnect_socket: %r", exc)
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
            if name == "BadCertificateUntrusted" and self._untrusted is not None:
                assert self.trust is not None
                return InterfaceError(
                    f"{where}: the server's certificate ({describe_certificate(self._untrusted)})"
                    f" is not trusted; if it is your controller's ('sbc serve' prints its "
                    f"thumbprint), {self.trust.where()} (its --cert-dir holds "
                    f"{CERT_FILES['server'][0]})"
                )
            if name == "BadCertificateUntrusted":
                mine = describe_certificate(self._client_cert) if self._client_cert else "none"
                hint = (
                    f"copy {self.cert_dir / CERT_FILES['client'][0]} into the server's --trust-dir"
                    if self.cert_dir is not None
                    else "give this client a --cert-dir and copy its "
                    f"{CERT_FILES['client'][0]} into the server's --trust-dir"
                )
                return InterfaceError(
                    f"{where}: the controller does not trust this client's certificate "
                    f"({mine}) ({name}); {hint}"
                )
            if name in ("BadSecurityPolicyRejected", "BadSecurityModeRejected"):
                return InterfaceError(
                    f"{where}: the controller refuses this channel ({name}); it may accept "
                    "only --security sign-encrypt with a client certificate it trusts "
                    "(--cert-dir)"
                )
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
        if isinstance(exc, ua.UaError) and str(exc).startswith("No matching endpoints"):
            # The controller offers no endpoint for our security mode (asyncua's words).
            return InterfaceError(
                f"{where}: the controller offers no endpoint with --security {self.security}; "
                "it may accept only --security sign-encrypt with a client certificate it "
                "trusts (--cert-dir)"
            )
        if isinstance(exc, (ConnectionError, OSError, EOFError, asyncio.IncompleteReadError)):
            reason = " ".join(str(exc).split()) or type(exc).__name__
            self._broken = reason
            if what == "connect":
                return ConnectionLostError(
                    f"{where}: cannot reach the controller ({reason}); is 'sbc serve' running?"
                )
            return ConnectionLostError(f"{where}: connection lost ({reason})")
        return InterfaceError(f"{where}: {type(exc).__name__}: {exc}")

    def call_method(
        self, method: str, args: Sequence[Any] = (), timeout_s: float | None = None
    ) -> None:
        """Call the model's method ``method`` (a key of :data:`~interfaces.opcua.model.
        NODES`, e.g. ``"close"``) with ``args`` (``ua.Variant`` objects) as they are.

        For the contract's own calls, diagnostics and tests; a Bad result raises with the
        controller's ``LastError``.

        Raises:
            InterfaceError: if the controller refuses (``ConnectionLostError`` if it or
                its backend is gone).
        """
        self._require(run=False)
        row = m.node(method)
        self._run(
            self._acall(row, args),
            self.timeout_s if timeout_s is None else timeout_s,
            row.label,
        )

    async def _acall(self, row: m.Node, args: Sequence[Any]) -> None:
        from asyncua import ua

        parent = m.parent_of(row)
        assert parent is not None
        req = ua.CallMethodRequest()
        req.ObjectId = self._nodes[parent.key]
        req.MethodId = self._nodes[row.key]
        req.InputArguments = list(args)
        self.round_trips += 1
        res = (await self._client.uaclient.call([req]))[0]
        if res.StatusCode.is_good():
            return
        name = res.StatusCode.name
        where = f"opcua {self.endpoint}"
        if name == "BadShutdown":
            # The server is going down: no time to ask it why.
            self._broken = name
            raise ConnectionLostError(
                f"{where}: {row.label}: the controller is shutting down; the server is "
                f"stopping ({name})"
            )
        if name == "BadLocked":
            # Another session holds the control lease; LastError is that session's.
            owner = await self._detail("owner")
            raise InterfaceError(
                f"{where}: {row.label} refused: the controller is commanded by "
                f"{owner or 'another client'}; this client may only read until that one "
                f"disconnects ({name})"
            )
        message = await self._detail("error") or row.label
        if name == "BadNoCommunication":
            # The server is up but its backend (simulator, drive) lost its connection.
            self._broken = message
            raise ConnectionLostError(f"{where}: controller: {message} ({name})")
        raise InterfaceError(f"{where}: controller refused {message} ({name})")

    async def _detail(self, key: str) -> str:
        """The string variable ``key`` (LastError, ControlOwner) that explains a Bad
        result; "" if it cannot be read (the status code still says what happened)."""
        try:
            (value,) = await self._read([self._nodes[key]])
        except Exception as exc:
            log.debug("reading %s after a Bad result: %r", key, exc)
            return ""
        return str(value or "")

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
        if self.trust is not None:
            # Runs on CreateSession, before ActivateSession sends the password.
            client.certificate_validator = self._validate_server
        if self._credentials is not None:
            client.set_user(self._credentials.user)
            client.set_password(self._credentials.password)
        if self.security == "sign-encrypt":
            from cryptography.hazmat.primitives import serialization

            identity = await asyncio.get_running_loop().run_in_executor(
                None,
                lambda: load_identity(self.cert_dir, "client", CLIENT_APPLICATION_URI, self.host),
            )
            self._client_cert = identity.der
            policy = security_policies.SecurityPolicyBasic256Sha256
            mode = ua.MessageSecurityMode.SignAndEncrypt
            # Check the server's certificate before opening a channel to it: GetEndpoints
            # on a temporary unsecured channel carries it and sends nothing of ours.
            self.round_trips += 3
            endpoints = await client.connect_and_get_server_endpoints()
            offered = [
                e for e in endpoints if e.SecurityMode == mode and e.SecurityPolicyUri == policy.URI
            ]
            if not offered:
                raise InterfaceError(
                    f"opcua {self.endpoint}: the controller offers no signed and encrypted "
                    "(Basic256Sha256) endpoint"
                )
            server_der = _first_certificate(offered[0].ServerCertificate)
            if self.trust is not None and self.trust.problem(server_der) is not None:
                self._untrusted = server_der
                raise ua.UaStatusCodeError(ua.StatusCodes.BadCertificateUntrusted)
            await client.set_security(
                policy,
                identity.der,
                identity.key.private_bytes(
                    serialization.Encoding.DER,
                    serialization.PrivateFormat.PKCS8,
                    serialization.NoEncryption(),
                ),
                server_certificate=server_der,
                mode=mode,
            )
        self.round_trips += 4  # hello, channel, session create + activate
        self._client = client
        await client.connect()
        self.round_trips += 1
        namespaces = await client.get_namespace_array()
        if m.NAMESPACE_URI not in namespaces:
            raise InterfaceError(
                f"opcua {self.endpoint}: the server does not expose the SBC cell model "
                f"(namespace {m.NAMESPACE_URI})"
            )
        ns = namespaces.index(m.NAMESPACE_URI)
        robot = await self._find_robot(ns)
        # Every node of the table but the per-axis ones (the joints are not known yet).
        self._nodes = await self._resolve(
            ns,
            {
                row.key: row.concrete(robot)
                for row in m.NODES
                if not row.per_joint and row.kind != m.FOLDER
            },
        )
        nodes = self._nodes
        names, lower, upper, vmax, n_parts, n_tls, seed = await self._read(
            [
                nodes[k]
                for k in ("joint_names", "lower", "upper", "max_velocity", "n_parts", "n_tls")
            ]
            + [nodes["seed"]]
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
        self.controller_robot = self._controller_robot(names, lower, upper, vmax)
        axes = await self._resolve(
            ns,
            {
                row.concrete_key(j): row.concrete(robot, j)
                for row in (m.node("q"), m.node("dq"))
                for j in names
            },
        )
        self._axes = [(axes[f"q:{j}"], axes[f"dq:{j}"]) for j in names]
        self._controller_seed = seed

    def _controller_robot(self, names: tuple[str, ...], lower: Any, upper: Any, vmax: Any) -> Any:
        """The process model's robot with the controller's limits (the controller is the
        authority on them); a difference is worth one warning."""
        limits = {}
        for field, values in (
            ("lower_rad", lower),
            ("upper_rad", upper),
            ("max_velocity_rad_s", vmax),
        ):
            got = tuple(float(v) for v in (values or ()))
            if len(got) != len(names) or not all(math.isfinite(v) for v in got):
                raise InterfaceError(
                    f"opcua {self.endpoint}: the controller's {field} {got} do not fit its "
                    f"{len(names)} joints"
                )
            limits[field] = got
            mine = tuple(float(v) for v in getattr(self._robot, field))
            if any(abs(a - b) > 1e-9 for a, b in zip(got, mine, strict=True)):
                log.warning(
                    "opcua %s: the controller's %s %s differ from the process model's %s; "
                    "the controller's apply",
                    self.endpoint,
                    field,
                    got,
                    mine,
                )
        return dataclasses.replace(self._robot, joint_names=names, **limits)

    async def _validate_server(self, certificate: Any, description: Any) -> None:
        """asyncua's CreateSession hook: refuse a server certificate not in the trust list
        (before ActivateSession sends the password)."""
        from asyncua import ua
        from asyncua.common.utils import ServiceError
        from cryptography.hazmat.primitives import serialization

        assert self.trust is not None
        der = certificate.public_bytes(serialization.Encoding.DER)
        if self.trust.problem(der) is not None:
            self._untrusted = der
            raise ServiceError(ua.StatusCodes.BadCertificateUntrusted)

    def reset(self, seed: int) -> None:
        """Start a run: the controller's ``Reset(seed)`` rebuilds its cell (with
        ``reset=False``: the running cell must already run ``seed``).

        Raises:
            ConfigError: for a bad seed, or (``reset=False``) if the controller runs
                another seed.
        """
        self._require(run=False)
        seed = check_seed(seed, "--seed")
        self.seed = None
        if self.reset_cell:
            from asyncua import ua

            args = [ua.Variant(seed, ua.VariantType.Int64)]
            # A reset rebuilds the cell (a simulator loads its robot): more than a call.
            self.call_method("reset", args, 3 * self.timeout_s)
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

        found = await self._resolve(ns, {"devices": m.node("devices").path})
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
        """Send ``segment`` (sampled for the wire) to ``ExecuteTrajectory``.

        Raises:
            SegmentError: if it does not fit the controller's robot (checked here, before
                sending; the start is checked by the controller, against its measured
                joint state).
            InterfaceError: if the controller refuses it or does not reach its end.
        """
        self._require()
        from asyncua import ua

        wire = m.wire_segment(segment, self.rate_hz)
        check_segment_limits(wire, self.controller_robot)
        names, times, positions, velocities = m.encode_segment(wire)
        dbl = ua.VariantType.Double
        args = [
            ua.Variant(names, ua.VariantType.String),
            ua.Variant(times, dbl),
            ua.Variant(positions, dbl),
            ua.Variant(velocities, dbl),
            # Grasp and place moves may touch (the served backend's collision count).
            ua.Variant(is_contact_move(segment), ua.VariantType.Boolean),
        ]
        self.call_method(
            "trajectory", args, m.trajectory_timeout_s(self.timeout_s, wire.duration_s)
        )

    def close_gripper(self, part: int) -> None:
        self._require()
        from asyncua import ua

        self.call_method("close", [ua.Variant(int(part), ua.VariantType.Int32)])

    def open_gripper(self) -> None:
        self._require()
        self.call_method("open")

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
        self.call_method("advance")

    @property
    def sim_time_s(self) -> float:
        self._require()
        (t,) = self._run(self._read([self._nodes["time"]]), self.timeout_s, "SimTime")
        return float(t)

    def controller_state(self) -> str:
        """The motion device's ``State`` (Idle, Moving, Error), for diagnostics."""
        return str(self.read_variable("state"))

    def read_variable(self, key: str) -> Any:
        """The value of the model's variable ``key`` (e.g. ``"error"``, ``"owner"``)."""
        self._require(run=False)
        (value,) = self._run(self._read([self._nodes[key]]), self.timeout_s, m.node(key).name)
        return value

    def abort(self) -> None:
        """Call ``Abort()``: stop the controller's running motion (needs no control lease;
        from another connection than the one waiting for the motion)."""
        self.call_method("abort")

    def _require(self, run: bool = True) -> None:
        if self._loop is None or not self._nodes:
            raise InterfaceError("opcua interface: not connected (call connect() first)")
        if run and self.seed is None:
            raise InterfaceError("opcua interface: no run started (call reset(seed) first)")


def _first_certificate(chain: bytes | None) -> bytes:
    """The first certificate (DER) of a DER chain, as an endpoint carries it."""
    if not chain:
        return b""
    # A DER SEQUENCE: tag 0x30, then its length in short or long form.
    if len(chain) < 2 or chain[0] != 0x30:
        return bytes(chain)
    first = chain[1]
    if first < 0x80:
        return bytes(chain[: 2 + first])
    n = first & 0x7F
    length = int.from_bytes(chain[2 : 2 + n], "big")
    return bytes(chain[: 2 + n + length])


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
