"""Shared fixtures: the default product and process models for both robots."""

from __future__ import annotations

import pytest

from process_models import ProcessModel
from sbc.kernel.product import Product, default_product


@pytest.fixture(scope="session")
def product() -> Product:
    return default_product()


@pytest.fixture(scope="session")
def pm_panda(product: Product) -> ProcessModel:
    return ProcessModel.create(product, 3, "panda")


@pytest.fixture(scope="session")
def pm_ur5(product: Product) -> ProcessModel:
    return ProcessModel.create(product, 3, "ur5")


@pytest.fixture(scope="session", params=["panda", "ur5"])
def pm(request: pytest.FixtureRequest, pm_panda: ProcessModel, pm_ur5: ProcessModel):
    return pm_panda if request.param == "panda" else pm_ur5
