"""Benchmark: time to plan one Pick&Place after warm-up, and its robot duration.

Run: ``python benchmarks/bench_process_model.py [--robot panda|ur5] [--tls 3] [--repeat 2000]``.
Prints ``key: value`` lines; the target is <= 1-2 ms per Pick&Place plan.
"""

from __future__ import annotations

import argparse
import time

from process_models import ProcessModel
from sbc.product import default_product


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="panda")
    parser.add_argument("--tls", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=2000)
    args = parser.parse_args()

    product = default_product()
    t0 = time.perf_counter()
    pm = ProcessModel.create(product, args.tls, args.robot)
    build_s = time.perf_counter() - t0

    # Every permitted Pick&Place from the empty assembly with each TL holding part 1,
    # and later assemblies: cycle through a few to avoid measuring one cached path.
    cases = []
    for tl in range(1, args.tls + 1):
        belt = [0] * args.tls
        belt[tl - 1] = 1
        cases.append((tl, (0,) * product.n_parts + tuple(belt)))
        belt[tl - 1] = 6
        cases.append((tl, (1,) + (0,) * (product.n_parts - 1) + tuple(belt)))
    q = pm.home_configuration_rad
    for action, state in cases:  # warm-up
        pm.plan_action(action, state, q)
    times = []
    durations = []
    for i in range(args.repeat):
        action, state = cases[i % len(cases)]
        t = time.perf_counter()
        plan = pm.plan_action(action, state, q)
        times.append(time.perf_counter() - t)
        durations.append(plan.duration_s)
    times.sort()
    n_segments = sum(1 for s in plan.steps if hasattr(s, "duration_s"))
    print(f"robot: {pm.robot.name}")
    print(f"tls: {args.tls}")
    print(f"build_with_ik_s: {build_s:.3f}")
    print(f"taught_points: {len(pm.context.taught)}")
    print(f"segments_per_pick_place: {n_segments}")
    print(f"plan_ms_median: {times[len(times) // 2] * 1e3:.3f}")
    print(f"plan_ms_p99: {times[int(len(times) * 0.99)] * 1e3:.3f}")
    print(f"plan_robot_s_mean: {sum(durations) / len(durations):.3f}")
    print(f"plan_robot_s_max: {max(durations):.3f}")


if __name__ == "__main__":
    main()
