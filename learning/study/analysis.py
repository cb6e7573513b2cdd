"""The study's numbers: per-cell medians, growth exponents and the paper comparison.

Pure functions of a results document (:func:`learning.study.runner.run_study`); the
Markdown table and the plots (:mod:`learning.study.report`) only format what is
computed here.

Measures per trial, all taken at the first checkpoint that met the criterion:

- ``seconds``, ``cpu_seconds``, ``steps``, ``episodes``: the learner's cost. Its time is
  :data:`TIME`, the CPU seconds of training: the wall seconds of a trial of a few
  milliseconds change several-fold with the other processes sharing the cores, its CPU
  seconds far less (both are kept);
- ``optimal_episodes``: steps divided by the exact optimum (the mean cycles of one
  optimal episode). Steps to criterion = episode length x this, so the growth of
  ``steps`` in n splits exactly into the episode getting longer (the optimum's
  exponent) and the learner needing more of them (this one's exponent);
- ``explored_max`` and ``explored_sum``: Q-table rows (states) the learner had explored
  — the paper's measure of the state space a learner has to analyse. ``explored_max``
  is the largest single table (one agent: its only table; c agents: the largest of the
  c agent tables; shared Q: the one table), ``explored_sum`` the rows of all tables
  together (differs from ``explored_max`` only for c agents with separate tables).
  Their theoretical sizes are :func:`learning.study.grid.table_states` (one agent
  ``F (n+1)^c``, one of c agents ``F (n+1)`` whatever c) and
  :func:`learning.study.grid.learner_states` (c agents: ``c F (n+1)``). A learner
  never enters a row for the complete assembly (the episode ends there), so at most
  ``(F - 1)/F`` of a table is ever explored.

Medians are *censored*: a seed that never met the criterion within its budget counts as
+inf, so a median exists only when more than half the seeds got there; spreads (min and
max) are over the seeds that got there, and every row says how many did.

Growth exponents are least-squares slopes of log(median) against log(n) (or log(c)),
:func:`numpy.polyfit`, with R² from the residuals. Next to every fitted exponent of
explored rows stands the exponent of the theoretical table size fitted the same way
over the same points, so that the two compare like with like (F itself depends on n).
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np

from learning.study.grid import PAPER_N, learner_states, table_states
from sbc.kernel.errors import ConfigError

#: The paper's figures (Sections 3 and 4; MATLAB on a standard PC).
PAPER = {
    "states_c1": 144,
    "states_c3": 11644,
    "states_without_rules_c1": 2296,
    "agent_states": 144,
    "hours_single_c1": 1.0,
    "hours_single_c3": 10.0,
    "hours_multi_c3": 1.0,
}

#: The learner's time to criterion: CPU seconds of training (see the module doc).
TIME = "cpu_seconds"
#: Every measure aggregated per cell (censored median, min, max over seeds).
MEASURES = (
    "seconds",
    "cpu_seconds",
    "steps",
    "episodes",
    "optimal_episodes",
    "explored_max",
    "explored_sum",
)
#: The measures fitted against n.
FIT_MEASURES = (TIME, "steps", "episodes", "optimal_episodes", "explored_max", "explored_sum")
#: The measures fitted against c at fixed n.
C_MEASURES = (TIME, "steps", "explored_max", "explored_sum")
#: Theoretical size behind each explored measure (row key of :func:`aggregate`).
THEORY = {"explored_max": "table_states", "explored_sum": "learner_states"}

LEARNER_LABEL = {
    "single": "one agent",
    "multi": "c agents",
    "multi-shared": "c agents, shared Q",
    "sbc-single": "one agent (SBC default)",
    "sbc-multi": "c agents (SBC default)",
}


# -- fits -------------------------------------------------------------------------------
def loglog_fit(xs: list[float], ys: list[float]) -> tuple[float, float, float]:
    """Least squares of ``log y = a + b log x`` (:func:`numpy.polyfit`).

    Returns:
        ``(slope b, intercept a, R²)``; R² = 1 - SS_res / SS_tot of the residuals in log
        space (1 when every y is the same: a constant is fitted exactly).

    Raises:
        ConfigError: for lists of different lengths, a value that is not positive and
            finite, or fewer than two distinct x.
    """
    if len(xs) != len(ys):
        raise ConfigError(f"loglog_fit: {len(xs)} x values but {len(ys)} y values")
    for v in (*xs, *ys):
        try:
            f = float(v)
        except (TypeError, ValueError):
            f = math.nan
        if not (math.isfinite(f) and f > 0):
            raise ConfigError(f"loglog_fit: values must be positive and finite, got {v!r}")
    lx = np.log(np.asarray(xs, dtype=float))
    ly = np.log(np.asarray(ys, dtype=float))
    if np.unique(lx).size < 2:
        raise ConfigError(f"loglog_fit: need two distinct x values, got {list(xs)!r}")
    slope, intercept = np.polyfit(lx, ly, 1)
    resid = ly - (intercept + slope * lx)
    ss_res = float(resid @ resid)
    ss_tot = float(((ly - ly.mean()) ** 2).sum())
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0
    return float(slope), float(intercept), r2


def _fit(pts: Sequence[tuple[float, float]], min_points: int) -> tuple[float | None, float | None]:
    """``(exponent, R²)`` of points, or ``(None, None)`` with fewer than ``min_points``."""
    if len(pts) < max(2, min_points):
        return None, None
    b, _, r2 = loglog_fit([p[0] for p in pts], [p[1] for p in pts])
    return b, r2


# -- aggregation ------------------------------------------------------------------------
def _censored_median(values: list[float | None]) -> float | None:
    if not values:
        return None
    med = statistics.median([math.inf if v is None else float(v) for v in values])
    return med if math.isfinite(med) else None


def trial_measures(trial: dict[str, Any], optimum: float | None) -> dict[str, float | None]:
    """One trial's :data:`MEASURES`; None when it did not meet the criterion (or failed).

    Args:
        trial: A trial record of the results document.
        optimum: The exact optimum of the trial's cell (mean cycles of an optimal
            episode), or None if unknown.
    """
    reached = trial.get("status") == "ok" and bool(trial.get("reached"))
    out: dict[str, float | None] = {}
    for m in ("seconds", "cpu_seconds", "steps", "episodes"):
        out[m] = trial.get(m) if reached else None
    rows = trial.get("explored_states") or []
    out["explored_max"] = max(rows) if reached and rows else None
    out["explored_sum"] = sum(rows) if reached and rows else None
    steps = out["steps"]
    out["optimal_episodes"] = steps / optimum if steps is not None and optimum else None
    return out


def aggregate(results: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per (family, n, c, learner) that ran: counts, theory and :data:`MEASURES`.

    Every measure ``m`` gives ``m_median`` (censored), ``m_min`` and ``m_max``. Theory:
    ``tables`` (Q-tables of the learner), ``table_states`` (rows of one table if every
    state is explored), ``learner_states`` (rows of all tables); ``explored_fraction``
    is ``explored_max_median / table_states``.
    """
    optimum = {(s["family"], s["n"], s["tls"]): s.get("optimum") for s in results["solves"]}
    groups: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for t in results["trials"]:
        groups[(t["family"], t["n"], t["tls"], t["learner"])].append(t)
    rows = []
    for key in sorted(groups):
        ts = groups[key]
        family, n, c, learner = key
        ok = [t for t in ts if t.get("status") == "ok"]
        feasible = ts[0]["feasible"]
        row: dict[str, Any] = {
            "family": family,
            "n": n,
            "tls": c,
            "learner": learner,
            "seeds": len(ts),
            "errors": len(ts) - len(ok),
            "reached": sum(1 for t in ok if t["reached"]),
            "feasible": feasible,
            "env_states": ts[0]["env_states"],
            "env_states_without_rules": ts[0]["env_states_without_rules"],
            "agent_states": ts[0]["agent_states"],
            "tables": c if learner in ("multi", "sbc-multi") else 1,
            "table_states": table_states(learner, feasible, n, c, family),
            "learner_states": learner_states(learner, feasible, n, c, family),
            "budget_episodes": ts[0]["budget_episodes"],
            "optimum": optimum.get(key[:3]),
        }
        per_trial = [trial_measures(t, row["optimum"]) for t in ts]
        for m in MEASURES:
            vals = [v[m] for v in per_trial]
            hits = [v for v in vals if v is not None]
            row[f"{m}_median"] = _censored_median(vals)
            row[f"{m}_min"] = min(hits) if hits else None
            row[f"{m}_max"] = max(hits) if hits else None
        med = row["explored_max_median"]
        row["explored_fraction"] = med / row["table_states"] if med is not None else None
        rows.append(row)
    return rows


