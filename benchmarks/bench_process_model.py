"""Benchmark: time to plan one Pick&Place (collision-checked), cold and warm, its robot
duration, one collision check, and the same with a wall the planner must go around.

Run: ``python benchmarks/bench_process_model.py [--robot panda|ur5] [--tls 3] [--repeat 2000]``.
Prints ``key: value`` lines. *warm* plans find every collision check of their moves in
the cache (the steady state of a run: the same moves recur between cycles); *cold*
plans start from empty caches (the first cycle of a run, or a new cell state). Timings
on a shared machine are noisy: medians of many repeats.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from process_models import ProcessModel
from process_models.collision import Scene, check_configuration, create_data, query
from sbc.kernel.product import default_product

WALL = Path(__file__).parents[1] / "examples" / "obstacles" / "wall.toml"


def _cases(product, tls: int) -> list[tuple[int, tuple[int, ...]]]:
    # Every permitted Pick&Place from the empty assembly with each TL holding part 1,
    # and later assemblies: cycle through a few to avoid measuring one cached path.
    cases = []
    for tl in range(1, tls + 1):
        belt = [0] * tls
        belt[tl - 1] = 1
        cases.append((tl, (0,) * product.n_parts + tuple(belt)))
        belt[tl - 1] = 6
        cases.append((tl, (1,) + (0,) * (product.n_parts - 1) + tuple(belt)))
    return cases


def _clear(pm: ProcessModel) -> None:
    pm.context.checker._cache.clear()
    pm.context.detours._cache.clear()  # detours too: a cold plan searches them again


def _measure(pm: ProcessModel, cases, repeat: int, cold_repeat: int, prefix: str) -> None:
    q = pm.home_configuration_rad
    cold = []
    for i in range(cold_repeat):
        action, state = cases[i % len(cases)]
        _clear(pm)
        t = time.perf_counter()
        pm.plan_action(action, state, q)
        cold.append(time.perf_counter() - t)
    for action, state in cases:  # warm-up
        pm.plan_action(action, state, q)
    times, durations = [], []
    for i in range(repeat):
        action, state = cases[i % len(cases)]
        t = time.perf_counter()
        plan = pm.plan_action(action, state, q)
        times.append(time.perf_counter() - t)
        durations.append(plan.duration_s)
    times.sort()
    n_segments = sum(1 for s in plan.steps if hasattr(s, "duration_s"))
    print(f"{prefix}segments_per_pick_place: {n_segments}")
    print(f"{prefix}plan_ms_median: {times[len(times) // 2] * 1e3:.3f}")
    print(f"{prefix}plan_ms_p99: {times[int(len(times) * 0.99)] * 1e3:.3f}")
    print(f"{prefix}plan_cold_ms_median: {statistics.median(cold) * 1e3:.2f}")
    print(f"{prefix}plan_cold_ms_max: {max(cold) * 1e3:.2f}")
    print(f"{prefix}plan_robot_s_mean: {sum(durations) / len(durations):.3f}")
    print(f"{prefix}plan_robot_s_max: {max(durations):.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="panda")
    parser.add_argument("--tls", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=2000)
    parser.add_argument("--cold-repeat", type=int, default=30)
    args = parser.parse_args()

    product = default_product()
    t0 = time.perf_counter()
    pm = ProcessModel.create(product, args.tls, args.robot)
    build_s = time.perf_counter() - t0
    world = pm.context.world
    print(f"robot: {pm.robot.name}")
    print(f"tls: {args.tls}")
    print(f"build_with_ik_s: {build_s:.3f}")
    print(f"taught_points: {len(pm.context.taught)}")
    print(f"robot_geometries: {len(pm.robot.kinematics.geometry.geometryObjects)}")
    print(f"self_collision_pairs: {len(world.group_index['self'])}")
    print(f"collision_pairs_in_model: {world.n_pairs}")

    # One configuration: the robot's self-collision pairs, and a busy cell.
    data = create_data(world)
    q = pm.context.taught.tl_above(1)
    for name, scene in (
        ("self", None),
        ("busy_cell", Scene((1, 2, 6), frozenset({1, 2, 3}), 7)),
    ):
        qq = (
            query(world, Scene((0,) * args.tls), groups=["self"])
            if scene is None
            else query(world, scene)
        )
        ts = []
        for _ in range(2000):
            t = time.perf_counter()
            check_configuration(world, data, q, qq)
            ts.append(time.perf_counter() - t)
        print(f"check_{name}_pairs: {int(qq.mask.sum())}")
        print(f"check_{name}_us_median: {statistics.median(ts) * 1e6:.1f}")

    _measure(pm, _cases(product, args.tls), args.repeat, args.cold_repeat, "")
    t0 = time.perf_counter()
    wall = ProcessModel.create(product, args.tls, args.robot, WALL)
    print(f"wall_build_s: {time.perf_counter() - t0:.3f}")
    _measure(
        wall, _cases(product, args.tls), max(200, args.repeat // 10), args.cold_repeat, "wall_"
    )
    found = [d for d in wall.context.detours._cache.values() if d]
    routed = sum(len(d) for d in found)
    print(f"wall_detour_waypoints: {routed} in {len(found)} detours")


if __name__ == "__main__":
    main()
