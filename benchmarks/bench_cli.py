"""Whole-command time of the README's commands, warm and cold, each as its own process.

What a user waits for is the whole command (start-up, imports, loading or compiling the
kernels, the work, the files), not the kernel's seconds. Each command runs in a fresh
process: *warm* is the median of ``--repeat`` runs with numba's cache filled, *cold* one
run with an empty cache (``NUMBA_CACHE_DIR`` pointed at a new folder, the first run
after installing), with the time its first stderr line appeared (``line s``: what a
first-time user sees before the compilation). ``python -c "import numba, numpy"`` is the reference a command can
hardly beat.

    python benchmarks/bench_cli.py [--repeat 5] [--no-cold] [--only learn,states]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

SBC = [sys.executable, "-m", "sbc.cli"]
#: The reference a command can hardly beat.
FLOOR = "python -c 'import numba, numpy'"
#: numba's own cost of a first call in a fresh process: one cached function.
NUMBA_FIRST_USE = "python one_njit.py (one cached numba function)"


def _one_njit(work: Path) -> Path:
    """A script that calls one cached numba function once."""
    path = work / "one_njit.py"
    path.write_text(
        "import numpy as np\nfrom numba import njit\n\n\n@njit(cache=True)\n"
        "def total(a):\n    s = 0.0\n    for x in a:\n        s += x\n    return s\n\n\n"
        "print(total(np.ones(3)))\n"
    )
    return path


def commands(work: Path) -> list[tuple[str, list[str]]]:
    cm = str(work / "cm3m.json")
    return [
        (FLOOR, [sys.executable, "-c", "import numba, numpy"]),
        (NUMBA_FIRST_USE, [sys.executable, str(_one_njit(work))]),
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
            "sbc learn --tls 3 --agents multi --steps 100000",
            [
                *SBC,
                "learn",
                "--tls",
                "3",
                "--agents",
                "multi",
                "--steps",
                "100000",
                "--out",
                str(work / "tiny.json"),
            ],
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


class Timing(NamedTuple):
    """One command's run: its wall time, first stderr line and when that appeared [s]
    (nan: none)."""

    wall_s: float
    first_line: str
    first_s: float


def timed(argv: list[str], env: dict[str, str]) -> Timing:
    """Run ``argv`` once in a fresh process and time it."""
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
    return Timing(wall, first_line.strip(), first_s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-cold", action="store_true", help="warm runs only")
    ap.add_argument("--only", help="comma-separated substrings of the commands to run")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="sbc-bench-cli-"))
    # Python's default: modules cache their bytecode. Some environments (this project's
    # development machine among them) set PYTHONDONTWRITEBYTECODE, which recompiles the
    # source of every module not installed as bytecode (SBC's, in an editable install) at
    # each start, ~0.1 s a command that a user's Python does not pay.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["MPLBACKEND"] = "Agg"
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
          f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f}; bytecode "
          f"cached (PYTHONDONTWRITEBYTECODE unset), warm = median of {args.repeat}")  # fmt: skip
    print(f"{'command':<46}{'warm s':>8}{'cold s':>8}{'line s':>8}  first stderr line (cold)")
    rows: dict[str, tuple[Timing, Timing | None]] = {}
    for name, argv in todo:
        runs = sorted((timed(argv, env) for _ in range(args.repeat)), key=lambda t: t.wall_s)
        warm = runs[len(runs) // 2]
        cold = None
        if not args.no_cold:
            cache = tempfile.mkdtemp(prefix="sbc-numba-cold-")
            try:
                cold = timed(argv, dict(env, NUMBA_CACHE_DIR=cache))
            finally:
                shutil.rmtree(cache, ignore_errors=True)
        rows[name] = (warm, cold)
        c_wall, c_first, c_line = (
            (cold.wall_s, cold.first_s, cold.first_line) if cold else (math.nan,) * 2 + ("",)
        )
        print(
            f"{name:<46}{warm.wall_s:>8.2f}{c_wall:>8.2f}{c_first:>8.2f}  {c_line[:60]}", flush=True
        )
    ratios(rows)
    shutil.rmtree(work, ignore_errors=True)


def ratios(rows: dict[str, tuple[Timing, Timing | None]]) -> None:
    """Each learning command's time over the import floor, warm and cold. The row with a
    100,000-step budget (10 ms of training) is the per-process cost of ``sbc learn`` (start-up, imports, loading
    or compiling the kernels, the exact optimum and evaluation, the files) without the
    training, which is the learner's budget in steps (README "Learning")."""
    floor = rows.get(FLOOR)
    if floor is None:
        return
    base = floor[0].wall_s
    print(f"\nratios to the import floor ({base:.2f} s warm):")
    print(f"{'command':<46}{'warm':>7}{'cold':>7}")
    for name, (warm, cold) in rows.items():
        if " learn " in name or name == NUMBA_FIRST_USE:
            cold_x = cold.wall_s / base if cold else math.nan
            print(f"{name:<46}{warm.wall_s / base:>6.1f}x{cold_x:>6.1f}x")


if __name__ == "__main__":
    main()
