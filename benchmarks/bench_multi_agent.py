"""Readings of the paper's multi-agent scheme, judged exactly over seeds.

For each case (the module on 3 TLs; a 3-part product with rules "2 after 1", "3 after 1"
on 3, 4 and 6 TLs) and each reading of the scheme (who learns from a step in which no
agent proposed Pick&Place; what an agent with equal Q-values proposes; separate or
shared Q-matrices), learn with the default settings for every seed and print the exact
gap of the derived strategy to the exact optimum (``F`` = the strategy can fail: its
success probability is below 1). The last column counts agent c's reduced states with a
permitted part whose two Q-values are both exactly 0 (median over seeds): the mechanism
behind the drift of the ``"none"`` tie-break.

    python benchmarks/bench_multi_agent.py [--seeds 10] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time

from learning import kernel as K
from learning.config import LearnerConfig
from learning.solver import solve
from learning.trainer import Learner
from sbc.kernel.mdp import feasible_masks
from sbc.kernel.product import Product, default_product

READINGS = [
    (none_step, tie, shared)
    for shared in (False, True)
    for none_step in ("nobody", "all", "last", "random")
    for tie in ("pick", "none")
]


def three_parts() -> Product:
    """Parts 1, 2, 3 with "2 after 1", "3 after 1" (the chain family would be 1-2-3)."""
    from sbc.kernel.product import parse_product

    doc = {
        "product": {"name": "three-part", "rules": ["2 after 1", "3 after 1"]},
        "parts": [{"number": i, "name": f"part {i}"} for i in (1, 2, 3)],
    }
    return parse_product(doc)[0]


def zero_rows(learner: Learner) -> int:
    """Agent c's reduced states with a permitted part whose Q-values are both 0."""
    t, p, n = learner.tables, learner.product, learner.n_parts
    table = 0 if learner.config.shared_q else learner.tls - 1
    count = 0
    for mask in feasible_masks(p):
        for part in range(1, n + 1):
            if mask != p.full_mask and p.can_mount(part, mask):
                row = K.find_row(t.keys, t.rows, table, K.encode_agent(mask, part, n), t.shift)
                if row >= 0 and t.q[table, row, 0] == 0.0 and t.q[table, row, 1] == 0.0:
                    count += 1
    return count


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds of the module case")
    ap.add_argument("--quick", action="store_true", help="the default readings only")
    args = ap.parse_args()
    cases = [("module, c = 3", default_product(), 3, args.seeds)]
    cases += [(f"3 parts, c = {c}", three_parts(), c, max(1, args.seeds // 2)) for c in (3, 4, 6)]
    readings = [r for r in READINGS if r[:2] == ("nobody", "pick")] if args.quick else READINGS
    t0 = time.perf_counter()
    print(f"{'case':<16}{'none step':<10}{'tie':<6}{'Q':<9}{'ok':>6}{'max gap':>9}  "
          f"{'zero rows':>9}  gaps per seed (%)")  # fmt: skip
    for name, product, c, seeds in cases:
        optimum = solve(product, c).optimal_mean_cycles
        for none_step, tie, shared in readings:
            gaps, zeros = [], []
            for seed in range(1, seeds + 1):
                cfg = LearnerConfig(
                    preset="paper", agents="multi", shared_q=shared, seed=seed, none_step=none_step,
                    tie_break=tie, curve_points=1,
                )  # fmt: skip
                learner = Learner.create(product, c, cfg)
                learner.train()
                gaps.append(learner.evaluate_exact(detail=False).gap(optimum))
                zeros.append(zero_rows(learner))
            ok = sum(g is not None and g <= 0.01 for g in gaps)
            worst = "F" if None in gaps else f"{100 * max(gaps):.2f}"
            cells = " ".join("F" if g is None else f"{100 * g:.2f}" for g in gaps)
            q = "shared" if shared else "separate"
            print(
                f"{name:<16}{none_step:<10}{tie:<6}{q:<9}{ok:>3}/{seeds:<2}{worst:>9}  "
                f"{statistics.median(zeros):>9.0f}  {cells}",
                flush=True,
            )
    print(f"seconds: {time.perf_counter() - t0:.1f}")


if __name__ == "__main__":
    main()
