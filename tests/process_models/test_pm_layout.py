"""Cell layout: default data for 1..6 TLs, derived poses, errors for bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from process_models.layout import load_layout, mount_order
from sbc.errors import CellError
from sbc.product import Product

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


def test_mount_poses_stack_in_topological_order(product: Product):
    layout = load_layout(None, product, 3)
    order = layout.mount_order
    assert order == mount_order(product) == (1, 2, 3, 6, 7, 4, 5, 8)
    done = 0
    z = layout.station.top_z_m
    for part in order:
        assert product.can_mount(part, done)
        done |= 1 << (part - 1)
        h = layout.part_geometry(part).height_m
        assert layout.mount_part_center_m(part)[2] == pytest.approx(z + h / 2)
        tcp = layout.mount_pose(part)[2, 3]
        assert tcp + layout.tcp_to_part_center_m(part) == pytest.approx(z + h / 2)
        z += h


def test_parts_are_graspable(product: Product):
    layout = load_layout(None, product, 3)
    for p in range(1, product.n_parts + 1):
        g = layout.part_geometry(p)
        assert 0.03 <= min(g.size_m[:2]) <= 0.05 and 0.01 <= g.height_m <= 0.02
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
        ("size_m = [0.05, 0.05, 0.015]", "size_m = [0.09, 0.09, 0.015]", "parts[0].size_m"),
        ("size_m = [0.05, 0.05, 0.015]", "size_m = [0.05, 0.0, 0.015]", "parts[0].size_m"),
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
