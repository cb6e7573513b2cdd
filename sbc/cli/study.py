"""``sbc study complexity``: state counts and learning time against n, c and the learner."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from sbc.cli._common import Stages, in_range
from sbc.kernel.atomic import make_folder
from sbc.kernel.errors import ConfigError
from sbc.kernel.product import MAX_TLS

HELP = (
    "complexity study: states explored and time to learn against parts n and TLs c (tables, plots)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("study", choices=["complexity"], help="the study to run")
    p.add_argument("--quick", action="store_true", help="small grid: a few minutes on two cores")
    p.add_argument(
        "--out", default="complexity-study", metavar="DIR", help="output folder (created)"
    )
    p.add_argument("--workers", type=int, metavar="K", help="parallel workers (default: CPUs)")
    p.add_argument(
        "--backend",
        choices=["local", "ray", "serial"],
        default="local",
        help="local processes (default), a Ray cluster, or this process",
    )
    p.add_argument(
        "--address", metavar="ADDR", help="Ray cluster address (default: a private local Ray)"
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=None,
        metavar="S",
        help="seconds to reach a Ray --address before giving up (default 5)",
    )
    p.add_argument("--seeds", type=int, metavar="S", help="seeds 1..S (default: 5 quick, 10 full)")
    p.add_argument(
        "--families",
        metavar="A,B",
        help="product families to run (default: the grid's; known: module, chain, loose)",
    )
    p.add_argument(
        "--learners",
        metavar="A,B",
        help="learners to run (default: the grid's; known: single, multi, multi-shared, "
        "sbc-single, sbc-multi)",
    )
    p.add_argument("--belt-sizes", metavar="C,D", help="TL counts c to run (default: 1..5)")
    p.add_argument("--max-parts", type=int, metavar="N", help="only products of at most N parts")
    p.add_argument("--epsilon", type=float, help="constant exploration rate (default 0.02)")
    p.add_argument(
        "--replot",
        metavar="RESULTS",
        help="no new runs: rebuild table and plots in --out from a results.json",
    )


def _known_names(flag: str, kind: str, text: str, known: Any) -> tuple[str, ...]:
    """The comma-separated names of ``text``, each one of ``known`` (else a one-line error)."""
    names = tuple(x.strip() for x in text.split(",") if x.strip())
    for name in names:
        if name not in known:
            raise ConfigError(f"{flag}: unknown {kind} {name!r} (known: {', '.join(known)})")
    return names


def _grid(args: argparse.Namespace):  # noqa: ANN202
    from learning.study.grid import full_grid, quick_grid

    grid = quick_grid() if args.quick else full_grid()
    if args.seeds is not None:
        grid = grid.with_seeds(args.seeds)
    changes: dict[str, Any] = {}
    if args.families:
        from learning.families import FAMILIES

        names = _known_names("--families", "family", args.families, FAMILIES)
        full = full_grid().parts
        changes["parts"] = {name: grid.parts.get(name, full[name]) for name in names}
    if args.learners:
        from learning.study.grid import LEARNERS

        changes["learners"] = _known_names("--learners", "learner", args.learners, LEARNERS)
    if args.belt_sizes:
        words = args.belt_sizes.split(",")
        if not all(w.strip().isdigit() and 1 <= int(w) <= MAX_TLS for w in words):
            raise ConfigError(
                f"--belt-sizes: expected comma-separated integers 1..{MAX_TLS}, "
                f"got {args.belt_sizes!r}"
            )
        changes["tls"] = tuple(int(w) for w in words)
    if args.max_parts is not None:
        in_range("--max-parts", args.max_parts, "study --max-parts")
        parts = changes.get("parts", grid.parts)
        kept = {f: tuple(n for n in ns if n <= args.max_parts) for f, ns in parts.items()}
        if not any(kept.values()):
            raise ConfigError(
                f"--max-parts {args.max_parts}: no product of the grid is that small "
                f"(smallest: {min(min(ns) for ns in parts.values())} parts)"
            )
        changes["parts"] = {f: ns for f, ns in kept.items() if ns}
    if args.epsilon is not None:
        changes["epsilon"] = args.epsilon
    return dataclasses.replace(grid, **changes) if changes else grid


def _load_results(path: str) -> dict[str, Any]:
    """A results file, checked field by field (see :mod:`learning.study.schema`)."""
    from learning.study.schema import check_results
    from sbc.kernel.textfile import parse_json, read_text

    text = read_text(path, ConfigError, "--replot results", max_bytes=256 * 1024 * 1024)
    return check_results(parse_json(text, f"--replot: {path}", ConfigError), f"--replot: {path}")


def execute(args: argparse.Namespace) -> dict[str, Any]:
    from tqdm import tqdm

    from learning.study import make_backend, run_study, write_report

    for flag in ("seeds", "workers"):
        if getattr(args, flag) is not None:
            in_range(f"--{flag}", getattr(args, flag), f"study --{flag}")
    if args.address is not None and args.backend != "ray":
        raise ConfigError("--address: only valid with --backend ray")
    if args.connect_timeout is not None and args.address is None:
        raise ConfigError("--connect-timeout: only valid with --backend ray --address")
    if args.replot:
        results = _load_results(args.replot)
        return _summary(results, write_report(results, make_folder("--out", args.out)))
    grid = _grid(args)
    out = make_folder("--out", args.out)
    bar = tqdm(desc=f"study {grid.name}", unit="task", disable=None, leave=False)

    def progress(result: dict[str, Any]) -> None:
        bar.update(1)
        bar.set_postfix_str(
            f"{result['kind']} {result['family']} n={result['n']} c={result['tls']}", refresh=False
        )

    def on_total(total: int) -> None:
        bar.total = total
        bar.refresh()
        Stages(f"study {grid.name}", 1)(f"running {total:,} tasks (trials and solves)")

    try:
        timeout = {} if args.connect_timeout is None else {"connect_timeout": args.connect_timeout}
        with make_backend(args.backend, args.workers, args.address, **timeout) as backend:
            results = run_study(grid, backend, progress=progress, on_total=on_total)
    finally:
        bar.close()
    return _summary(results, write_report(results, out))


def _summary(results: dict[str, Any], files: dict[str, str]) -> dict[str, Any]:
    """The command's printed results: counts, the paper's headline figures, files."""
    from learning.study.analysis import aggregate, fits, optimum_fits, paper_comparison

    rows = aggregate(results)
    ours = paper_comparison(rows, fits(rows))
    trials = results["trials"]
    reached = sum(1 for t in trials if t.get("reached"))
    errors = sum(1 for t in trials + results["solves"] if t.get("status") != "ok")
    summary: dict[str, Any] = {
        "grid": results["grid"]["name"],
        "backend": results["backend"],
        "workers": results["workers"],
        "trials": len(trials),
        "reached": reached,
        "not_reached": len(trials) - reached - errors,
        "errors": errors,
        "skipped": len(results["skipped"]),
        # The study's own time (a replot's file keeps its run's); wall_seconds, added by
        # the command line, is this command's.
        "study_wall_seconds": results["wall_seconds"],
    }
    if "task_cpu_seconds" in results:  # absent from results of older versions
        summary["task_cpu_seconds"] = results["task_cpu_seconds"]
    for key in (
        "states_c1",
        "states_c3",
        "agent_states",
        "explored_single_c1",
        "explored_single_c3",
        "explored_multi_c3_largest",
        "explored_multi_c3_sum",
        "explored_shared_c3",
        "ratio_single_c3_over_c1_cpu_seconds",
        "ratio_single_c3_over_c1_steps",
        "ratio_single_c3_over_multi_c3_cpu_seconds",
        "ratio_single_c3_over_multi_c3_steps",
        "ratio_multi_c3_over_single_c1_cpu_seconds",
        "ratio_multi_c3_over_single_c1_steps",
        "ratio_single_c3_over_c1_explored_max",
        "ratio_single_c3_over_multi_c3_explored_max",
        "ratio_multi_c3_over_single_c1_explored_max",
    ):
        if ours.get(key) is not None:
            summary[key] = ours[key]
    # Growth exponents in n (module family): explored rows beside their table size's,
    # time, and the steps split into episode length and the learner's cost.
    prefixes = ("explored_exponent_", "time_exponent_", "optimal_episodes_exponent_")
    for key, value in ours.items():
        if value is None:
            continue
        if key.startswith(prefixes) or key.startswith("explored_theory_exponent_single"):
            summary[key] = value
    for o in optimum_fits(results["solves"]):
        if o["family"] == "module":
            summary[f"episode_length_exponent_c{o['tls']}"] = o["exponent"]
    summary.update(files)
    return summary
