"""The backend registry: names pick backends, plugins register without touching the core."""

from __future__ import annotations

import pytest

import interfaces
from interfaces import available_interfaces, create_interface, register_interface
from interfaces.kinematic import KinematicInterface
from sbc.kernel.errors import ConfigError, InterfaceError


def test_builtin_backends_are_registered():
    assert {"kinematic", "pybullet"} <= set(available_interfaces())


def test_create_by_name_returns_unconnected_backend(product, cell, panda, panda_motion):
    iface = create_interface(
        "kinematic", product=product, cell=cell, robot=panda, motion=panda_motion
    )
    assert isinstance(iface, KinematicInterface)
    assert iface.joint_names == panda.joint_names
    with pytest.raises(InterfaceError, match="not connected"):
        iface.observe()


def test_unknown_name_lists_the_known_ones(product, cell, panda, panda_motion):
    with pytest.raises(ConfigError, match="unknown interface 'ros2'.*kinematic.*opcua.*pybullet"):
        create_interface("ros2", product=product, cell=cell, robot=panda, motion=panda_motion)


def test_bad_seed_and_bad_options_are_config_errors(product, cell, panda, panda_motion):
    iface = create_interface(
        "kinematic", product=product, cell=cell, robot=panda, motion=panda_motion
    )
    with iface:
        for bad in (-1, 2**63, 1.5, True):
            with pytest.raises(ConfigError, match="seed"):
                iface.reset(bad)
    with pytest.raises(ConfigError, match="bad options"):
        create_interface(
            "kinematic",
            product=product,
            cell=cell,
            robot=panda,
            motion=panda_motion,
            warp_drive=True,
        )


@pytest.fixture
def clean_registry(monkeypatch):
    monkeypatch.setattr(interfaces, "_REGISTRY", dict(interfaces._REGISTRY))


def test_plugin_backend_registers_and_is_created_with_options(
    clean_registry, product, cell, panda, panda_motion
):
    seen = {}

    class FakeDriver(KinematicInterface):
        name = "fake-driver"

        def __init__(self, *, host: str, **kwargs):
            seen["host"] = host
            super().__init__(**kwargs)

    register_interface("fake-driver", FakeDriver)
    assert "fake-driver" in available_interfaces()
    iface = create_interface(
        "fake-driver", product=product, cell=cell, robot=panda, motion=panda_motion, host="10.0.0.2"
    )
    assert isinstance(iface, FakeDriver) and seen == {"host": "10.0.0.2"}
    with pytest.raises(ConfigError, match="already registered"):
        register_interface("fake-driver", FakeDriver)
    register_interface("fake-driver", KinematicInterface, replace=True)


def test_lazy_string_registration_and_bad_factories(
    clean_registry, product, cell, panda, panda_motion
):
    register_interface("dry", "interfaces.kinematic:KinematicInterface")
    assert isinstance(
        create_interface("dry", product=product, cell=cell, robot=panda, motion=panda_motion),
        KinematicInterface,
    )
    register_interface("broken", "interfaces.nope:Missing")
    with pytest.raises(InterfaceError, match="cannot load"):
        create_interface("broken", product=product, cell=cell, robot=panda, motion=panda_motion)
    register_interface("not-an-interface", lambda **kw: object())
    with pytest.raises(InterfaceError, match="not an Interface"):
        create_interface(
            "not-an-interface", product=product, cell=cell, robot=panda, motion=panda_motion
        )
    for bad in ("", " x", 3):
        with pytest.raises(ConfigError):
            register_interface(bad, KinematicInterface)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="factory"):
        register_interface("nothing", 42)  # type: ignore[arg-type]


def test_a_backend_without_the_process_models_motion_model_says_so(product, cell, panda):
    # RobotSpec is plain data: the kinematics and the collision world come explicitly
    for name in ("kinematic", "pybullet"):
        with pytest.raises(ConfigError, match="motion=ProcessModel.motion_model"):
            create_interface(name, product=product, cell=cell, robot=panda)
