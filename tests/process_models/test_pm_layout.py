"""Cell layout: default data for 1..6 TLs, derived poses, errors for bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from process_models.layout import load_layout, mount_order
from sbc.kernel.errors import CellError
from sbc.kernel.product import Product

DEFAULT = Path(__file__).parents[2] / "process_models" / "data" / "layout_default.toml"


@pytest.mark.parametrize("tls", range(1, 7))
def test_default_layout_for_each_tl_count(product: Product, tls: int):
    layout = load_layout(None, product, tls)
    assert layout.tls == tls and len(layout.tl_positions_m) == tls
    for k in range(1, tls + 1):
        pose = layout.tl_pose(k)
        np.testing.assert_allclose(pose[:3, 2], [0, 0, -1])  # tool pointing down
        assert 0.39 <= np.linalg.norm(pose[:2, 3]) <= 0.61
        # The belt box covers every TL.
        x, y, _ = layout.tl_positions_m[k - 1]
        bx, by, _ = layout.belt.center_xyz_m
        assert abs(x - bx) < layout.belt.size_m[0] / 2
    assert layout.tl_positions_m[0][2] == pytest.approx(layout.belt.top_z_m)
    with pytest.raises(CellError, match="transfer location"):
        layout.tl_pose(tls + 1)


def test_tl_pitch_and_approach(product: Product):
    layout = load_layout(None, product, 3)
    p1, p2 = layout.tl_pose(1, 1), layout.tl_pose(2, 1)
    assert np.linalg.norm(p2[:3, 3] - p1[:3, 3]) == pytest.approx(0.10)
    above = layout.tl_approach_pose(1, 1)
    assert above[2, 3] - p1[2, 3] == pytest.approx(layout.approach_height_m)


def _boxes_overlap(layout, p: int, q: int) -> bool:
    cp, cq = np.array(layout.mount_part_center_m(p)), np.array(layout.mount_part_center_m(q))
    half = (np.array(layout.part_geometry(p).size_m) + np.array(layout.part_geometry(q).size_m)) / 2
    return bool(np.all(np.abs(cp - cq) < half - 1e-9))


@pytest.mark.parametrize(
    "rules",
    [
        None,  # the module
        ["1 first", "3 after 2", "5 after all"],  # the gearbox example
        ["2 after 1", "3 after 1", "4 after 2", "4 after 3"],
        [],
    ],
)
def test_every_part_rests_on_its_prerequisites(product: Product, rules):
    """Whatever valid order the parts come in, a part never lands above a gap: it rests on
    the station or on a direct predecessor (which is mounted before it), and no two parts
    occupy the same space."""
    from process_models.layout import direct_predecessors

    if rules is not None:
        from tests.conftest import make_product

        product = make_product(5, rules)
    layout = load_layout(None, product, 3)
    n = product.n_parts
    assert layout.mount_order == mount_order(product)
    for p in range(1, n + 1):
        g = layout.part_geometry(p)
        bottom = layout.mount_part_center_m(p)[2] - g.height_m / 2
        preds = direct_predecessors(product, p)
        if not preds:
            assert bottom == pytest.approx(layout.station.top_z_m)
        else:
            tops = [
                layout.mount_part_center_m(q)[2] + layout.part_geometry(q).height_m / 2
                for q in preds
            ]
            assert bottom == pytest.approx(max(tops))
        tcp = layout.mount_pose(p)[2, 3]
        assert tcp + layout.tcp_to_part_center_m(p) == pytest.approx(
            layout.mount_part_center_m(p)[2]
        )
        for q in range(p + 1, n + 1):
            assert not _boxes_overlap(layout, p, q), (p, q)


def test_module_arrangement(product: Product):
    from process_models.layout import direct_predecessors

    assert direct_predecessors(product, 8) == (4, 5, 6)
    assert direct_predecessors(product, 4) == (7,)
    assert direct_predecessors(product, 1) == ()
    layout = load_layout(None, product, 3)
    z = {p: layout.mount_part_center_m(p)[2] for p in range(1, 9)}
    assert z[1] < z[2] < z[3] < z[7] < z[4] == z[5] < z[8]
    assert z[6] < z[8]


def test_parts_are_graspable(product: Product):
    layout = load_layout(None, product, 3)
    for p in range(1, product.n_parts + 1):
        g = layout.part_geometry(p)
        assert 0.01 <= min(g.size_m[:2]) <= 0.075
        assert layout.grasp_height_m < g.height_m <= 0.05
        assert len(g.rgba) == 4


def test_unlisted_parts_get_defaults(tmp_path: Path):
    product = Product.from_dict(
        {"name": "p", "parts": [{"number": i, "name": f"x{i}"} for i in range(1, 11)]}
    )
    layout = load_layout(None, product, 2)
    assert len(layout.parts) == 10
    assert layout.part_geometry(10).size_m == (0.04, 0.04, 0.02)


def _bad(tmp_path: Path, old: str, new: str) -> Path:
    text = DEFAULT.read_text()
    assert old in text
    path = tmp_path / "layout.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    "old,new,field",
    [
        ("tl1_xyz_m = [0.45, 0.40, 0.04]", "tl1_xyz_m = [0.45, 0.40]", "belt.tl1_xyz_m"),
        ("pitch_m = 0.10", 'pitch_m = "far"', "belt.pitch_m"),
        ("direction = [-1.0, 0.0, 0.0]", "direction = [0.0, 0.0, 1.0]", "belt.direction"),
        ("[station]", "[stationx]", "'station'"),
        ("size_m = [0.07, 0.07, 0.015]", "size_m = [0.09, 0.09, 0.015]", "parts[0].size_m"),
        ("size_m = [0.07, 0.07, 0.015]", "size_m = [0.05, 0.0, 0.015]", "parts[0].size_m"),
        ("rgba = [0.55, 0.55, 0.60, 1.0]", "rgba = [2.0, 0.5, 0.6, 1.0]", "parts[0].rgba"),
        ("approach_waypoints = 1", "approach_waypoints = -1", "motion.approach_waypoints"),
        ("[robot]", "[robot", "TOML syntax error"),
    ],
)
def test_bad_layout(tmp_path: Path, product: Product, old: str, new: str, field: str):
    path = _bad(tmp_path, old, new)
    with pytest.raises(CellError) as err:
        load_layout(path, product, 3)
    msg = str(err.value)
    assert field in msg and str(path) in msg and "\n" not in msg


def test_missing_layout_file_and_bad_tls(tmp_path: Path, product: Product):
    with pytest.raises(CellError, match="cannot read layout"):
        load_layout(tmp_path / "none.toml", product, 3)
    with pytest.raises(CellError, match="tls"):
        load_layout(None, product, 0)
