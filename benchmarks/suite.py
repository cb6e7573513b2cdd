"""The problem suite: named cells with exact optima, and every learner judged exactly.

For each cell: the exact optimum (value iteration), the greedy rule's exact gap ("mount
what fits, highest TL first"), and each learner's exact gap over seeds (default 1-10)
with its default settings, with the median training seconds. A gap is the exact
expected cycles (or seconds) of the learned strategy over the optimum, minus 1; "F"
marks a strategy that can fail. Learners: the two defaults (one agent planning on its
learned model, c agents that learn when to let a part pass) and the paper's two.

The cells: the paper's module at c = 1, 3, 5; small products where the greedy rule is
0.5-1.2 % off (found by searching every precedence order of 3 and 4 parts), at c = 4, 5
and 6; the gearbox and the valve of ``examples/``; and the module's time objective on
an indexed and a continuous 1 s belt (seconds per module; the layouts' task times come
from the process model's plans).

    python benchmarks/suite.py                     # the whole table (about 40 min, 2 cores)
    python benchmarks/suite.py --seeds 3 --cells module-3,three-1after2-c4
    python benchmarks/suite.py --learners sbc-single,sbc-multi --json suite.json
    python benchmarks/suite.py --from-json suite.json   # the table again, no runs

Seeds 1-10 are the reported ones; the defaults were chosen on seeds 101-103
(``--first-seed 101 --seeds 3``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Cell:
    """One problem: a product (default module, a TOML file, or parts and rules), its TLs
    and, for the time objective, a layout (None: the default layout)."""

    name: str
    tls: int
    parts: int = 0
    rules: tuple[str, ...] = ()
    file: str | None = None
    objective: str = "cycles"
    layout: str | None = None


CELLS = [
    Cell("module-1", 1),
    Cell("module-3", 3),
    Cell("module-5", 5),
    Cell("three-1after2-c4", 4, 3, ("1 after 2",)),
    Cell("three-1after2-c5", 5, 3, ("1 after 2",)),
    Cell("three-1after2-c6", 6, 3, ("1 after 2",)),
    Cell("four-1after2-c5", 5, 4, ("1 after 2",)),
    Cell("four-2chains-c4", 4, 4, ("4 after 1", "3 after 2")),
    Cell("four-2chains-c5", 5, 4, ("4 after 1", "3 after 2")),
    Cell("gearbox-2", 2, file="examples/gearbox/product.toml"),
    Cell("gearbox-4", 4, file="examples/gearbox/product.toml"),
    Cell("valve-2", 2, file="examples/valve/product.toml"),
    Cell("valve-4", 4, file="examples/valve/product.toml"),
    Cell("module-3-time-indexed", 3, objective="time"),
    Cell(
        "module-3-time-continuous",
        3,
        objective="time",
        layout="examples/line/layout_continuous.toml",
    ),  # fmt: skip
]

#: Learner name -> LearnerConfig keywords.
LEARNERS = {
    "sbc-single": {"agents": "single"},
    "sbc-multi": {"agents": "multi"},
    "paper-single": {"agents": "single", "preset": "paper"},
    "paper-multi": {"agents": "multi", "preset": "paper"},
}


def product_of(cell: Cell):  # noqa: ANN201
    from sbc.kernel.product import default_product, load_product, parse_product

    if cell.file:
        return load_product(ROOT / cell.file)[0]
    if not cell.parts:
        return default_product()
    data = {
        "product": {"name": cell.name, "rules": list(cell.rules)},
        "parts": [{"number": i, "name": f"p{i}"} for i in range(1, cell.parts + 1)],
    }
    return parse_product(data, cell.name)[0]


def timing_of(cell: Cell):  # noqa: ANN201
    if cell.objective != "time":
        return None
    from process_models import ProcessModel
    from process_models.timing import cell_timing

    layout = None if cell.layout is None else ROOT / cell.layout
    return cell_timing(ProcessModel.create(product_of(cell), cell.tls, layout_path=layout))


def exact_mean(product, tls: int, actions, timing) -> float | None:  # noqa: ANN001
    """Exact expected cycles (seconds) of a dense strategy; None if it can fail."""
    from learning.exact import evaluate_actions
    from learning.time_exact import evaluate_timed
    from sbc.kernel.mdp import state_space

    space = state_space(product, tls)
    if timing is None:
        ev = evaluate_actions(space, actions, detail=False)
        return ev.mean_cycles if ev.always_succeeds else None
    tev = evaluate_timed(space, actions, timing, 1000, False)
    return tev.mean_seconds if tev.always_succeeds else None


def optimum_and_greedy(cell: Cell) -> tuple[float, float, int]:
    """``(optimum, greedy's mean, states)`` of a cell."""
    from learning.solver import solve
    from learning.time_solver import solve_time
    from sbc.kernel.mdp import state_space

    product, timing = product_of(cell), timing_of(cell)
    space = state_space(product, cell.tls)
    if timing is None:
        optimum = solve(product, cell.tls).optimal_mean_cycles
    else:
        optimum = solve_time(product, cell.tls, timing).optimal_mean_seconds
    from control_models.baseline import greedy_actions

    # Among the picks the robot can make (a continuous belt's reach).
    mean = exact_mean(product, cell.tls, greedy_actions(product, space, timing), timing)
    return optimum, float("nan") if mean is None else mean, space.size


def run_one(job: tuple[Cell, str, int]) -> dict:
    """Train one learner on one cell with one seed; its exact mean and seconds."""
    cell, learner_name, seed = job
    from learning.config import LearnerConfig
    from learning.trainer import Learner

    product, timing = product_of(cell), timing_of(cell)
    kw = dict(LEARNERS[learner_name])
    if cell.objective == "time":
        kw["objective"] = "time"
    cfg = LearnerConfig(seed=seed, curve_points=1, **kw)
    learner = Learner.create(product, cell.tls, cfg, timing)
    learner.train()
    mean = exact_mean(product, cell.tls, learner.dense_actions(), timing)
    return {
        "cell": cell.name,
        "learner": learner_name,
        "seed": seed,
        "mean": mean,
        "train_seconds": learner.train_seconds,
        "steps": int(learner.stats[1]),
        "explored": learner.explored_states,
    }


def warm(_: int) -> int:
    """Compile (or load) every kernel once per worker, outside the measurements."""
    from learning.config import LearnerConfig
    from learning.trainer import Learner

    product = product_of(Cell("warm", 2, 3, ("1 after 2",)))
    for kw in LEARNERS.values():
        cfg = LearnerConfig(seed=1, curve_points=1, episodes=50, **kw)
        Learner.create(product, 2, cfg).train()
    return os.getpid()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--cells", help="comma-separated cell names (default: all)")
    ap.add_argument("--learners", help="comma-separated learners (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", help="also write every result to this file")
    ap.add_argument("--from-json", help="no runs: print the table of a --json file")
    args = ap.parse_args()
    cells = CELLS
    if args.cells:
        wanted = args.cells.split(",")
        cells = [c for c in CELLS if c.name in wanted]
    learners = args.learners.split(",") if args.learners else list(LEARNERS)
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        names = {r["cell"] for r in saved["results"]}
        table([c for c in cells if c.name in names], learners, saved["base"], saved["results"])
        return
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"# problem suite: seeds {seeds[0]}..{seeds[-1]}, learners {', '.join(learners)}",
          flush=True)  # fmt: skip
    base = {}
    for cell in cells:
        base[cell.name] = optimum_and_greedy(cell)
    jobs = [(cell, ln, s) for cell in cells for ln in learners for s in seeds]
    t0 = time.perf_counter()
    results: list[dict] = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        list(pool.map(warm, range(args.workers)))
        for r in pool.map(run_one, jobs):
            results.append(r)
            print(f"  {r['cell']:<26} {r['learner']:<13} seed {r['seed']:>3}: "
                  f"{_gap(r['mean'], base[r['cell']][0])}  {r['train_seconds']:.1f} s",
                  file=sys.stderr, flush=True)  # fmt: skip
    print(f"# {len(jobs)} runs in {time.perf_counter() - t0:.0f} s on {args.workers} workers\n")
    if args.json:
        Path(args.json).write_text(json.dumps({"base": base, "results": results}, indent=1))
    table(cells, learners, base, results)


