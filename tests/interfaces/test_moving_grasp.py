"""A backend whose belt does not move its parts refuses a grasp on the moving belt."""

from __future__ import annotations

from pathlib import Path

import pytest

from interfaces import create_interface
from process_models import ProcessModel
from process_models.timing import pick_place_state
from sbc.kernel.errors import InterfaceError
from sbc.kernel.product import default_product

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_kinematic_backend_refuses_an_interception():
    product = default_product()
    layout = ROOT / "examples" / "line" / "layout_continuous.toml"
    pm = ProcessModel.create(product, 3, layout_path=layout)
    plan = pm.plan_action(1, pick_place_state(product, 3, 1, 1), pm.home_configuration_rad)
    iface = create_interface("kinematic", product=product, cell=pm.cell_spec(),
                             robot=pm.robot_spec(), motion=pm.motion_model())  # fmt: skip
    with iface:
        iface.reset(0)
        with pytest.raises(InterfaceError, match="cannot move the arm while the gripper acts"):
            iface.execute(plan)
