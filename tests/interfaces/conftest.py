"""Shared fixtures of the interface tests: the module, its default layout, the robots."""

from __future__ import annotations

import pytest

from process_models.layout import load_layout
from process_models.robot import load_robot
from sbc.product import default_product


@pytest.fixture(scope="session")
def product():
    return default_product()


@pytest.fixture(scope="session")
def layout(product):
    return load_layout(None, product, 3)


@pytest.fixture(scope="session")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="session")
def ur5():
    return load_robot("ur5")
