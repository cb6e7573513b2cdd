"""Realtime factor of a full assembly on the PyBullet backend in DIRECT mode.

Runs the greedy strategy (highest-index permitted TL) for several seeds and prints, per
seed and in total, simulated seconds, wall seconds of the runtime loop, and the realtime
factor (simulated / wall); also the factor including ``connect`` and ``reset`` (URDF
loading). Target: >= 80x on an idle machine. The realtime factor alone would reward a
simulation that settles slowly (more simulated seconds), so compare ``wall_seconds``
too when changing ``--rate-hz`` or ``--solver-iterations``. Usage::

    python benchmarks/bench_runtime.py [--seeds 5] [--robot panda] [--interface pybullet]
        [--rate-hz 120] [--solver-iterations 20]
"""

from __future__ import annotations

import argparse
import time

from control_models.baseline import GreedyStrategy as Greedy
from interfaces import create_interface
from process_models import ProcessModel
from sbc.kernel.product import default_product
from sbc.kernel.runtime import run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--interface", default="pybullet")
    ap.add_argument("--rate-hz", type=float, help="pybullet: simulation rate (default 120)")
    ap.add_argument("--solver-iterations", type=int, help="pybullet: default 20")
    ap.add_argument(
        "--no-skip-rest", action="store_true", help="pybullet: step through a cell at rest too"
    )
    args = ap.parse_args()
    options = {}
    if args.no_skip_rest:
        options["skip_rest"] = False
    if args.rate_hz is not None:
        options["rate_hz"] = args.rate_hz
    if args.solver_iterations is not None:
        options["solver_iterations"] = args.solver_iterations
    product = default_product()
    pm = ProcessModel.create(product, 3, robot=args.robot)
    cm = Greedy(product, 3)
    sim = wall = wall_all = 0.0
    steps = 0
    for seed in range(args.seeds):
        t0 = time.perf_counter()
        iface = create_interface(
            args.interface,
            product=product,
            cell=pm.cell_spec(),
            robot=pm.robot_spec(),
            motion=pm.motion_model(),
            **options,
        )
        with iface:
            res = run(cm, pm, iface, seed=seed)
            steps += getattr(iface, "physics_steps", 0)
        total = time.perf_counter() - t0
        sim += res.sim_seconds
        wall += res.wall_seconds
        wall_all += total
        print(
            f"seed {seed}: assembled={res.assembled} cycles={res.cycles} "
            f"sim={res.sim_seconds:.1f}s wall={res.wall_seconds:.3f}s "
            f"realtime_factor={res.realtime_factor:.1f} (with connect {res.sim_seconds / total:.1f})"
        )
    print(f"interface: {args.interface}")
    for key, value in options.items():
        print(f"{key}: {value}")
    print(f"robot: {args.robot}")
    print(f"sim_seconds: {sim:.1f}")
    if steps:
        print(f"physics_steps: {steps} (a cell at rest passes its time without them)")
    print(f"wall_seconds: {wall:.3f}")
    print(f"realtime_factor: {sim / wall:.1f}")
    print(f"realtime_factor_with_connect: {sim / wall_all:.1f}")


if __name__ == "__main__":
    main()