def index_rows(rows: list[dict[str, Any]]) -> dict[tuple, dict[str, Any]]:
    """Rows of :func:`aggregate` by ``(family, n, c, learner)``."""
    return {(r["family"], r["n"], r["tls"], r["learner"]): r for r in rows}


def fits(rows: list[dict[str, Any]], min_points: int = 3) -> list[dict[str, Any]]:
    """Growth exponents in n per family, learner and c, of every :data:`FIT_MEASURES`.

    For a measure ``m``: ``m_exponent``, ``m_r2``, ``m_intercept``, ``m_n`` (the n
    fitted) and ``m_censored`` (n of the series without a median: budget exhausted for
    most seeds, which biases the slope low). Beside them, fitted the same way over the
    same n: ``explored_max_theory_exponent`` (the table size, one agent ``F (n+1)^c``,
    one of c agents ``F (n+1)``), ``explored_sum_theory_exponent`` (all tables) and
    ``optimum_exponent`` (the optimal episode length, over ``steps_n``), so that
    ``steps_exponent = optimum_exponent + optimal_episodes_exponent`` exactly.
    """
    series: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        series[(r["family"], r["learner"], r["tls"])].append(r)
    out = []
    for (family, learner, c), rs in sorted(series.items()):
        rs = sorted(rs, key=lambda r: r["n"])
        entry: dict[str, Any] = {"family": family, "learner": learner, "tls": c}
        for m in FIT_MEASURES:
            have = [r for r in rs if r[f"{m}_median"]]
            pts = [(r["n"], r[f"{m}_median"]) for r in have]
            entry[f"{m}_censored"] = [r["n"] for r in rs if r[f"{m}_median"] is None]
            entry[f"{m}_n"] = [p[0] for p in pts]
            b: float | None
            a: float | None
            r2: float | None
            if len(pts) >= max(2, min_points):
                b, a, r2 = loglog_fit([p[0] for p in pts], [p[1] for p in pts])
            else:
                b = a = r2 = None
            entry[f"{m}_exponent"], entry[f"{m}_r2"], entry[f"{m}_intercept"] = b, r2, a
            if m in THEORY:
                theory = [(r["n"], r[THEORY[m]]) for r in have]
                entry[f"{m}_theory_exponent"] = _fit(theory, min_points)[0]
            if m == "steps":
                opt = [(r["n"], r["optimum"]) for r in have if r["optimum"]]
                entry["optimum_exponent"], entry["optimum_r2"] = (
                    _fit(opt, min_points) if len(opt) == len(have) else (None, None)
                )
        out.append(entry)
    return out


