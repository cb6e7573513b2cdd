"""The default learners over ten seeds, judged exactly: what `sbc learn` gives a user.

For each default learner of `sbc learn` (c agents, one agent; the module on 3 TLs and
on 1 TL; default budgets and hyper-parameters) and, for comparison, the paper's learners
(``--preset paper``), and seeds 1..10, prints the exact gap of the derived strategy to
the exact optimum, the worst gap, and the training seconds. The wider comparison is
``benchmarks/suite.py``.

    python benchmarks/bench_seeds.py [--seeds 10]
"""

from __future__ import annotations

import argparse
import statistics

from learning.config import LearnerConfig
from learning.solver import solve
from learning.trainer import Learner
from sbc.kernel.product import default_product

CASES = [
    ("multi, c = 3", 3, {"agents": "multi"}),
    ("single, c = 3", 3, {"agents": "single"}),
    ("single, c = 1", 1, {"agents": "single"}),
    ("multi, c = 1", 1, {"agents": "multi"}),
    ("paper multi, c = 3", 3, {"agents": "multi", "preset": "paper"}),
    ("paper multi shared Q", 3, {"agents": "multi", "shared_q": True, "preset": "paper"}),
    ("paper single, c = 3", 3, {"agents": "single", "preset": "paper"}),
    ("paper single, c = 1", 1, {"agents": "single", "preset": "paper"}),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    product = default_product()
    print(f"{'learner':<24}{'budget':>13}{'worst gap':>11}{'train s':>9}  gaps per seed (%)")
    for name, tls, kw in CASES:
        optimum = solve(product, tls).optimal_mean_cycles
        gaps, secs, episodes = [], [], ""
        for seed in range(1, args.seeds + 1):
            learner = Learner.create(product, tls, LearnerConfig(seed=seed, curve_points=1, **kw))
            learner.train()
            episodes = f"{learner.budget:,} {learner.unit[:2]}"
            gaps.append(learner.evaluate_exact(detail=False).gap(optimum))
            secs.append(learner.train_seconds)
        worst = "fails" if None in gaps else f"{100 * max(gaps):.2f} %"
        cells = " ".join("F" if g is None else f"{100 * g:.2f}" for g in gaps)
        print(
            f"{name:<24}{episodes:>13}{worst:>11}{statistics.median(secs):>9.2f}  {cells}",
            flush=True,
        )


if __name__ == "__main__":
    main()
