"""Connecting the ``opcua`` backend: the session (security mode, credentials, the server
certificate checked against the trust list before anything secret is sent), the
controller's model (namespace, motion device, nodes) and its robot and cell checked
against the process model's. The second layer of
:class:`~interfaces.opcua.client.OpcUaInterface`.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
from typing import Any

from interfaces.opcua import model as m
from interfaces.opcua.client_calls import _ClientCalls
from interfaces.opcua.security import CLIENT_APPLICATION_URI, load_identity
from sbc.kernel.errors import InterfaceError

log = logging.getLogger("sbc.interfaces.opcua.client")

#: Interval of asyncua's keep-alive probe [s] (see ``_aconnect``).
WATCHDOG_S = 60.0


class _ClientConnect(_ClientCalls):
    """The session and the controller's model."""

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