def table(cells: list[Cell], learners: list[str], base: dict, results: list[dict]) -> None:
    """The suite's table, then per learner: the cells within 0.1 % on every seed, whether
    it beat greedy on every seed of every cell where greedy is 0.5 % or more off, and its
    longest training run."""
    header = "| cell | states | optimum | greedy | " + " | ".join(
        f"{ln}: worst / median gap, median / max train s" for ln in learners
    )
    print(header + " |")
    print("|" + "---|" * (4 + len(learners)))
    summary = {ln: {"within": 0, "beats": True, "max_s": 0.0} for ln in learners}
    for cell in cells:
        optimum, greedy, states = base[cell.name]
        unit = "s" if cell.objective == "time" else "cycles"
        row = [cell.name, f"{states:,}", f"{optimum:.4f} {unit}", _gap(greedy, optimum)]
        for ln in learners:
            rs = [r for r in results if r["cell"] == cell.name and r["learner"] == ln]
            gaps = [math.inf if r["mean"] is None else r["mean"] / optimum - 1 for r in rs]
            worst = max(gaps)
            med = statistics.median(gaps)
            secs = [r["train_seconds"] for r in rs]
            row.append(
                f"{_pct(worst)} / {_pct(med)}, {statistics.median(secs):.1f} / {max(secs):.1f}"
            )
            summary[ln]["within"] += worst <= 0.001
            if greedy / optimum - 1 >= 0.005:
                summary[ln]["beats"] &= all(optimum * (1 + g) < greedy for g in gaps)
            summary[ln]["max_s"] = max(summary[ln]["max_s"], max(secs))
        print("| " + " | ".join(row) + " |")
    print()
    for ln, sm in summary.items():
        print(f"# {ln}: within 0.1 % on every seed on {sm['within']} of {len(cells)} cells; "
              f"beats greedy on every seed where greedy is >= 0.5 % off: "
              f"{'yes' if sm['beats'] else 'no'}; longest training {sm['max_s']:.1f} s")  # fmt: skip


def _pct(g: float) -> str:
    return "F" if not math.isfinite(g) else f"{100 * g:.3f} %"


def _gap(mean: float | None, optimum: float) -> str:
    if mean is None or not math.isfinite(mean):
        return "F"
    return _pct(mean / optimum - 1)


if __name__ == "__main__":
    main()
