"""One task of the study: an exact solve of a cell, or one learning trial.

:func:`run_task` is the only function a backend runs. It takes a plain dict and returns
a plain, strictly JSON-able dict; its outcome depends on nothing but the task (every
random draw derives from the task's seed) — except the measured seconds. It must stay
importable by worker processes (spawned processes, Ray workers), so it lives at module
level and imports nothing heavy at call time that a worker would not already have.
"""

from __future__ import annotations

import math
import time
from typing import Any, NamedTuple

import numpy as np

from learning import kernel as K
from learning.config import LearnerConfig
from learning.exact import ExactEvaluation, evaluate_actions
from learning.families import make_family
from learning.solver import solve
from learning.study.grid import LEARNERS, learner_config, quick_grid
from learning.trainer import Learner
from sbc.kernel.mdp import state_space

_warm = False


def warm_up() -> None:
    """Load the compiled kernels once per process, outside every measurement.

    The first call of a numba function in a process loads (or compiles) it; that would
    otherwise land in the first trial's learning seconds and dwarf its few milliseconds.
    """
    global _warm
    if _warm:
        return
    product = make_family("chain", 3)
    grid = quick_grid()
    for name in LEARNERS:
        # The study's own config types, so that numba reuses this very specialisation.
        cfg = LearnerConfig(**learner_config(grid, name, 0, 50))
        learner = Learner.create(product, 2, cfg)
        learner.train()
        if not name.startswith("sbc-"):
            learner.tables.grow()  # the first growth of a table runs a kernel of its own
        learner.train(episodes=60)
        learner.evaluate()
        learner.evaluate_exact(detail=False)
    solve(product, 2)
    _warm = True


def run_task(task: dict[str, Any]) -> dict[str, Any]:
    """Run a ``"solve"`` or ``"trial"`` task (see :mod:`learning.study.grid`).

    Errors inside the task are returned as ``{"status": "error", ...}`` records rather
    than raised, so that one failing cell does not lose the rest of a long study.
    """
    warm_up()
    t0 = time.perf_counter()
    c0 = time.process_time()
    try:
        if task["kind"] == "solve":
            out = _solve(task)
        elif task["kind"] == "trial":
            out = _trial(task)
        else:
            raise ValueError(f"unknown task kind {task['kind']!r}")
    except Exception as exc:  # noqa: BLE001 - recorded, reported, never swallowed silently
        out = {**_identity(task), "status": "error", "error": f"{type(exc).__name__}: {exc}"}
    out["wall_seconds"] = time.perf_counter() - t0
    # The task's CPU seconds (training and evaluation): unlike wall seconds, nearly
    # insensitive to other processes sharing the cores.
    out["task_cpu_seconds"] = time.process_time() - c0
    return out


def _identity(task: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in task.items() if k not in ("checkpoints", "config")}


def _solve(task: dict[str, Any]) -> dict[str, Any]:
    product = make_family(task["family"], task["n"])
    t0 = time.perf_counter()
    sol = solve(product, task["tls"])
    seconds = time.perf_counter() - t0
    return {
        **_identity(task),
        "status": "ok",
        "optimum": sol.optimal_mean_cycles,
        "solve_seconds": seconds,
    }


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def meets(ev: ExactEvaluation, optimum: float, tolerance: float) -> bool:
    """The convergence criterion: the strategy always succeeds (exactly) and its exact
    mean cycles are within ``tolerance`` of the optimum."""
    gap = ev.gap(optimum)
    return gap is not None and gap <= tolerance


#: Columns of a trial's ``curve`` (one row per checkpoint evaluated). ``sampled`` is the
#: number of sampled episodes behind ``success`` and ``mean_cycles`` (a pre-screen that
#: found a failure), 0 when they are exact.
class CurvePoint(NamedTuple):
    """One checkpoint of a trial (a row of its ``curve``; JSON writes it as a list)."""

    episodes: int
    steps: int
    seconds: float
    success: float
    mean_cycles: float | None
    cpu_seconds: float
    sampled: int


CURVE_COLUMNS = CurvePoint._fields

#: Episodes of the sampled pre-screens of an evaluation (see :func:`_evaluate`).
SCREENS = (1, 50, 400)


class _LastExact:
    """The strategy (action per dense state) last evaluated exactly, and its result."""

    def __init__(self) -> None:
        self.actions: np.ndarray | None = None
        self.evaluation: ExactEvaluation | None = None


