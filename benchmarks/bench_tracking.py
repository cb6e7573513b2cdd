"""Executed clearance against the planning margin, and the tracking error, in PyBullet.

``python benchmarks/bench_tracking.py [--layouts default pillar window wall] [--seeds N]``
runs the greedy strategy on the PyBullet backend (DIRECT) and, for the same seed, on the
kinematic backend, and prints per run:

- ``assembled``, ``collisions`` (PyBullet);
- ``clearance`` (the layout's ``clearance_m``: what a checked transit move keeps along
  its whole commanded path) and ``executed`` (PyBullet's smallest measured distance on a
  transit move: the robot as it really moved), ``commanded`` (the kinematic backend's,
  the commanded path in the collision world);
- ``grasp`` (PyBullet's smallest distance on grasp and place moves from every body their
  rules do not allow);
- ``tracking`` (TCP against the commanded point at the same instant, lag included) and
  ``deviation`` (TCP against the commanded TCP path), both PyBullet's worst;
- ``same log``: whether the two backends' task logs are identical.

The acceptance set (issue 24): the default layout on seeds 0-9, the pillar, window and
wall layouts of ``examples/obstacles`` on seeds 0-4 (``--seeds`` caps both). The last
line says whether the executed clearance kept the layout's clearance on every run.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from control_models.baseline import GreedyStrategy
from interfaces import create_interface
from interfaces.reports import tracking_report
from process_models import ProcessModel
from sbc.kernel.product import default_product
from sbc.kernel.runtime import run

HERE = Path(__file__).parents[1] / "examples" / "obstacles"
SEEDS = {"default": 10, "pillar": 5, "window": 5, "wall": 5}


def one_run(name: str, seed: int, backend: str) -> tuple[dict[str, float], list[object]]:
    """One run of ``name`` (``default`` or an obstacle layout) on ``backend``: its figures
    and its task log."""
    product = default_product()
    layout = None if name == "default" else HERE / f"{name}.toml"
    pm = ProcessModel.create(product, 3, "panda", layout)
    iface = create_interface(
        backend,
        product=product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
    )
    with iface:
        result = run(GreedyStrategy(product, 3), pm, iface, seed=seed, max_cycles=400)
        report = iface.collision_report()  # type: ignore[attr-defined]
        tracking: dict[str, float] = tracking_report(iface)
    figures = {
        "assembled": float(bool(result.assembled)),
        "collisions": float(report.collisions),
        "clearance": 1000 * float(pm.cell_spec().clearance_m),
        "min": 1000 * report.min_clearance_m,
        "grasp": 1000 * report.min_contact_clearance_m,
        "tracking": float(tracking.get("max_tracking_error_mm", math.nan)),
        "deviation": float(tracking.get("max_path_deviation_mm", math.nan)),
    }
    return figures, [r.key() for r in result.log]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layouts", nargs="*", default=list(SEEDS), choices=list(SEEDS))
    ap.add_argument("--seeds", type=int, default=10, help="at most this many seeds each")
    args = ap.parse_args()
    print(
        "| layout | seed | assembled | collisions | clearance mm | executed mm | commanded mm "
        "| grasp mm | tracking mm | deviation mm | same log |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    worst_margin = math.inf
    worst = (0.0, 0.0)
    for name in args.layouts:
        for seed in range(min(SEEDS[name], args.seeds)):
            pb, pb_log = one_run(name, seed, "pybullet")
            kin, kin_log = one_run(name, seed, "kinematic")
            print(
                f"| {name} | {seed} | {bool(pb['assembled'])} | {int(pb['collisions'])} "
                f"| {pb['clearance']:.2f} | {pb['min']:.2f} | {kin['min']:.2f} "
                f"| {pb['grasp']:.2f} | {pb['tracking']:.2f} | {pb['deviation']:.2f} "
                f"| {pb_log == kin_log} |",
                flush=True,
            )
            worst_margin = min(worst_margin, pb["min"] - pb["clearance"])
            worst = (max(worst[0], pb["tracking"]), max(worst[1], pb["deviation"]))
    print()
    print(
        f"executed clearance - layout clearance, worst run: {worst_margin:+.2f} mm "
        f"({'kept' if worst_margin >= 0 else 'NOT kept'} on every run); worst tracking error "
        f"{worst[0]:.2f} mm, worst path deviation {worst[1]:.2f} mm"
    )


if __name__ == "__main__":
    main()
