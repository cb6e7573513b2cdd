"""The default learners over ten seeds, judged exactly: what `sbc learn` gives a user.

For each default learner of `sbc learn` (three agents with separate Q-matrices, three
agents sharing one, one agent on 3 TLs, one agent on 1 TL; the module, default episodes
and hyper-parameters) and seeds 1..10, prints the exact gap of the derived strategy to
the exact optimum, the worst gap, and the training seconds.

    python benchmarks/bench_seeds.py [--seeds 10]
"""

from __future__ import annotations

import argparse
import statistics

from learning.config import LearnerConfig
from learning.solver import solve
from learning.trainer import Learner
from sbc.product import default_product

CASES = [
    ("multi, c = 3", 3, {"agents": "multi"}),
    ("multi shared Q, c = 3", 3, {"agents": "multi", "shared_q": True}),
    ("single, c = 3", 3, {"agents": "single"}),
    ("single, c = 1", 1, {"agents": "single"}),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    product = default_product()
    print(f"{'learner':<24}{'episodes':>10}{'worst gap':>11}{'train s':>9}  gaps per seed (%)")
    for name, tls, kw in CASES:
        optimum = solve(product, tls).optimal_mean_cycles
        gaps, secs, episodes = [], [], 0
        for seed in range(1, args.seeds + 1):
            learner = Learner.create(product, tls, LearnerConfig(seed=seed, curve_points=1, **kw))
            learner.train()
            episodes = learner.episode
            gaps.append(learner.evaluate_exact(detail=False).gap(optimum))
            secs.append(learner.train_seconds)
        worst = "fails" if None in gaps else f"{100 * max(gaps):.2f} %"
        cells = " ".join("F" if g is None else f"{100 * g:.2f}" for g in gaps)
        print(
            f"{name:<24}{episodes:>10,}{worst:>11}{statistics.median(secs):>9.2f}  {cells}",
            flush=True,
        )


if __name__ == "__main__":
    main()
