"""Benchmark: learning seconds per module, judged exactly against the time-aware optimum.

Run: ``python benchmarks/bench_time_objective.py [--seeds 5] [--layout FILE]``.

For every seed it runs what ``sbc learn --tls 3 --agents multi|single --objective time
--seed S`` runs (the default learners, their default budgets) and prints the exact gap
of the derived strategy to the exact time optimum, then the same for the paper's
learners (``--preset paper``: value management; and ``--management paper``, the index
rule) for comparison. A second table, per layout, gives the exact
seconds per module of the greedy rule "mount what fits, highest TL first", of the
cycle-optimal and of the time-optimal strategy, and in how many reachable states the
time optimum differs from the greedy rule (the README's "Production-aware control").
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from control_models.baseline import greedy_actions
from learning.config import LearnerConfig
from learning.solver import solve
from learning.time_exact import evaluate_timed, long_run
from learning.time_solver import solve_time
from learning.trainer import Learner
from process_models import ProcessModel
from process_models.robot import load_robot
from process_models.timing import cell_timing
from sbc.kernel.mdp import state_space
from sbc.kernel.product import Product, default_product
from sbc.kernel.smdp import reachable_timed, timed_transitions
from sbc.kernel.timing import BeltClock, CellTiming

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "line"


def learners(timing: CellTiming, seeds: int) -> None:
    product, c = default_product(), 3
    opt = solve_time(product, c, timing).optimal_mean_seconds
    print(f"time optimum (exact): {opt:.4f} s per module  [{timing.source}]")
    print("| learner | preset, management | seeds <= 0.1 % | gaps (exact, %) | seconds per run |")
    print("|---|---|---|---|---|")
    for agents, preset, management in (
        ("multi", "sbc", None), ("single", "sbc", None), ("multi", "paper", None),
        ("single", "paper", None), ("multi", "paper", "index"),
    ):  # fmt: skip
        gaps, secs = [], []
        for seed in range(1, seeds + 1):
            cfg = LearnerConfig(
                agents=agents, objective="time", seed=seed, management=management, preset=preset
            )
            t0 = time.perf_counter()
            learner = Learner.create(product, c, cfg, timing)
            learner.train()
            secs.append(time.perf_counter() - t0)
            g = learner.evaluate_exact().gap(opt)
            gaps.append(np.inf if g is None else 100 * g)
        ok = sum(g <= 0.1 for g in gaps)
        shown = ", ".join(f"{g:.3f}" for g in gaps)
        label = preset + (f", {cfg.arbiter}" if agents == "multi" else "")
        print(f"| {agents} | {label} | {ok}/{seeds} | {shown} | {np.median(secs):.1f} |")


def layouts(timings: list[CellTiming]) -> None:
    product, c = default_product(), 3
    space = state_space(product, c)
    cycle_opt = solve(product, c).policy.ravel().astype(np.int64)
    print()
    print("| belt | time optimum s | greedy s (+%) | cycle-optimal s (+%) | states differing "
          "from greedy | long run: optimum / greedy s |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for t in timings:
        # The rule in every dense state (a table asked of the rule over the states the
        # paper's model meets lacks the states a continuous belt's multi-TL steps lead
        # to), among the picks the robot can make.
        greedy = greedy_actions(product, space, t)
        opt = solve_time(product, c, t)
        best = opt.optimal_mean_seconds
        g = evaluate_timed(space, greedy, t).mean_seconds
        cy = evaluate_timed(space, cycle_opt, t).mean_seconds
        tt = timed_transitions(space, opt.actions, t)
        seen = reachable_timed(space, tt) & (tt.kind != 4)
        differ = int((seen & (opt.actions != greedy)).sum())
        lo, lg = (
            long_run(space, opt.actions, t).mean_seconds,
            long_run(space, greedy, t).mean_seconds,
        )
        print(f"| {t.belt.mode}, {t.belt.cycle_s:g} s | {best:.3f} | {g:.3f} (+{100 * (g / best - 1):.2f}) "
              f"| {cy:.3f} (+{100 * (cy / best - 1):.2f}) | {differ} of {int(seen.sum())} "
              f"| {lo:.3f} / {lg:.3f} |")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--layout", default=None, help="layout of the learner table")
    parser.add_argument("--skip-learners", action="store_true")
    args = parser.parse_args()
    product, c = default_product(), 3
    pm = ProcessModel.create(product, c, layout_path=args.layout)
    base = cell_timing(pm)
    if not args.skip_learners:
        learners(base, args.seeds)
    tasks = base.tasks
    indexed = [CellTiming(BeltClock("indexed", s), tasks, base.source) for s in (1.0, 0.5, 2.0)]
    layouts(indexed + [continuous(product, c, s) for s in (0.7, 1.0, 1.5, 2.5)])


def continuous(product: Product, c: int, cycle_s: float) -> CellTiming:
    """The timing of ``examples/line/layout_continuous.toml`` at ``cycle_s`` per pitch:
    every Pick&Place planned as the interception of the part moving at that speed (the
    task times and the picks that cannot be intercepted depend on it)."""
    pm = ProcessModel.create(product, c, layout_path=EXAMPLES / "layout_continuous.toml")
    layout = dataclasses.replace(pm.layout, belt_cycle_s=cycle_s)
    return cell_timing(ProcessModel(product, layout, load_robot("panda")))


if __name__ == "__main__":
    main()
