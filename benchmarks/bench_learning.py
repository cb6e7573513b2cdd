"""Learning speed: environment steps per second and time to criterion.

Prints, side by side, for 1 TL single agent, 3 TLs single agent and 3 TLs with three
agents (separate and shared Q-matrices): steps per second, and the training episodes and
seconds until the greedy strategy first always succeeds with mean cycles within 10 % and
within 1 % of the exact optimum (exact evaluation at 100 points of the run; evaluation
time is not counted as learning time). Medians over seeds.

    python benchmarks/bench_learning.py [--seeds 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

from learning.config import LearnerConfig
from learning.kernel import ST_STEPS
from learning.solver import solve
from learning.trainer import Learner
from sbc.kernel.product import default_product

CASES = [
    ("1 TL, single", 1, "single", False, 200_000),
    ("3 TLs, single", 3, "single", False, 1_500_000),
    ("3 TLs, multi", 3, "multi", False, 100_000),
    ("3 TLs, multi shared-Q", 3, "multi", True, 100_000),
]


def first_reaching(learner: Learner, optimum: float, tol: float) -> tuple[int, float] | None:
    for p in learner.curve:
        gap = p.evaluation.gap(optimum)
        if gap is not None and gap <= tol:
            return p.episodes, p.train_seconds
    return None


def fmt(values: list[tuple[int, float] | None]) -> str:
    hits = [v for v in values if v is not None]
    if len(hits) < len(values):
        return f"not reached in {len(values) - len(hits)}/{len(values)} runs"
    eps = statistics.median(v[0] for v in hits)
    sec = statistics.median(v[1] for v in hits)
    return f"{eps:>9,.0f} ep {sec:7.3f} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    product = default_product()
    # warm-up: compile (or load the cache) outside the timings
    for agents in ("single", "multi"):
        Learner.create(
            product, 2, LearnerConfig(preset="paper", agents=agents, episodes=100, curve_points=1)
        ).train()
    rows = []
    for name, tls, agents, shared, episodes in CASES:
        optimum = solve(product, tls).optimal_mean_cycles
        r10, r1, sps = [], [], []
        for seed in range(1, args.seeds + 1):
            cfg = LearnerConfig(
                preset="paper",
                agents=agents,
                shared_q=shared,
                episodes=episodes,
                seed=seed,
                curve_points=100,
            )
            learner = Learner.create(product, tls, cfg)
            learner.train()
            r10.append(first_reaching(learner, optimum, 0.10))
            r1.append(first_reaching(learner, optimum, 0.01))
            sps.append(learner.stats[ST_STEPS] / learner.train_seconds)
        rows.append((name, statistics.median(sps), fmt(r10), fmt(r1), r10))
    print(f"{'case':<24}{'steps/s':>12}   {'to within 10 %':<28}{'to within 1 %':<28}")
    for name, sps, t10, t1, _ in rows:
        print(f"{name:<24}{sps / 1e6:>9.1f} M   {t10:<28}{t1:<28}")
    single3 = [v[1] for v in rows[1][4] if v]
    multi3 = [v[1] for v in rows[2][4] if v]
    if single3 and multi3:
        ratio = statistics.median(single3) / statistics.median(multi3)
        print(f"ratio_3tl_single_over_multi_time_to_10pct: {ratio:.1f}  (paper: about 10)")
    t0 = time.perf_counter()
    long = Learner.create(
        product, 3, LearnerConfig(preset="paper", episodes=1_000_000, curve_points=1)
    )
    long.train()
    print(f"steps_per_second_3tl_single: {long.stats[ST_STEPS] / long.train_seconds:.3g}")
    print(f"wall_seconds: {time.perf_counter() - t0:.2f}")


if __name__ == "__main__":
    main()
