"""The plumbing of the ``opcua`` backend: every request runs on the client's private
event loop within a timeout, and every failure becomes an SBC error
(``ConnectionLostError`` for a lost link, ``InterfaceError`` with the controller's
``LastError`` for a refusal); method calls, reads and browse-path lookups.
:class:`_ClientCalls` is the first layer of
:class:`~interfaces.opcua.client.OpcUaInterface` and declares the state its layers share.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
from collections.abc import Coroutine, Sequence
from pathlib import Path
from typing import Any

from interfaces.opcua import model as m
from interfaces.opcua.loop import LoopThread
from interfaces.opcua.security import CERT_FILES, Credentials, TrustList, describe_certificate
from sbc.kernel.errors import ConnectionLostError, InterfaceError, SBCError

log = logging.getLogger("sbc.interfaces.opcua.client")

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


class _ClientCalls:
    """Requests to the controller, and the state every layer of
    :class:`~interfaces.opcua.client.OpcUaInterface` shares (set by its ``__init__``)."""

    endpoint: str
    host: str
    product: Any
    tls: int
    seed: int | None
    timeout_s: float
    security: str
    trust: TrustList | None
    cert_dir: Path | None
    round_trips: int
    controller_robot: Any
    _robot: Any
    _names: tuple[str, ...]
    _robot_name: str
    _credentials: Credentials | None
    _controller_seed: int | None
    _loop: LoopThread | None
    _client: Any
    _nodes: dict[str, Any]
    _axes: list[tuple[Any, Any]]
    _broken: str | None
    _untrusted: bytes | None
    _client_cert: bytes | None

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
                # asyncua annotates these with its own ua.Int32 and ua.Boolean classes, but
                # takes (and its examples pass) plain ints and bools.
                el.ReferenceTypeId = ua.NodeId(ua.ObjectIds.HierarchicalReferences)  # type: ignore[arg-type]
                el.IsInverse = False  # type: ignore[assignment]
                el.IncludeSubtypes = True  # type: ignore[assignment]
                el.TargetName = ua.QualifiedName(name, ns)
                rp.Elements.append(el)
            rpaths.append(rp)
        self.round_trips += 1
        results = await self._client.translate_browsepaths(
            ua.NodeId(ua.ObjectIds.ObjectsFolder),  # type: ignore[arg-type]  # an int, as above
            rpaths,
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

    def _require(self, run: bool = True) -> None:
        if self._loop is None or not self._nodes:
            raise InterfaceError("opcua interface: not connected (call connect() first)")
        if run and self.seed is None:
            raise InterfaceError("opcua interface: no run started (call reset(seed) first)")


def _env_hint() -> str:
    from interfaces.opcua.security import ENV_PASSWORD

    return f"{ENV_PASSWORD} (or --password-file) and optionally --user"
