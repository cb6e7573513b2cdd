"""Robot collisions in the backends: the capability, a counted contact, the same contact
in the dry run (the process model's collision world), and a wall planned around."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from control_models.baseline import GreedyStrategy
from interfaces.conformance import smooth_segment
from process_models import ProcessModel
from sbc.kernel.contracts import ReportsCollisions
from sbc.kernel.errors import InterfaceError
from sbc.kernel.runtime import run
from tests.interfaces.conftest import running

WALL = Path(__file__).parents[2] / "examples" / "obstacles" / "wall.toml"


@pytest.mark.parametrize("name", ["kinematic", "pybullet"])
def test_a_move_into_the_table_is_counted(name: str, pm: ProcessModel):
    with running(name, pm, 0) as iface:
        assert isinstance(iface, ReportsCollisions)
        assert iface.collision_report().collisions == 0
        home = np.array(iface.read_joint_state().positions_rad)
        down = home.copy()
        down[1] = 1.6  # shoulder pitched forward: the hand goes into the table
        move = smooth_segment(iface.joint_names, home, down, 2.5)
        if name == "pybullet":
            with pytest.raises(InterfaceError, match="not reached"):  # the table stops it
                iface.execute_segment(move)
        else:
            iface.execute_segment(move)
        report = iface.collision_report()
        assert report.collisions >= 1
        assert any("table" in pair or "belt" in pair for pair in report.pairs), report.pairs
        assert report.min_clearance_m <= 0.0
    with running(name, pm, 0) as iface:  # a reset clears the count
        assert iface.collision_report().collisions == 0


@pytest.mark.slow
def test_the_wall_is_planned_around_in_the_simulation(product):
    pm = ProcessModel.create(product, 3, "panda", WALL)
    with running("pybullet", pm, 4) as iface:
        result = run(GreedyStrategy(pm.product, 3), pm, iface, seed=4, max_cycles=400)
        report = iface.collision_report()
    assert result.assembled
    assert report.collisions == 0, report.pairs
    assert report.min_clearance_m >= pm.layout.clearance_m
