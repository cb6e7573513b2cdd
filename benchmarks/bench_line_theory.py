"""The line against queueing theory: simulated figures and the M/G/1/K closed form.

Each configuration is a one-part product on one TL of an indexed belt fed by Poisson
arrivals (``line_models.validation``): an M/M/1/K queue with exponential robot times,
an M/D/1/K queue with table (deterministic) ones; K is the buffer plus the part in
service, plus the part a blocked upstream section holds (``on_full = "block"``). Every
simulated figure is the mean over independent replications with its 95 % confidence
interval; "ok" when the closed form lies inside it.

    python benchmarks/bench_line_theory.py                 # 10 replications of 4 h
    python benchmarks/bench_line_theory.py --hours 1 --replications 5
"""

from __future__ import annotations

import argparse
import time

from line_models.validation import CASES, simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=4.0)
    ap.add_argument("--replications", type=int, default=10)
    args = ap.parse_args()
    t0 = time.perf_counter()
    print(f"# {args.replications} replications of {args.hours:g} h each (seeds 1..)")
    print(
        "| configuration | λ /s | mean service s | K | figure | closed form | simulated "
        "(95 % CI) | |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for case in CASES:
        theory = case.theory()
        sim = simulate(case, args.hours, range(1, args.replications + 1))
        full = "blocked fraction" if case.on_full == "block" else "loss probability"
        rows = [
            ("throughput /s", theory.throughput_per_s, sim["throughput_per_s"]),
            (full, theory.full_probability, sim["full"]),
            ("mean buffer level", theory.mean_buffer_level(case.capacity), sim["buffer"]),
        ]
        for i, (name, value, got) in enumerate(rows):
            head = (
                f"| {case.name} | {case.rate_per_s:g} | {case.service_s:g} + 0.01 | "
                f"{theory.places} |"
                if i == 0
                else "| | | | |"
            )
            ok = "ok" if got.covers(value) else "OUTSIDE"
            print(f"{head} {name} | {value:.4f} | {got.mean:.4f} ± {got.ci95:.4f} | {ok} |",
                  flush=True)  # fmt: skip
    print(f"# {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
