"""Whole-command time of the README's commands, warm and cold, each as its own process.

What a user waits for is the whole command (start-up, imports, loading or compiling the
kernels, the work, the files), not the kernel's seconds. Each command runs in a fresh
process: *warm* is the median of ``--repeat`` runs with numba's cache filled, *cold* one
run with an empty cache (``NUMBA_CACHE_DIR`` pointed at a new folder, the first run
after installing), with the time its first stderr line appeared (``line s``: what a
first-time user sees before the compilation). ``python -c "import numba, numpy"`` is the reference a command can
hardly beat.

    python benchmarks/bench_cli.py [--repeat 3] [--no-cold] [--only learn,states]
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SBC = [sys.executable, "-m", "sbc.cli"]


def commands(work: Path) -> list[tuple[str, list[str]]]:
    cm = str(work / "cm3m.json")
    return [
        ("python -c 'import numba, numpy'", [sys.executable, "-c", "import numba, numpy"]),
        ("sbc states --tls 1", [*SBC, "states", "--tls", "1"]),
        ("sbc states --tls 3", [*SBC, "states", "--tls", "3"]),
        ("sbc solve --tls 3", [*SBC, "solve", "--tls", "3"]),
        (
            "sbc learn --tls 1 --agents single",
            [*SBC, "learn", "--tls", "1", "--out", str(work / "s1.json")],
        ),  # fmt: skip
        (
            "sbc learn --tls 3 --agents single",
            [*SBC, "learn", "--tls", "3", "--out", str(work / "s3.json")],
        ),  # fmt: skip
        (
            "sbc learn --tls 3 --agents multi",
            [*SBC, "learn", "--tls", "3", "--agents", "multi", "--out", cm],
        ),  # fmt: skip
        (
            "sbc learn --tls 3 --agents multi --shared-q",
            [
                *SBC,
                "learn",
                "--tls",
                "3",
                "--agents",
                "multi",
                "--shared-q",
                "--out",
                str(work / "sh.json"),
            ],
        ),  # fmt: skip
        ("sbc evaluate cm3m.json", [*SBC, "evaluate", cm]),
        ("sbc evaluate cm3m.json --sampled", [*SBC, "evaluate", cm, "--sampled"]),
        (
            "sbc run cm3m.json --interface kinematic",
            [*SBC, "run", cm, "--interface", "kinematic", "--seed", "4"],
        ),  # fmt: skip
        (
            "sbc run cm3m.json --interface pybullet",
            [*SBC, "run", cm, "--interface", "pybullet", "--seed", "4"],
        ),  # fmt: skip
        ("sbc demo", [*SBC, "demo", "--out", str(work / "demo")]),
    ]


def timed(argv: list[str], env: dict[str, str]) -> tuple[float, str, float]:
    """Wall time, first stderr line and when it appeared [s] (nan: none)."""
    with tempfile.TemporaryFile("w+") as stdout:
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, env=env, stdout=stdout, stderr=subprocess.PIPE, text=True)
        assert proc.stderr is not None
        first_line = proc.stderr.readline()
        first_s = time.perf_counter() - t0 if first_line else float("nan")
        rest = proc.stderr.read()
        code = proc.wait()
        wall = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({code}): {(first_line + rest).strip()}")
    return wall, first_line.strip(), first_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-cold", action="store_true", help="warm runs only")
    ap.add_argument("--only", help="comma-separated substrings of the commands to run")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="sbc-bench-cli-"))
    env = dict(os.environ, MPLBACKEND="Agg")
    todo = commands(work)
    if args.only:
        keys = [k.strip() for k in args.only.split(",")]
        todo = [c for c in todo if any(k in c[0] for k in keys) or c[0].startswith("python")]
    # warm everything once (and make cm3m.json, which later commands read)
    for _name, argv in todo:
        if "cm3m.json" in " ".join(argv[3:]) and not (work / "cm3m.json").exists():
            timed([*SBC, "learn", "--tls", "3", "--agents", "multi", "--out",
                   str(work / "cm3m.json")], env)  # fmt: skip
        timed(argv, env)
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python "
          f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    print(f"{'command':<46}{'warm s':>8}{'cold s':>8}{'line s':>8}  first stderr line (cold)")
    for name, argv in todo:
        warm = statistics.median(timed(argv, env)[0] for _ in range(args.repeat))
        cold, line, first_s = (float("nan"), "", float("nan"))
        if not args.no_cold:
            cache = tempfile.mkdtemp(prefix="sbc-numba-cold-")
            try:
                cold, line, first_s = timed(argv, dict(env, NUMBA_CACHE_DIR=cache))
            finally:
                shutil.rmtree(cache, ignore_errors=True)
        print(f"{name:<46}{warm:>8.2f}{cold:>8.2f}{first_s:>8.2f}  {line[:60]}", flush=True)
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
