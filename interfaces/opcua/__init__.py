"""OPC UA: drive a robot cell controller over OPC UA (information model, client, server).

- :mod:`interfaces.opcua.model` -- the information model: namespace, browse paths, the
  encoding of trajectories and observations (pure Python, no ``asyncua``).
- :mod:`interfaces.opcua.client` -- :class:`~interfaces.opcua.client.OpcUaInterface`,
  the ``opcua`` backend: an :class:`~sbc.kernel.contracts.Interface` that talks to any server
  exposing the model (``sbc run --interface opcua --endpoint opc.tcp://HOST:PORT``).
- :mod:`interfaces.opcua.server` -- the virtual controller: an OPC UA server that exposes
  any other backend (PyBullet, kinematic) through the model (``sbc serve``).
- :mod:`interfaces.opcua.security` -- credentials (environment, password files), the
  server's user check and its ephemeral certificate.

``asyncua`` is the optional extra ``sbc[opcua]``; it is imported only when a client
connects or a server starts, so everything else works without it. See ``docs/opcua.md``.
"""

from __future__ import annotations

from interfaces.opcua.model import DEFAULT_ENDPOINT, NAMESPACE_URI

__all__ = ["DEFAULT_ENDPOINT", "NAMESPACE_URI"]
