"""A run on the continuous belt: the time-optimal strategy of the example continuous
layout assembles on the kinematic and on the PyBullet backend, every grasp at the moving
part, deciding at the belt's ticks (so a run lasts whole belt cycles and both backends,
running the same plans on the same feed, take the same seconds)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from learning.time_solver import TimedSolution, solve_time
from process_models import ProcessModel
from process_models.timing import cell_timing
from sbc.api.running import run_on
from sbc.kernel.product import Product, default_product

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "examples" / "line" / "layout_continuous.toml"


class _Optimal:
    """The exact time optimum as a strategy on state vectors."""

    def __init__(self, product: Product, tls: int, solution: TimedSolution) -> None:
        self.product, self.tls, self.solution = product, tls, solution

    def action_for(self, state: tuple[int, ...]) -> int:
        n = self.product.n_parts
        mask = sum(1 << (p - 1) for p in range(1, n + 1) if state[p - 1] == p)
        return self.solution.action(mask, list(state[n:]))


@pytest.fixture(scope="module")
def cell():  # noqa: ANN201
    """The example continuous cell, its timing (every Pick&Place planned as an
    interception) and its exact time optimum as a strategy: built once."""
    product = default_product()
    pm = ProcessModel.create(product, 3, layout_path=LAYOUT)
    timing = cell_timing(pm)
    return pm, timing, _Optimal(product, 3, solve_time(product, 3, timing))


def _run(name: str, cell) -> float:  # noqa: ANN001
    from interfaces import create_interface

    pm, timing, strategy = cell
    iface = create_interface(name, product=pm.product, cell=pm.cell_spec(),
                             robot=pm.robot_spec(), motion=pm.motion_model())  # fmt: skip
    with iface:
        out = run_on(strategy, pm, iface, seed=0, max_cycles=200)  # type: ignore[arg-type]
    assert out.result.assembled, name
    assert out.result.deviations == [], name
    assert out.figures["collisions"] == 0, name
    # Every grasp at the moving part: mounted as on the indexed belt (0.055 mm there).
    # A pin tilted in the gripper missed the station's capture (5 degrees); the TCP's lag
    # of up to a step of belt travel at a segment's end, frozen into the grasp, left
    # parts 0.7 mm off; both are fixed (0.08 mm).
    assert out.figures["max_mount_error_mm"] <= 0.25, name
    assert out.figures["max_mount_error_deg"] <= 0.5, name
    cycles = out.result.sim_seconds / timing.belt.cycle_s
    assert abs(cycles - round(cycles)) < 1e-6, name  # the run ends at a belt tick
    return out.result.sim_seconds


@pytest.mark.slow
def test_the_continuous_belt_runs_on_pybullet_as_on_the_kinematic_backend(cell):
    # The same plans on the same feed, deciding at the same belt ticks: the same seconds.
    kinematic = _run("kinematic", cell)
    assert _run("pybullet", cell) == pytest.approx(kinematic, abs=1e-6)


def test_the_pybullet_belt_carries_its_parts_upright_and_on_time():
    # The 12 mm pins are the narrowest parts: left to physics between the belt's
    # impositions they tipped over by up to 20 degrees within two pitches, and the
    # fingers then closed on a tilted part. Seed 0's feed brings pins within 4 cycles.
    from interfaces import create_interface
    from interfaces._quiet_pybullet import pb

    product = default_product()
    pm = ProcessModel.create(product, 3, layout_path=LAYOUT)
    iface = create_interface("pybullet", product=product, cell=pm.cell_spec(),
                             robot=pm.robot_spec(), motion=pm.motion_model())  # fmt: skip
    worst = {"tilt_deg": 0.0}
    seen: set[int] = set()

    def measure(_t: float) -> None:
        for body in list(iface._on_belt):  # noqa: SLF001 - the parts the belt carries
            part = iface._parts[body]  # noqa: SLF001
            seen.add(part)
            orn = pb.getBasePositionAndOrientation(body, physicsClientId=iface._cid)[1]  # noqa: SLF001
            up = float(np.asarray(pb.getMatrixFromQuaternion(orn))[8])
            worst["tilt_deg"] = max(worst["tilt_deg"], math.degrees(math.acos(min(1.0, up))))

    with iface:
        iface.reset(0)
        iface.add_step_listener(measure)
        decided = 0.0
        for _ in range(4):
            iface.await_belt_tick(decided)
            decided = iface.sim_time_s
            # At a tick every part the belt carries stands on its TL (measured).
            obs = iface.observe()
            assert sum(1 for p in obs.tl_parts if p) == len(
                [b for b in iface._on_belt if iface._travel(b, iface._steps) <= 0.2 + 1e-9]  # noqa: SLF001
            )
    assert {4, 5} & seen, "seed 0's feed brought no pin within 4 cycles"
    assert worst["tilt_deg"] < 0.1
