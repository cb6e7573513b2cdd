"""Run a study grid on an executor and collect one JSON-able results document."""

from __future__ import annotations

import concurrent.futures as cf
import os
import platform
import time
from collections.abc import Callable
from datetime import datetime, timezone
from typing import Any

from learning.study.backends import executor_name, executor_workers
from learning.study.grid import StudyGrid, plan
from learning.study.schema import FORMAT
from learning.study.trial import CURVE_COLUMNS, SCREENS, run_task


def _machine() -> dict[str, Any]:
    import numba
    import numpy

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
    }


def run_study(
    grid: StudyGrid,
    executor: cf.Executor,
    progress: Callable[[dict[str, Any]], None] | None = None,
    on_total: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Run every task of ``grid`` on ``executor``.

    Solves run first (cheapest first); a cell's trials are submitted as soon as its
    optimum is known, so workers never idle while a big cell is being solved.

    Args:
        grid: The grid.
        executor: An open executor (:func:`learning.study.backends.make_backend`, or any
            :class:`concurrent.futures.Executor` that can run
            :func:`learning.study.trial.run_task`); the caller owns and closes it.
        progress: Called with each finished task's result.
        on_total: Called once with the number of tasks.

    Returns:
        The results document: grid, machine, the state counts of every cell, solves,
        trials and skipped records.
    """
    p = plan(grid)
    if on_total is not None:
        on_total(p.n_tasks)
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    tasks: dict[cf.Future, dict[str, Any]] = {}
    solves: list[dict[str, Any]] = []
    trials: list[dict[str, Any]] = []
    skipped = list(p.skipped)
    for task in p.solves:
        tasks[executor.submit(run_task, task)] = task
    pending = set(tasks)
    while pending:
        done, pending = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
        for fut in done:
            task = tasks.pop(fut)
            try:
                result = fut.result()
            except Exception as exc:  # a worker died (e.g. killed for memory), Ray lost it
                result = {"status": "error", "error": f"{type(exc).__name__}: {exc}"}
            # A crashed worker returns no identity: restore it from the task.
            ident = {k: v for k, v in task.items() if k not in ("checkpoints", "config")}
            result = {**ident, **result}
            if progress is not None:
                progress(result)
            if task["kind"] == "trial":
                trials.append(result)
                continue
            solves.append(result)
            key = (task["family"], task["n"], task["tls"])
            cell = p.trials.get(key, [])
            if result.get("status") != "ok":
                for t in cell:
                    why = f"exact solve failed: {result.get('error', 'unknown error')}"
                    skipped.append({**_cell(t), "learner": t["learner"], "reason": why})
                if progress is not None:
                    for t in cell:
                        progress({**t, "status": "skipped"})
                continue
            for t in cell:
                t = {**t, "optimum": result["optimum"]}
                fut = executor.submit(run_task, t)
                tasks[fut] = t
                pending.add(fut)
    key_order = ("family", "n", "tls", "learner", "seed")
    trials.sort(key=lambda r: tuple(r.get(k) for k in key_order))
    solves.sort(key=lambda r: tuple(r.get(k) for k in key_order[:3]))
    # Skipped records: one per (cell, learner), in grid order.
    skipped = _dedupe(skipped)
    skipped.sort(key=lambda r: tuple(r.get(k) for k in key_order[:4]))
    return {
        "format": FORMAT,
        "grid": grid.to_dict(),
        "machine": _machine(),
        "backend": executor_name(executor),
        "workers": executor_workers(executor),
        "started": started,
        "wall_seconds": time.perf_counter() - t0,
        "task_cpu_seconds": sum(r.get("task_cpu_seconds", 0.0) for r in solves + trials),
        "curve_columns": list(CURVE_COLUMNS),
        "screens": list(SCREENS),
        "cells": p.cells,
        "solves": solves,
        "trials": trials,
        "skipped": skipped,
    }


def _cell(task: dict[str, Any]) -> dict[str, Any]:
    keys = (
        "family",
        "n",
        "tls",
        "feasible",
        "env_states",
        "env_states_without_rules",
        "agent_states",
    )
    return {k: task[k] for k in keys}


def _dedupe(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    seen = set()
    out = []
    for r in records:
        key = (r["family"], r["n"], r["tls"], r["learner"])
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out
