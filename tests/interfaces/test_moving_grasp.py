"""Grasps on the continuous belt: a backend whose belt moves its parts (the kinematic one
on a continuous cell) takes the part the interception was planned for; one whose belt
stands still between indexes refuses the plan."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from interfaces import create_interface
from process_models import ProcessModel
from sbc.kernel.errors import InterfaceError
from sbc.kernel.product import default_product

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "examples" / "line" / "layout_continuous.toml"


def _first_pick(pm: ProcessModel, state: tuple[int, ...]) -> int:
    """A permitted Pick&Place in ``state`` (a part without prerequisites on some TL)."""
    for k in range(1, pm.tls + 1):
        try:
            pm.check_action(k, state)
        except Exception:  # noqa: BLE001 - any refusal: try the next TL
            continue
        return k
    return 0


def _cell(seed: int):  # noqa: ANN202
    product = default_product()
    pm = ProcessModel.create(product, 3, layout_path=LAYOUT)
    return product, pm


@pytest.mark.slow
def test_the_kinematic_backend_grasps_the_moving_part_at_the_planned_instant():
    product, pm = _cell(0)
    iface = create_interface("kinematic", product=product, cell=pm.cell_spec(),
                             robot=pm.robot_spec(), motion=pm.motion_model())  # fmt: skip
    with iface:
        for seed in range(20):  # the first seed whose initial belt has a permitted pick
            iface.reset(seed)
            state = pm.state_vector(iface.observe())
            k = _first_pick(pm, state)
            if k:
                break
        assert k, "no seed in 0..19 starts with a permitted pick"
        part = state[product.n_parts + k - 1]
        plan = pm.plan_action(k, state, np.asarray(pm.home_configuration_rad))
        iface.execute(plan)
        obs = iface.observe()
        # Placed where the plan put it: mounted, not held, not dropped.
        assert part in obs.mounted_parts and obs.held_part == 0
        assert iface.loose_parts() == []
        assert iface.collision_report().collisions == 0
        # The same plan one belt tick late finds the part gone from under the gripper.
        iface.reset(seed)
        iface.await_belt_tick(0.0)
        iface.execute(plan)
        assert part not in iface.observe().mounted_parts


@pytest.mark.slow
def test_a_backend_with_an_indexed_belt_refuses_an_interception():
    product, pm = _cell(0)
    cell = dataclasses.replace(pm.cell_spec(), belt_mode="indexed")
    iface = create_interface("kinematic", product=product, cell=cell,
                             robot=pm.robot_spec(), motion=pm.motion_model())  # fmt: skip
    with iface:
        for seed in range(20):
            iface.reset(seed)
            state = pm.state_vector(iface.observe())
            k = _first_pick(pm, state)
            if k:
                break
        plan = pm.plan_action(k, state, np.asarray(pm.home_configuration_rad))
        with pytest.raises(InterfaceError, match="cannot move the arm while the gripper acts"):
            iface.execute(plan)
