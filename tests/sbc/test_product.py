from __future__ import annotations

from pathlib import Path

import pytest

from sbc.kernel.errors import CellError, ProductError
from sbc.kernel.product import Cell, default_product, load_product
from tests.conftest import make_product


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "product.toml"
    p.write_text(text)
    return p


GOOD = """
[product]
name = "five"
rules = ["1 first", "3 after 2", "5 after all"]
[[parts]]
number = 1
name = "base"
[[parts]]
number = 2
name = "a"
[[parts]]
number = 3
name = "b"
[[parts]]
number = 4
name = "c"
[[parts]]
number = 5
name = "lid"
[cell]
tls = 2
"""


def test_default_module_matches_design(module):
    assert module.n_parts == 8
    assert module.part_name(1) == "base plate"
    assert module.part_name(8) == "glass cover"
    # 1 first; 8 after all; pins after the cover
    assert module.can_mount(1, 0)
    assert not module.can_mount(2, 0)
    assert not module.can_mount(4, 0b0000111)  # 1, 2, 3 mounted, cover 7 missing
    assert module.can_mount(4, 0b1000111)
    assert not module.can_mount(8, 0b0111111)  # 7 missing
    assert module.can_mount(8, 0b1111111)


def test_rule_forms_expand(tmp_path):
    product, cell = load_product(write(tmp_path, GOOD))
    assert cell == Cell(tls=2)
    pre = product.prerequisite_masks
    assert pre[0] == 0
    assert pre[1] == 0b1  # 2 after 1 (from "1 first")
    assert pre[2] == 0b11  # 3 after 2 and, transitively, after 1
    assert pre[4] == 0b1111  # 5 after all


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[product]\nname='x'\n", "'parts'"),
        ("[[parts]]\nnumber = 1\n[[parts]]\nnumber = 1\n", "duplicate part number 1"),
        ("[[parts]]\nnumber = 1\n[[parts]]\nnumber = 3\n", "without gaps"),
        (
            "[product]\nrules=['2 after 9']\n[[parts]]\nnumber=1\n[[parts]]\nnumber=2\n",
            "unknown part 9",
        ),
        (
            "[product]\nrules=['1 after 2', '2 after 1']\n[[parts]]\nnumber=1\n[[parts]]\nnumber=2\n",
            "cyclic",
        ),
        (
            "[product]\nrules=['1 before 2']\n[[parts]]\nnumber=1\n[[parts]]\nnumber=2\n",
            "cannot read rule",
        ),
        ("[[parts]]\nnumber = 'one'\n", "parts[0].number"),
        ("[[parts]]\nnumber = 1\nname = 5\n", "parts[0].name"),
        ("[[parts]\nnumber = 1\n", "TOML syntax error"),
    ],
)
def test_bad_product_files_are_refused(tmp_path, text, needle):
    path = write(tmp_path, text)
    with pytest.raises(ProductError) as err:
        load_product(path)
    msg = str(err.value)
    assert needle in msg
    assert str(path) in msg
    assert "\n" not in msg


@pytest.mark.parametrize("tls", [0, -1, "3", 99])
def test_bad_cell_is_refused(tmp_path, tls):
    text = f"[[parts]]\nnumber = 1\n[cell]\ntls = {tls!r}\n".replace("'", '"')
    with pytest.raises(CellError, match="cell.tls"):
        load_product(write(tmp_path, text))


def test_missing_file(tmp_path):
    with pytest.raises(ProductError, match="cannot read"):
        load_product(tmp_path / "nope.toml")


def test_round_trip_through_dict(module):
    from sbc.kernel.product import Product

    again = Product.from_dict(module.to_dict())
    assert again.prerequisite_masks == module.prerequisite_masks
    assert [p.name for p in again.parts] == [p.name for p in module.parts]


def test_self_dependency_refused():
    with pytest.raises(ProductError, match="itself"):
        make_product(2, ["1 after 1"])


def test_default_product_is_cached_data():
    assert default_product().name == "module-8"


def test_product_equality_ignores_how_rules_were_written(module):
    from sbc.kernel.product import Product

    assert Product.from_dict(module.to_dict()) == module
