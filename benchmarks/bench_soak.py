"""Soak run: the PyBullet pipeline for many seeded episodes in a row in one process.

Learns the 3-TL module with three agents once, then runs the control model on a fresh
PyBullet cell for each of N seeds (connect, assemble, close), and reports successes,
resident-memory growth (from /proc/self/status) and wall time.

    python benchmarks/bench_soak.py [--episodes 100] [--tls 3]
"""

from __future__ import annotations

import argparse
import time

from interfaces import create_interface
from learning.config import LearnerConfig
from learning.pipeline import control_model_from_learner
from learning.trainer import Learner
from process_models import ProcessModel
from sbc.cli.run import _accuracy as mount_accuracy
from sbc.kernel.product import default_product
from sbc.kernel.runtime import run


def rss_mib() -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--tls", type=int, default=3)
    args = ap.parse_args()
    product = default_product()
    learner = Learner.create(product, args.tls, LearnerConfig(agents="multi", curve_points=1))
    learner.train()
    cm = control_model_from_learner(learner)
    pm = ProcessModel.create(product, args.tls)
    t0 = time.perf_counter()
    successes = cycles = 0
    sim = 0.0
    worst_mm = 0.0
    rss_start = None
    for seed in range(args.episodes):
        iface = create_interface(
            "pybullet",
            product=product,
            cell=pm.cell_spec(),
            robot=pm.robot_spec(),
            motion=pm.motion_model(),
        )
        with iface:
            result = run(cm, pm, iface, seed=seed)
            accuracy = mount_accuracy(iface, pm.cell_spec(), product.n_parts)
        successes += result.assembled
        cycles += result.cycles
        sim += result.sim_seconds
        worst_mm = max(worst_mm, accuracy.get("max_mount_error_mm", float("nan")))
        if seed == 0:
            rss_start = rss_mib()  # after the first run: caches and imports are warm
        if (seed + 1) % 25 == 0:
            print(f"after {seed + 1} episodes: rss {rss_mib():.1f} MiB", flush=True)
    wall = time.perf_counter() - t0
    rss_end = rss_mib()
    print(f"episodes: {args.episodes}")
    print(f"assembled: {successes}")
    print(f"mean_cycles: {cycles / args.episodes:.1f}")
    print(f"worst_mount_error_mm: {worst_mm:.2f}")
    print(f"rss_after_first_mib: {rss_start:.1f}")
    print(f"rss_end_mib: {rss_end:.1f}")
    print(f"rss_growth_mib: {rss_end - rss_start:.1f}")
    print(f"sim_seconds: {sim:.1f}")
    print(f"wall_seconds: {wall:.1f}")
    print(f"realtime_factor: {sim / wall:.1f}")


if __name__ == "__main__":
    main()
