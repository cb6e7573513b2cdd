"""A run on the continuous belt: the time-optimal strategy of the example continuous
layout assembles on the kinematic and on the PyBullet backend, every grasp at the moving
part, deciding at the belt's ticks (so a run lasts whole belt cycles and both backends,
running the same plans on the same feed, take the same seconds)."""

from __future__ import annotations

from pathlib import Path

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


def _run(name: str):  # noqa: ANN202
    from interfaces import create_interface

    product = default_product()
    pm = ProcessModel.create(product, 3, layout_path=LAYOUT)
    timing = cell_timing(pm)
    strategy = _Optimal(product, 3, solve_time(product, 3, timing))
    iface = create_interface(name, product=product, cell=pm.cell_spec(),
                             robot=pm.robot_spec(), motion=pm.motion_model())  # fmt: skip
    with iface:
        out = run_on(strategy, pm, iface, seed=0, max_cycles=200)  # type: ignore[arg-type]
    assert out.result.assembled
    assert out.result.deviations == []
    assert out.figures["collisions"] == 0
    assert out.figures["max_mount_error_mm"] <= 5.0
    cycles = out.result.sim_seconds / timing.belt.cycle_s
    assert abs(cycles - round(cycles)) < 1e-6  # the run ends at a belt tick
    return out.result.sim_seconds


@pytest.mark.slow
def test_the_continuous_belt_runs_on_the_kinematic_backend():
    _run("kinematic")


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="issue 25, open: after a moving grasp PyBullet releases pins 4/5 away from "
    "their mount poses with this strategy on seed 0 (the learned model's seed 0 assembles)",
)
def test_the_continuous_belt_runs_on_pybullet_as_on_the_kinematic_backend():
    assert _run("pybullet") == pytest.approx(_run("kinematic"), abs=1e-6)
