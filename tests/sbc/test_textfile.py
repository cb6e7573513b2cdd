"""Every user file that is not UTF-8 text gets a one-line error naming it."""

from __future__ import annotations

import pytest

from sbc.kernel.errors import CellError, InputError, ProductError
from sbc.kernel.product import default_product, load_product


@pytest.fixture()
def binary(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_bytes(b"\xff\xfe\x00garbage")
    return path


def test_product(binary):
    with pytest.raises(ProductError, match=r"bad.toml: cannot read product file \(not UTF-8"):
        load_product(binary)


def test_layout(binary):
    from process_models.layout import load_layout

    with pytest.raises(CellError, match="cannot read layout file"):
        load_layout(binary, default_product(), 3)


def test_robot(binary):
    from process_models.robot import load_robot

    with pytest.raises(CellError, match="cannot read robot file"):
        load_robot(str(binary))


def test_control_model(binary):
    from control_models import load_control_model

    with pytest.raises(InputError, match="not UTF-8"):
        load_control_model(binary)