def _evaluate(
    learner: Learner, last: _LastExact
) -> tuple[float, float, int, ExactEvaluation | None]:
    """``(success, mean cycles, sampled episodes, exact evaluation or None)`` of the
    learner's strategy.

    The criterion is judged exactly. Sampled pre-screens come first: one failing sampled
    episode proves that the strategy can fail, so the criterion cannot hold and the
    (costlier) exact evaluation is skipped; the figures then describe the screen (its
    episode count is returned). The screens share one seeded stream, so each is a prefix
    of the next: a strategy passes them all exactly when it passes the last, and the
    small first screen only makes the common case cheap — an early strategy fails its
    very first episode, often by waiting until the cycle cap, and 50 such episodes cost
    50 times as much. Criterion decisions are those of the last screen alone.

    The exact evaluation is a function of the strategy alone: when the greedy strategy
    is the one evaluated last (``last``; training between checkpoints often changes no
    greedy action), its result is reused rather than recomputed.
    """
    for k in SCREENS:
        screen = learner.evaluate(episodes=k)
        if screen.success < 1.0:
            return screen.success, screen.mean_cycles, k, None
    # What Learner.evaluate_exact does, with the dense strategy kept for the comparison.
    actions = learner.dense_actions()
    if (
        last.evaluation is not None
        and last.actions is not None
        and np.array_equal(actions, last.actions)
    ):
        ev = last.evaluation
    else:
        space = state_space(learner.product, learner.tls)
        ev = evaluate_actions(space, actions, learner.config.max_cycles, detail=False)
        last.actions, last.evaluation = actions, ev
    return ev.success_probability, ev.mean_cycles, 0, ev


def _trial(task: dict[str, Any]) -> dict[str, Any]:
    product = make_family(task["family"], task["n"])
    config = LearnerConfig(**task["config"])
    optimum = float(task["optimum"])
    tol = float(task["tolerance"])
    learner = Learner.create(product, task["tls"], config)
    curve: list[CurvePoint] = []
    hit: CurvePoint | None = None
    hit_rows: list[int] = []
    last = _LastExact()
    cpu = 0.0
    for target in task["checkpoints"]:
        # The study's own geometric checkpoints rather than the trainer's evenly spaced
        # curve: relative resolution stays constant from 100 to millions of episodes,
        # and evaluations (not counted as learning time) stay few.
        c0 = time.process_time()
        learner.train(episodes=target)
        # CPU seconds beside the learner's wall seconds: insensitive to other processes
        # sharing the cores, which the wall clock is not.
        cpu += time.process_time() - c0
        success, mean_cycles, sampled, ev = _evaluate(learner, last)
        mean = _finite(mean_cycles)
        # Rounded to what is meaningful (µs, 1e-4 cycles): keeps results.json small.
        point = CurvePoint(
            episodes=learner.episode,
            steps=int(learner.stats[K.ST_STEPS]),
            seconds=round(learner.train_seconds, 6),
            success=round(success, 6),
            mean_cycles=None if mean is None else round(mean, 4),
            cpu_seconds=round(cpu, 6),
            sampled=sampled,
        )
        curve.append(point)
        if ev is not None and meets(ev, optimum, tol):
            hit = point
            hit_rows = learner.explored_states
            break
    end = curve[-1]
    return {
        **_identity(task),
        "status": "ok",
        "reached": hit is not None,
        # To criterion: None when the budget ran out first (never a made-up number).
        "episodes": hit.episodes if hit else None,
        "steps": hit.steps if hit else None,
        "seconds": hit.seconds if hit else None,
        "cpu_seconds": hit.cpu_seconds if hit else None,
        "final_episodes": end.episodes,
        "final_steps": end.steps,
        "final_seconds": end.seconds,
        "final_cpu_seconds": end.cpu_seconds,
        "final_success": end.success,
        "final_mean_cycles": end.mean_cycles,
        "final_gap": (end.mean_cycles / optimum - 1.0) if end.mean_cycles is not None else None,
        # Q-table rows explored when the criterion was met (or at the end): the paper's
        # measure of the state space a learner has to analyse.
        "explored_states": hit_rows if hit is not None else learner.explored_states,
        "curve": [list(p) for p in curve],  # rows of CURVE_COLUMNS
    }
