"""Benchmark: one truth from model to robot on the continuous belt.

Run: ``python benchmarks/bench_continuous.py CM.json [--seeds 5] [--layout FILE]``
with a time-objective control model of the layout, e.g. ``sbc learn --objective time
--layout examples/line/layout_continuous.toml --tls 3 --out CM.json``.

For seeds 0..N-1 it runs the control model on the PyBullet backend (the belt moving its
parts, every Pick&Place an interception) and prints the simulated seconds per module
(one module per run: its ``sim_seconds``), their mean with a 95 % confidence interval
(Student t), the collisions and the worst mount error; against the time-aware model's
exact expectation of the same strategy from the episode start (``learning.time_exact``,
the figure ``sbc learn`` prints as ``mean_seconds``) and ``sbc simulate``'s seconds per
module for the same model and layout (a line of modules in a row). The kinematic
backend's seconds for the same seeds are printed too: it runs the same plans without
physics, so it must give the same seconds as PyBullet seed by seed.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

from learning.time_exact import evaluate_timed
from process_models.timing import cell_timing
from sbc.api.cell import as_model
from sbc.api.running import run
from sbc.kernel.mdp import dense_actions, state_space

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "examples" / "line" / "layout_continuous.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cm", help="a time-objective control model of the layout")
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 (default 5)")
    ap.add_argument("--layout", default=str(LAYOUT))
    ap.add_argument("--hours", type=float, default=8.0, help="sbc simulate's hours (8)")
    args = ap.parse_args()
    cm, _ = as_model(args.cm)
    from process_models import ProcessModel

    pm = ProcessModel.create(cm.product, cm.tls, layout_path=args.layout)
    timing = cell_timing(pm)
    space = state_space(cm.product, cm.tls)
    # The model's own table, as `sbc learn` and `sbc simulate` evaluate it (a table made
    # by asking ``action_for`` in every non-target state leaves the target states at
    # action 0, "None", instead of "no action": the exact evaluation then came out at
    # 79.86 s instead of 78.10 s for the example's learned model).
    actions = dense_actions(space, cm.strategy)
    exact = evaluate_timed(space, actions, timing).mean_seconds
    print(f"layout {args.layout}; belt {timing.belt.mode}, {timing.belt.cycle_s:g} s per cycle")
    print(
        "| seed | PyBullet s | kinematic s | deviations | collisions | max mount error mm / deg | wall s |"
    )
    print("|---|---|---|---|---|---|---|")
    secs = []
    for seed in range(args.seeds):
        t0 = time.perf_counter()
        r = run(cm, interface="pybullet", layout=args.layout, seed=seed)
        wall = time.perf_counter() - t0
        k = run(cm, interface="kinematic", layout=args.layout, seed=seed)
        f = r.figures
        if not r.result.assembled:
            print(f"| {seed} | not assembled | | | | | |")
            continue
        secs.append(r.result.sim_seconds)
        print(f"| {seed} | {r.result.sim_seconds:.3f} | {k.result.sim_seconds:.3f} | "
              f"{len(r.result.deviations)} | {f.get('collisions')} | {f.get('max_mount_error_mm')} / "
              f"{f.get('max_mount_error_deg')} | {wall:.1f} |")  # fmt: skip
    a = np.asarray(secs, dtype=float)
    half = (
        stats.t.ppf(0.975, len(a) - 1) * a.std(ddof=1) / np.sqrt(len(a)) if len(a) > 1 else np.inf
    )
    print()
    print(f"PyBullet: {a.mean():.2f} s per module, 95 % CI {a.mean() - half:.2f}..{a.mean() + half:.2f} "
          f"({len(a)} of {args.seeds} seeds assembled)")  # fmt: skip
    print(f"time-aware model, exact expectation of this strategy: {exact:.2f} s per module "
          f"({'inside' if abs(exact - a.mean()) <= half else 'OUTSIDE'} the CI)")  # fmt: skip
    out = subprocess.run(
        [sys.executable, "-m", "sbc.cli", "simulate", args.cm, "--layout", args.layout,
         "--hours", str(args.hours), "--plot", "none"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    figures = dict(ln.split(": ", 1) for ln in out.stdout.splitlines() if ": " in ln)
    if "seconds_per_module" not in figures:
        print(f"sbc simulate failed: {out.stderr.strip()}")
        return
    sim, sim_half = float(figures["seconds_per_module"]), float(figures["seconds_per_module_ci95"])
    # A line runs modules in a row: it is judged against the model's long run of the
    # line (the same strategy from where the last module left the belt).
    try:
        model = float(figures.get("model_seconds_per_module", ""))
    except ValueError:
        model = exact
    print(f"sbc simulate --hours {args.hours:g}: {sim:.2f} s per module, 95 % CI "
          f"{sim - sim_half:.2f}..{sim + sim_half:.2f} ({figures.get('modules')} modules; the "
          f"model's long run of the line: {model:.2f} s, "
          f"{'inside' if abs(model - sim) <= sim_half else 'OUTSIDE'} the CI)")  # fmt: skip


if __name__ == "__main__":
    main()