def state_fits(cells: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Exponents of the state counts against n: environment (per c) and one agent.

    Args:
        cells: Records with family, n, tls, env_states, agent_states (every grid cell).
    """
    by_cell: dict[tuple, dict[int, int]] = defaultdict(dict)
    agent: dict[str, dict[int, int]] = defaultdict(dict)
    for r in cells:
        by_cell[(r["family"], r["tls"])][r["n"]] = r["env_states"]
        agent[r["family"]][r["n"]] = r["agent_states"]
    out = []
    for (family, c), pts in sorted(by_cell.items()):
        if len(pts) >= 2:
            b, _, r2 = loglog_fit(list(pts), list(pts.values()))
            out.append({"family": family, "what": f"environment, c = {c}", "exponent": b, "r2": r2})
    for family, pts in sorted(agent.items()):
        if len(pts) >= 2:
            b, _, r2 = loglog_fit(list(pts), list(pts.values()))
            out.append({"family": family, "what": "one agent (any c)", "exponent": b, "r2": r2})
    return out


def optimum_fits(solves: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Exponent in n of the exact optimum (expected cycles of one optimal episode).

    The episode length: every successful episode lasts at least about this long, so it
    is the part of the learning cost's growth that no learner can avoid.
    """
    series: dict[tuple, dict[int, float]] = defaultdict(dict)
    for sol in solves:
        if sol.get("status") == "ok":
            series[(sol["family"], sol["tls"])][sol["n"]] = sol["optimum"]
    out = []
    for (family, c), pts in sorted(series.items()):
        if len(pts) >= 3:
            b, _, r2 = loglog_fit(list(pts), list(pts.values()))
            lo, hi = min(pts), max(pts)
            out.append(
                {
                    "family": family,
                    "tls": c,
                    "exponent": b,
                    "r2": r2,
                    "n": sorted(pts),
                    "cycles_min_n": pts[lo],
                    "cycles_max_n": pts[hi],
                }
            )
    return out


def c_dependence(rows: list[dict[str, Any]], min_points: int = 3) -> list[dict[str, Any]]:
    """Per family, n and learner: each of :data:`C_MEASURES` against c.

    ``m_ratio``: the median at each c over the median at c = 1; ``m_c_exponent`` and
    ``m_c_r2``: the log-log slope against c; for explored rows also
    ``m_theory_c_exponent``, the same fit of the theoretical sizes over the same c
    (one agent: ``F (n+1)^c``, steep; the largest of c agent tables: ``F (n+1)``,
    slope 0; all c tables: ``c F (n+1)``, slope 1).
    """
    series: dict[tuple, dict[int, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        series[(r["family"], r["n"], r["learner"])][r["tls"]] = r
    out = []
    for (family, n, learner), by_c in sorted(series.items()):
        base = by_c.get(1)
        entry: dict[str, Any] = {"family": family, "n": n, "learner": learner}
        for m in C_MEASURES:
            ratios = {}
            for c, r in sorted(by_c.items()):
                if base and base[f"{m}_median"] and r[f"{m}_median"]:
                    ratios[c] = r[f"{m}_median"] / base[f"{m}_median"]
            entry[f"{m}_ratio"] = {str(c): v for c, v in ratios.items()}
            have = [(c, r) for c, r in sorted(by_c.items()) if r[f"{m}_median"]]
            entry[f"{m}_c"] = [c for c, _ in have]
            pts = [(c, r[f"{m}_median"]) for c, r in have]
            entry[f"{m}_c_exponent"], entry[f"{m}_c_r2"] = _fit(pts, min_points)
            if m in THEORY:
                theory = [(c, r[THEORY[m]]) for c, r in have]
                entry[f"{m}_theory_c_exponent"] = _fit(theory, min_points)[0]
        out.append(entry)
    return out


def paper_comparison(rows: list[dict[str, Any]], fit_rows: list[dict[str, Any]]) -> dict:
    """Our figures next to the paper's, for the module family (n = 8 where it applies)."""
    look = index_rows(rows)
    fit = {(f["family"], f["learner"], f["tls"]): f for f in fit_rows}

    def cell(learner: str, c: int) -> dict[str, Any] | None:
        return look.get(("module", PAPER_N, c, learner))

    def ratio(a: dict | None, b: dict | None, m: str) -> float | None:
        if a and b and a[f"{m}_median"] and b[f"{m}_median"]:
            return a[f"{m}_median"] / b[f"{m}_median"]
        return None

    s1, s3 = cell("single", 1), cell("single", 3)
    m3, sh3 = cell("multi", 3), cell("multi-shared", 3)
    out: dict[str, Any] = {
        "states_c1": s1["env_states"] if s1 else None,
        "states_c3": (s3 or m3 or {}).get("env_states"),
        "agent_states": (m3 or {}).get("agent_states"),
        "states_without_rules_c1": s1["env_states_without_rules"] if s1 else None,
        "cpu_seconds_single_c1": s1 and s1[f"{TIME}_median"],
        "cpu_seconds_single_c3": s3 and s3[f"{TIME}_median"],
        "cpu_seconds_multi_c3": m3 and m3[f"{TIME}_median"],
        "cpu_seconds_shared_c3": sh3 and sh3[f"{TIME}_median"],
        "explored_single_c1": s1 and s1["explored_max_median"],
        "explored_single_c3": s3 and s3["explored_max_median"],
        "explored_multi_c3_largest": m3 and m3["explored_max_median"],
        "explored_multi_c3_sum": m3 and m3["explored_sum_median"],
        "explored_shared_c3": sh3 and sh3["explored_max_median"],
    }
    for m in (TIME, "steps", "explored_max"):
        out[f"ratio_single_c3_over_c1_{m}"] = ratio(s3, s1, m)
        out[f"ratio_single_c3_over_multi_c3_{m}"] = ratio(s3, m3, m)
        out[f"ratio_multi_c3_over_single_c1_{m}"] = ratio(m3, s1, m)
        out[f"ratio_shared_c3_over_single_c1_{m}"] = ratio(sh3, s1, m)
    for learner in LEARNER_LABEL:
        for c in range(1, 6):
            f = fit.get(("module", learner, c))
            if f:
                out[f"time_exponent_{learner}_c{c}"] = f[f"{TIME}_exponent"]
                out[f"time_r2_{learner}_c{c}"] = f[f"{TIME}_r2"]
                out[f"steps_exponent_{learner}_c{c}"] = f["steps_exponent"]
                out[f"explored_exponent_{learner}_c{c}"] = f["explored_max_exponent"]
                out[f"explored_r2_{learner}_c{c}"] = f["explored_max_r2"]
                out[f"explored_theory_exponent_{learner}_c{c}"] = f["explored_max_theory_exponent"]
                out[f"optimal_episodes_exponent_{learner}_c{c}"] = f["optimal_episodes_exponent"]
                out[f"optimum_exponent_{learner}_c{c}"] = f["optimum_exponent"]
    return out
