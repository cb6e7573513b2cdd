"""Benchmark: strategies on the module line, as ``sbc simulate`` runs them.

Run: ``python benchmarks/bench_line.py [--hours 8] [--seeds 10] [--line-episodes 20000]``.

For the default layout (indexed belt) and ``examples/line/layout_continuous.toml`` it
learns three control models with the real commands (``sbc learn --agents multi`` on the
paper's model, ``... --objective time`` on the time-aware model, ``... --on line`` on
the line itself), then runs ``sbc simulate`` of those and of the greedy rule, the
cycle-optimal and the time-optimal strategy on the module line for ``--hours``
simulated hours, and prints a table: modules per hour of seed 1 with its 95 % interval,
the mean over seeds 1..``--seeds``, and the exact long run of the time-aware model.
Everything printed is simulated time or exact; the learning commands' wall time is
not part of any figure.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
from pathlib import Path

from sbc.cli import main as sbc

ROOT = Path(__file__).resolve().parents[1]
LAYOUTS = {"default (indexed, 1 s)": None,
           "continuous, 1 s": str(ROOT / "examples" / "line" / "layout_continuous.toml")}  # fmt: skip
BUILTIN = ("greedy", "cycle-optimal", "time-optimal")


def _json(*argv: str) -> dict:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = sbc(["--json", *argv])
    if code != 0:
        raise SystemExit(f"sbc {' '.join(argv)}: exit {code}")
    return json.loads(out.getvalue())


def learn(folder: Path, layout: str | None, line_episodes: int) -> dict[str, str]:
    """The three learned control models of one layout: label -> file."""
    lay = ["--layout", layout] if layout else []
    files = {
        "learned: paper's model": folder / "paper.json",
        "learned: time-aware model": folder / "time.json",
        "learned: on the line": folder / "line.json",
    }
    _json("learn", "--tls", "3", "--agents", "multi", "--out", str(files["learned: paper's model"]))
    _json("learn", "--tls", "3", "--agents", "multi", "--objective", "time", *lay,
          "--out", str(files["learned: time-aware model"]))  # fmt: skip
    _json("learn", "--on", "line", "--tls", "3", "--agents", "multi", *lay,
          "--episodes", str(line_episodes), "--out", str(files["learned: on the line"]))  # fmt: skip
    return {k: str(v) for k, v in files.items()}


def simulate(files: dict[str, str], layout: str | None, hours: float, seed: int) -> dict:
    lay = ["--layout", layout] if layout else []
    strategies = [a for name in BUILTIN for a in ("--strategy", name)]
    return _json("simulate", *files.values(), *strategies, "--hours", str(hours),
                 "--seed", str(seed), "--plot", "none", *lay)  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=8.0)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--line-episodes", type=int, default=20_000)
    args = parser.parse_args()
    for title, layout in LAYOUTS.items():
        with tempfile.TemporaryDirectory() as tmp:
            files = learn(Path(tmp), layout, args.line_episodes)
            runs = [simulate(files, layout, args.hours, s) for s in range(1, args.seeds + 1)]
        keys = [Path(f).stem for f in files.values()] + list(BUILTIN)
        labels = list(files) + list(BUILTIN)
        print(f"\n{title}: sbc simulate, {args.hours:g} simulated hours (belt {runs[0]['belt']})")
        print(f"| strategy | modules/h, seed 1 (95 % CI) | mean of seeds 1-{args.seeds} "
              "| s/module, seed 1 | exact long run s/module (modules/h) |")  # fmt: skip
        print("|---|---|---|---|---|")
        for key, label in zip(keys, labels, strict=True):
            r = runs[0]
            mph = r[f"{key}.modules_per_hour"]
            ci = r[f"{key}.modules_per_hour_ci95"]
            mean = sum(x[f"{key}.modules_per_hour"] for x in runs) / len(runs)
            spm, spm_ci = r[f"{key}.seconds_per_module"], r[f"{key}.seconds_per_module_ci95"]
            model = r[f"{key}.model_seconds_per_module"]
            exact = "n/a" if model is None else f"{model:.3f} ({3600 / model:.3f})"
            print(f"| {label} | {mph:.3f} (± {ci:.2f}) | {mean:.3f} | {spm:.2f} ± {spm_ci:.2f} "
                  f"| {exact} |")  # fmt: skip


if __name__ == "__main__":
    main()
