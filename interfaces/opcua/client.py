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

The client is built in layers: the requests and their errors
(:mod:`~interfaces.opcua.client_calls`), the session and the controller's model
(:mod:`~interfaces.opcua.client_connect`), and here the contract itself.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from interfaces.opcua import model as m
from interfaces.opcua.client_connect import WATCHDOG_S, _alive, _ClientConnect
from interfaces.opcua.loop import LoopThread
from interfaces.opcua.security import TrustList, check_cert_dir, client_credentials
from sbc.kernel.contracts import (
    CellObservation,
    Interface,
    JointState,
    TrajectorySegment,
    check_segment_limits,
    is_contact_move,
)
from sbc.kernel.errors import ConfigError
from sbc.kernel.feed import check_seed

__all__ = ["SECURITY_MODES", "WATCHDOG_S", "OpcUaInterface"]

log = logging.getLogger("sbc.interfaces.opcua.client")

#: Security modes of the channel: ``none`` (the password token is still RSA-encrypted
#: with the server's certificate) or ``sign-encrypt`` (Basic256Sha256; the server's
#: certificate must be trusted).
SECURITY_MODES = ("none", "sign-encrypt")


class OpcUaInterface(_ClientConnect, Interface):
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
        motion: Any = None,  # a controller has its own kinematics: not used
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
