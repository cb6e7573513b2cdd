"""Shared fixtures of the interface tests: the module, its cell and robots as backends
see them (plain-data specs from the process model), and a running backend."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import pytest

from interfaces import create_interface
from process_models import ProcessModel
from sbc.kernel.contracts import Interface
from sbc.kernel.product import default_product


@pytest.fixture(scope="session")
def product():
    return default_product()


@pytest.fixture(scope="session")
def pm(product):
    return ProcessModel.create(product, 3, robot="panda")


@pytest.fixture(scope="session")
def cell(pm):
    return pm.cell_spec()


@pytest.fixture(scope="session")
def panda(pm):
    return pm.robot_spec()


@pytest.fixture(scope="session")
def panda_motion(pm):
    return pm.motion_model()


@pytest.fixture(scope="session")
def ur5_pm(product):
    return ProcessModel.create(product, 3, robot="ur5")


@pytest.fixture(scope="session")
def ur5(ur5_pm):
    return ur5_pm.robot_spec()


@pytest.fixture(scope="session")
def ur5_motion(ur5_pm):
    return ur5_pm.motion_model()


@contextlib.contextmanager
def running(name: str, pm: ProcessModel, seed: int, **options: Any) -> Iterator[Interface]:
    """A backend for ``pm``'s cell, connected and reset with ``seed``."""
    iface = create_interface(
        name,
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
        **options,
    )
    with iface:
        iface.reset(seed)
        yield iface
