"""The interface-model (IM) layer: robot-cell backends behind :class:`sbc.kernel.contracts.Interface`.

Backends are picked by name (``sbc run --interface NAME``) through a small registry, so a
new backend (a real robot driver, an OPC UA client) plugs in without touching the control
model, the process model or the runtime::

    from interfaces import create_interface, register_interface

    register_interface("myrobot", MyRobotInterface)          # any callable factory
    iface = create_interface("myrobot", product=p, cell=cell, robot=robot, host="10.0.0.2")
    # a factory accepts product=, cell=, robot=, motion= (None or the process model's)

A factory is called as ``factory(product=..., cell=..., robot=..., motion=..., **options)``
with the plain-data :class:`~sbc.kernel.contracts.CellSpec` and
:class:`~sbc.kernel.contracts.RobotSpec` (from ``ProcessModel.cell_spec()`` /
``robot_spec()``), the process model's :class:`~sbc.kernel.contracts.MotionModel` (or
None) and must return an
:class:`~sbc.kernel.contracts.Interface`; the run's seed reaches it through ``reset(seed)``. Third-party packages can also
register a backend without any import here, through the entry-point group
``sbc.interfaces`` (``name = "package.module:Factory"``).

Built-in backends (imported lazily, so ``kinematic`` never pays for pybullet):

- ``kinematic`` -- :class:`interfaces.kinematic.KinematicInterface`, no physics.
- ``pybullet`` -- :class:`interfaces.pybullet_backend.PyBulletInterface`, the stand-in for
  the RCV middleware.
- ``opcua`` -- :class:`interfaces.opcua.client.OpcUaInterface`, a controller over OPC UA
  (``sbc serve`` is a virtual one; needs the extra ``sbc[opcua]``).

:func:`check_interface` is the conformance test every backend must pass.
"""

from __future__ import annotations

import importlib
from typing import Any, Protocol

from interfaces.conformance import ConformanceError, check_interface
from sbc.kernel.contracts import CellSpec, Interface, MotionModel, RobotSpec
from sbc.kernel.errors import ConfigError, InterfaceError
from sbc.kernel.product import Product

__all__ = [
    "ConformanceError",
    "InterfaceFactory",
    "available_interfaces",
    "check_interface",
    "create_interface",
    "register_interface",
]


class InterfaceFactory(Protocol):
    """What a backend registers: called with the product, the cell and the robot (plain
    data from the process model) and the backend's own options, it returns an
    :class:`~sbc.kernel.contracts.Interface`, not yet connected (a backend class is one)."""

    def __call__(
        self,
        *,
        product: Product,
        cell: CellSpec,
        robot: RobotSpec,
        motion: MotionModel | None = None,
        **options: Any,
    ) -> Interface: ...


#: Entry-point group through which installed packages contribute backends.
ENTRY_POINT_GROUP = "sbc.interfaces"

# Registered factories, or "module:attr" strings resolved on first use (lazy import).
_REGISTRY: dict[str, InterfaceFactory | str] = {
    "kinematic": "interfaces.kinematic:KinematicInterface",
    "pybullet": "interfaces.pybullet_backend:PyBulletInterface",
    "opcua": "interfaces.opcua.client:OpcUaInterface",
}
_entry_points_loaded = False


def register_interface(
    name: str, factory: InterfaceFactory | str, *, replace: bool = False
) -> None:
    """Register a backend under ``name``.

    Args:
        name: The name used by ``create_interface`` and ``--interface``.
        factory: A callable returning an :class:`~sbc.kernel.contracts.Interface`, or a
            ``"module:attribute"`` string imported on first use.
        replace: Allow replacing an existing registration.

    Raises:
        ConfigError: for an empty/invalid name or a duplicate without ``replace``.
    """
    if not isinstance(name, str) or not name.strip() or name != name.strip():
        raise ConfigError(f"interface name must be a non-empty string without spaces, got {name!r}")
    if not (callable(factory) or (isinstance(factory, str) and ":" in factory)):
        raise ConfigError(
            f"interface {name!r}: factory must be callable or 'module:attribute', got {factory!r}"
        )
    _load_entry_points()
    if name in _REGISTRY and not replace:
        raise ConfigError(f"interface {name!r} is already registered (pass replace=True)")
    _REGISTRY[name] = factory


def available_interfaces() -> tuple[str, ...]:
    """Names of every registered backend, sorted."""
    _load_entry_points()
    return tuple(sorted(_REGISTRY))


def create_interface(
    name: str,
    *,
    product: Product,
    cell: CellSpec,
    robot: RobotSpec,
    motion: MotionModel | None = None,
    **options: Any,
) -> Interface:
    """Construct the backend registered as ``name`` (not yet connected).

    Args:
        name: A name from :func:`available_interfaces`.
        product: The product.
        cell: The cell the backend builds (``ProcessModel.cell_spec()``).
        robot: The robot it drives (``ProcessModel.robot_spec()``).
        motion: The process model's kinematics and collision world
            (``ProcessModel.motion_model()``): the kinematic backend needs it, PyBullet
            uses it for its tracking figures, a controller ignores it.
        **options: Backend-specific options (e.g. ``gui=True`` for pybullet).

    Raises:
        ConfigError: for an unknown name or options the backend rejects.
        InterfaceError: if the backend cannot be imported.
    """
    factory = _resolve(name)
    try:
        iface = factory(product=product, cell=cell, robot=robot, motion=motion, **options)
    except TypeError as exc:
        # Unknown keyword options surface as TypeError from the constructor.
        raise ConfigError(f"interface {name!r}: bad options {sorted(options)}: {exc}") from None
    if not isinstance(iface, Interface):
        raise InterfaceError(
            f"interface {name!r}: factory returned {type(iface).__name__}, not an Interface"
        )
    return iface


def _resolve(name: str) -> InterfaceFactory:
    _load_entry_points()
    entry = _REGISTRY.get(name)
    if entry is None:
        raise ConfigError(
            f"unknown interface {name!r}; expected one of {', '.join(available_interfaces())}"
        )
    if isinstance(entry, str):
        module_name, _, attr = entry.partition(":")
        try:
            module = importlib.import_module(module_name)
            factory = getattr(module, attr)
        except (ImportError, AttributeError) as exc:
            raise InterfaceError(f"interface {name!r}: cannot load {entry!r}: {exc}") from None
        _REGISTRY[name] = factory
        return factory
    return entry


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        # Built-in names win; a plugin must pick its own name.
        _REGISTRY.setdefault(ep.name, ep.value)
