"""From study results to something a person can look at: tables, fits and plots.

- :func:`aggregate`: one row per (family, n, c, learner) — medians and spreads over
  seeds of episodes, environment steps and learning seconds to the criterion.
- :func:`fits`: growth exponents, the least-squares slope of log(y) against log(n) per
  family, learner and c, with R² of the fit.
- :func:`c_dependence`: how the multi-agent learners' cost changes with c at fixed n.
- :func:`write_report`: ``results.json``, ``table.md`` and the PNG plots, atomically.

Medians are *censored*: a seed that never met the criterion within its budget counts as
+inf, so a median exists only when more than half the seeds got there; spreads (min and
max) are over the seeds that got there, and every row says how many did.
"""

from __future__ import annotations

import json
import math
import statistics
from collections import defaultdict
from pathlib import Path
from typing import Any

from sbc.atomic import atomic_write_text, atomic_write_with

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

METRICS = ("seconds", "steps", "episodes")
LEARNER_LABEL = {
    "single": "one agent",
    "multi": "c agents",
    "multi-shared": "c agents, shared Q",
}


# -- aggregation ------------------------------------------------------------------------
def _censored_median(values: list[float | None]) -> float | None:
    if not values:
        return None
    med = statistics.median([math.inf if v is None else float(v) for v in values])
    return med if math.isfinite(med) else None


def aggregate(results: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per (family, n, c, learner) that ran; see the module doc for medians."""
    optimum = {(s["family"], s["n"], s["tls"]): s.get("optimum") for s in results["solves"]}
    groups: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for t in results["trials"]:
        groups[(t["family"], t["n"], t["tls"], t["learner"])].append(t)
    rows = []
    for key in sorted(groups):
        ts = groups[key]
        ok = [t for t in ts if t.get("status") == "ok"]
        row: dict[str, Any] = {
            "family": key[0],
            "n": key[1],
            "tls": key[2],
            "learner": key[3],
            "seeds": len(ts),
            "errors": len(ts) - len(ok),
            "reached": sum(1 for t in ok if t["reached"]),
            "feasible": ts[0]["feasible"],
            "env_states": ts[0]["env_states"],
            "env_states_without_rules": ts[0]["env_states_without_rules"],
            "agent_states": ts[0]["agent_states"],
            "budget_episodes": ts[0]["budget_episodes"],
            "optimum": optimum.get(key[:3]),
        }
        for m in (*METRICS, "cpu_seconds"):
            vals = [t.get(m) if t.get("status") == "ok" else None for t in ts]
            hits = [v for v in vals if v is not None]
            row[f"{m}_median"] = _censored_median(vals)
            row[f"{m}_min"] = min(hits) if hits else None
            row[f"{m}_max"] = max(hits) if hits else None
        # Largest Q-matrix actually explored (one agent's table for c agents).
        row["explored_median"] = (
            statistics.median(max(t["explored_states"]) for t in ok) if ok else None
        )
        rows.append(row)
    return rows


def _lookup(rows: list[dict[str, Any]]) -> dict[tuple, dict[str, Any]]:
    return {(r["family"], r["n"], r["tls"], r["learner"]): r for r in rows}


# -- fits ---------------------------------------------------------------------------------
def loglog_fit(xs: list[float], ys: list[float]) -> tuple[float, float, float]:
    """Least squares of log y = a + b log x: returns (slope b, intercept a, R²)."""
    lx = [math.log(x) for x in xs]
    ly = [math.log(y) for y in ys]
    mx, my = statistics.fmean(lx), statistics.fmean(ly)
    sxx = sum((x - mx) ** 2 for x in lx)
    sxy = sum((x - mx) * (y - my) for x, y in zip(lx, ly, strict=True))
    b = sxy / sxx
    a = my - b * mx
    ss_res = sum((y - (a + b * x)) ** 2 for x, y in zip(lx, ly, strict=True))
    ss_tot = sum((y - my) ** 2 for y in ly)
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0
    return b, a, r2


def fits(rows: list[dict[str, Any]], min_points: int = 3) -> list[dict[str, Any]]:
    """Growth exponents of time, steps and episodes against n (per family, learner, c).

    Only n whose censored median exists enter a fit; ``censored`` lists the n of the
    same series that did not (budget exhausted), which biases the slope low.
    """
    series: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        series[(r["family"], r["learner"], r["tls"])].append(r)
    out = []
    for (family, learner, c), rs in sorted(series.items()):
        rs.sort(key=lambda r: r["n"])
        entry: dict[str, Any] = {"family": family, "learner": learner, "tls": c}
        for m in METRICS:
            pts = [(r["n"], r[f"{m}_median"]) for r in rs if r[f"{m}_median"]]
            entry[f"{m}_censored"] = [r["n"] for r in rs if r[f"{m}_median"] is None]
            if len(pts) >= min_points:
                b, a, r2 = loglog_fit([p[0] for p in pts], [p[1] for p in pts])
                entry[f"{m}_exponent"], entry[f"{m}_r2"] = b, r2
                entry[f"{m}_intercept"] = a
            else:
                entry[f"{m}_exponent"] = entry[f"{m}_r2"] = entry[f"{m}_intercept"] = None
            entry[f"{m}_n"] = [p[0] for p in pts]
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

    A learner needs at least this many steps per successful episode, so it bounds how
    slowly the learning cost can grow with n.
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


def c_dependence(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per family, n and learner: cost at each c relative to c = 1, and a log-log slope."""
    series: dict[tuple, dict[int, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        series[(r["family"], r["n"], r["learner"])][r["tls"]] = r
    out = []
    for (family, n, learner), by_c in sorted(series.items()):
        base = by_c.get(1)
        entry: dict[str, Any] = {"family": family, "n": n, "learner": learner}
        for m in ("seconds", "steps"):
            ratios = {}
            for c, r in sorted(by_c.items()):
                if base and base[f"{m}_median"] and r[f"{m}_median"]:
                    ratios[c] = r[f"{m}_median"] / base[f"{m}_median"]
            entry[f"{m}_ratio"] = {str(c): v for c, v in ratios.items()}
            pts = [(c, r[f"{m}_median"]) for c, r in sorted(by_c.items()) if r[f"{m}_median"]]
            if len(pts) >= 3:
                b, _, r2 = loglog_fit([p[0] for p in pts], [p[1] for p in pts])
                entry[f"{m}_c_exponent"], entry[f"{m}_c_r2"] = b, r2
            else:
                entry[f"{m}_c_exponent"] = entry[f"{m}_c_r2"] = None
        out.append(entry)
    return out


def paper_comparison(rows: list[dict[str, Any]], fit_rows: list[dict[str, Any]]) -> dict:
    """Our figures next to the paper's, for the module family (n = 8 where it applies)."""
    look = _lookup(rows)
    fit = {(f["family"], f["learner"], f["tls"]): f for f in fit_rows}

    def cell(learner: str, c: int) -> dict[str, Any] | None:
        return look.get(("module", 8, c, learner))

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
        "seconds_single_c1": s1 and s1["seconds_median"],
        "seconds_single_c3": s3 and s3["seconds_median"],
        "seconds_multi_c3": m3 and m3["seconds_median"],
        "seconds_shared_c3": sh3 and sh3["seconds_median"],
    }
    for m in ("seconds", "steps"):
        out[f"ratio_single_c3_over_c1_{m}"] = ratio(s3, s1, m)
        out[f"ratio_single_c3_over_multi_c3_{m}"] = ratio(s3, m3, m)
        out[f"ratio_multi_c3_over_single_c1_{m}"] = ratio(m3, s1, m)
        out[f"ratio_shared_c3_over_single_c1_{m}"] = ratio(sh3, s1, m)
    for learner in ("single", "multi", "multi-shared"):
        for c in range(1, 6):
            f = fit.get(("module", learner, c))
            if f:
                out[f"exponent_{learner}_c{c}"] = f["seconds_exponent"]
                out[f"r2_{learner}_c{c}"] = f["seconds_r2"]
                out[f"steps_exponent_{learner}_c{c}"] = f["steps_exponent"]
    return out


# -- Markdown -----------------------------------------------------------------------------
def _num(x: float | None, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, int) or abs(x) >= 100:
        return f"{round(x):,}"
    return f"{x:.{digits}g}"


def _secs(x: float | None) -> str:
    if x is None:
        return "not reached"
    return f"{x * 1000:.3g} ms" if x < 1 else f"{x:.3g} s"


def _spread(r: dict[str, Any], m: str) -> str:
    med = r[f"{m}_median"]
    fmt = _secs if m == "seconds" else _num
    core = "not reached" if med is None else fmt(med)
    lo, hi = r[f"{m}_min"], r[f"{m}_max"]
    if lo is not None and hi is not None and r["reached"] > 1:
        rng = f"{_secs(lo)}–{_secs(hi)}" if m == "seconds" else f"{_num(lo)}–{_num(hi)}"
        core += f" ({rng})"
    return core


def _fit_str(exp: float | None, r2: float | None) -> str:
    if exp is None:
        return "–"
    return f"{exp:.2f} (R² {r2:.2f})"


def markdown(results: dict[str, Any]) -> str:
    """The report as Markdown: paper comparison, exponents, c-dependence, every cell."""
    rows = aggregate(results)
    fit_rows = fits(rows)
    cmp_ = paper_comparison(rows, fit_rows)
    grid = results["grid"]
    mach = results["machine"]
    look = _lookup(rows)
    lines = [
        f"# Complexity study ({grid['name']} grid)",
        "",
        f"Generated by `sbc study complexity{' --quick' if grid['name'] == 'quick' else ''}` "
        f"on {mach['cpus']} CPUs ({mach['processor']}, Python {mach['python']}, "
        f"numba {mach['numba']}), backend `{results['backend']}` with "
        f"{results['workers']} workers, {results['started']}, "
        f"{results['wall_seconds']:.0f} s wall.",
        "",
        "Criterion: the greedy strategy always succeeds and its mean cycles are within "
        f"{grid['tolerance']:.0%} of the exact optimum, both computed exactly (policy "
        "evaluation; sampled pre-screens of 1, 50 and 400 episodes skip strategies that "
        "visibly fail). "
        f"Constant ε = {grid['epsilon']}, α = {grid['alpha']}, γ = {grid['gamma']}; "
        f"checkpoints every ×{grid['checkpoint_ratio']:.3g} episodes from "
        f"{grid['first_checkpoint']}; budget {grid['episodes_per_state']} episodes per "
        f"row of all the learner's Q-tables, within {grid['min_episodes']:,}.."
        f"{grid['max_episodes']:,}. Seeds {', '.join(map(str, grid['seeds']))}. "
        "Times are learning seconds (evaluation excluded) to the first checkpoint that "
        "meets the criterion; medians over seeds (a seed that never got there counts as "
        "+∞), min–max of the seeds that got there in brackets.",
        "",
        "## The paper's figures next to ours (module, n = 8)",
        "",
        "| quantity | paper | ours |",
        "|---|---|---|",
    ]

    def t(learner: str, c: int) -> str:
        r = look.get(("module", 8, c, learner))
        if not r:
            return "not run"
        return (
            f"{_spread(r, 'seconds')}; {_num(r['episodes_median'])} episodes, "
            f"{_num(r['steps_median'])} steps ({r['reached']}/{r['seeds']} seeds)"
        )

    def rat(key: str) -> str:
        a, b = cmp_.get(f"{key}_seconds"), cmp_.get(f"{key}_steps")
        return f"{_num(a, 2)} (steps: {_num(b, 2)})"

    lines += [
        f"| states, c = 1 | 144 | {_num(cmp_['states_c1'])} |",
        f"| states, c = 3 | 11644 (144 · 81 = 11664) | {_num(cmp_['states_c3'])} |",
        f"| states of one of c agents | 144 | {_num(cmp_['agent_states'])} |",
        "| states without rules, c = 1 | 2^n (n+1) − n = 2296 | "
        f"{_num(cmp_['states_without_rules_c1'])} |",
        f"| learning time, c = 1, one agent | < 1 h | {t('single', 1)} |",
        f"| learning time, c = 3, one agent | ≈ 10 h | {t('single', 3)} |",
        f"| learning time, c = 3, three agents | ≈ 1 h | {t('multi', 3)} |",
        f"| learning time, c = 3, three agents, shared Q | – | {t('multi-shared', 3)} |",
        f"| time ratio one agent c = 3 / c = 1 | ≈ 10 | {rat('ratio_single_c3_over_c1')} |",
        f"| time ratio c = 3: one agent / three agents | ≈ 10 | "
        f"{rat('ratio_single_c3_over_multi_c3')} |",
        f"| time ratio three agents c = 3 / one agent c = 1 | ≈ 1 | "
        f"{rat('ratio_multi_c3_over_single_c1')} |",
        "| growth of time in n, one agent, c = 1 | O(n): exponent 1 | "
        f"{_fit_str(cmp_.get('exponent_single_c1'), cmp_.get('r2_single_c1'))} |",
    ]
    for c in (2, 3):
        lines.append(
            f"| growth of time in n, one agent, c = {c} | O(n^c): exponent {c} | "
            f"{_fit_str(cmp_.get(f'exponent_single_c{c}'), cmp_.get(f'r2_single_c{c}'))} |"
        )
    for c in range(1, 6):
        if f"exponent_multi_c{c}" in cmp_:
            lines.append(
                f"| growth of time in n, c = {c} agents | O(n): exponent 1 for every c | "
                f"{_fit_str(cmp_.get(f'exponent_multi_c{c}'), cmp_.get(f'r2_multi_c{c}'))} |"
            )
    lines += [
        "",
        "## Growth exponents in n",
        "",
        "Least-squares slope of log(median) against log(n) over the n whose median "
        "exists; *censored* lists n whose median does not (budget exhausted for most "
        "seeds) — a fit with censored points underestimates the growth.",
        "",
        "| family | learner | c | time exponent (R²) | steps exponent (R²) | "
        "episodes exponent (R²) | n fitted | censored n |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for f in fit_rows:
        lines.append(
            f"| {f['family']} | {LEARNER_LABEL[f['learner']]} | {f['tls']} | "
            f"{_fit_str(f['seconds_exponent'], f['seconds_r2'])} | "
            f"{_fit_str(f['steps_exponent'], f['steps_r2'])} | "
            f"{_fit_str(f['episodes_exponent'], f['episodes_r2'])} | "
            f"{', '.join(map(str, f['seconds_n'])) or '–'} | "
            f"{', '.join(map(str, f['seconds_censored'])) or '–'} |"
        )
    lines += [
        "",
        "## State counts against n",
        "",
        "| family | states of | exponent in n (R²) |",
        "|---|---|---|",
    ]
    for s in state_fits(results.get("cells") or rows):
        lines.append(f"| {s['family']} | {s['what']} | {_fit_str(s['exponent'], s['r2'])} |")
    lines += [
        "",
        "## Length of an optimal episode against n",
        "",
        "The exact optimum (expected cycles from the start) is a lower bound on the steps "
        "of every successful episode, so learning steps cannot grow more slowly than it.",
        "",
        "| family | c | optimal cycles at smallest / largest n | exponent in n (R²) |",
        "|---|---|---|---|",
    ]
    for o in optimum_fits(results["solves"]):
        lines.append(
            f"| {o['family']} | {o['tls']} | {o['cycles_min_n']:.1f} (n = {o['n'][0]}) / "
            f"{o['cycles_max_n']:.1f} (n = {o['n'][-1]}) | {_fit_str(o['exponent'], o['r2'])} |"
        )
    lines += [
        "",
        "## Dependence on c at fixed n",
        "",
        "Median learning seconds (environment steps) at c relative to c = 1, and the "
        "log-log slope against c. Independent of c means ratios ≈ 1, slope ≈ 0.",
        "",
        "| family | n | learner | time ratio by c | steps ratio by c | slope in c: time, steps |",
        "|---|---|---|---|---|---|",
    ]
    for d in c_dependence(rows):
        if d["learner"] == "single" and len(d["seconds_ratio"]) < 2:
            continue
        tr = ", ".join(f"{c}: {v:.2g}" for c, v in d["seconds_ratio"].items()) or "–"
        sr = ", ".join(f"{c}: {v:.2g}" for c, v in d["steps_ratio"].items()) or "–"
        slope = f"{_num(d['seconds_c_exponent'], 2)}, {_num(d['steps_c_exponent'], 2)}"
        lines.append(
            f"| {d['family']} | {d['n']} | {LEARNER_LABEL[d['learner']]} | {tr} | {sr} | {slope} |"
        )
    lines += [
        "",
        "## Every cell",
        "",
        "| family | n | c | learner | F | states (env / agent) | explored | optimum | "
        "budget | reached | episodes | steps | time |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        errs = f" ({r['errors']} errors)" if r["errors"] else ""
        lines.append(
            f"| {r['family']} | {r['n']} | {r['tls']} | {LEARNER_LABEL[r['learner']]} | "
            f"{r['feasible']} | {_num(r['env_states'])} / {_num(r['agent_states'])} | "
            f"{_num(r['explored_median'])} | {_num(r['optimum'], 4)} | "
            f"{_num(r['budget_episodes'])} | {r['reached']}/{r['seeds']}{errs} | "
            f"{_spread(r, 'episodes')} | {_spread(r, 'steps')} | {_spread(r, 'seconds')} |"
        )
    if results["skipped"]:
        lines += ["", "## Skipped cells", "", "| family | n | c | learner | reason |"]
        lines.append("|---|---|---|---|---|")
        for s in results["skipped"]:
            lines.append(
                f"| {s['family']} | {s['n']} | {s['tls']} | {LEARNER_LABEL[s['learner']]} | "
                f"{s['reason']} |"
            )
    errors = [t for t in results["trials"] + results["solves"] if t.get("status") != "ok"]
    if errors:
        lines += ["", "## Errors", ""]
        for e in errors:
            lines.append(f"- {e['family']} n={e['n']} c={e['tls']} {e['kind']}: {e['error']}")
    return "\n".join(lines) + "\n"


# -- plots --------------------------------------------------------------------------------
def _plt():  # noqa: ANN202
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> None:
    atomic_write_with(path, lambda fh: fig.savefig(fh, format="png"))
    _plt().close(fig)


def _reference_lines(
    ax: Any, rows: list[dict[str, Any]], family: str, learner: str, m: str, ns: list[int]
) -> None:
    """Grey guides through the smallest c's first point: slope 1 (the paper's O(n))."""
    rs = sorted(
        (r for r in rows if (r["family"], r["learner"]) == (family, learner) and r[f"{m}_median"]),
        key=lambda r: (r["tls"], r["n"]),
    )
    if not rs or len(ns) < 2:
        return
    n0, y0 = rs[0]["n"], rs[0][f"{m}_median"]
    for slope, ls in ((1, "--"), (2, ":")):
        ax.plot(
            [n0, ns[-1]],
            [y0, y0 * (ns[-1] / n0) ** slope],
            color="gray",
            ls=ls,
            lw=1,
            label=f"∝ n^{slope}" if slope > 1 else "∝ n (paper: O(n))",
        )


def plot_learning_vs_n(rows: list[dict[str, Any]], family: str, path: Path) -> None:
    """Log-log: seconds (top) and steps (bottom) to criterion against n, per learner and c."""
    plt = _plt()
    fit_rows = {(f["learner"], f["tls"]): f for f in fits(rows) if f["family"] == family}
    learners = [x for x in LEARNER_LABEL if any(r["learner"] == x for r in rows)]
    fig, axes = plt.subplots(
        2, len(learners), figsize=(4.6 * len(learners), 8), dpi=100, squeeze=False
    )
    cs = sorted({r["tls"] for r in rows if r["family"] == family})
    cmap = plt.get_cmap("viridis")
    for j, learner in enumerate(learners):
        for i, m in enumerate(("seconds", "steps")):
            ax = axes[i][j]
            for k, c in enumerate(cs):
                rs = sorted(
                    (
                        r
                        for r in rows
                        if (r["family"], r["learner"], r["tls"]) == (family, learner, c)
                    ),
                    key=lambda r: r["n"],
                )
                rs = [r for r in rs if r[f"{m}_median"]]
                if not rs:
                    continue
                color = cmap(k / max(1, len(cs) - 1) * 0.9)
                ns = [r["n"] for r in rs]
                med = [r[f"{m}_median"] for r in rs]
                lo = [r[f"{m}_median"] - r[f"{m}_min"] for r in rs]
                hi = [r[f"{m}_max"] - r[f"{m}_median"] for r in rs]
                f = fit_rows.get((learner, c), {})
                exp = f.get(f"{m}_exponent")
                label = f"c = {c}" + (f": slope {exp:.2f} (R² {f[f'{m}_r2']:.2f})" if exp else "")
                ax.errorbar(
                    ns, med, yerr=[lo, hi], color=color, marker="o", ms=4, capsize=3, label=label
                )
                # Open markers: some seeds never met the criterion (censored spread).
                part = [r for r in rs if r["reached"] < r["seeds"]]
                if part:
                    ax.plot(
                        [r["n"] for r in part],
                        [r[f"{m}_median"] for r in part],
                        ls="none",
                        marker="o",
                        ms=9,
                        mfc="none",
                        color="tab:red",
                    )
            ns_all = sorted({r["n"] for r in rows if r["family"] == family})
            _reference_lines(ax, rows, family, learner, m, ns_all)
            _log_axes(ax, ns_all)
            ax.set_ylabel(
                "learning seconds to criterion"
                if m == "seconds"
                else "environment steps to criterion"
            )
            ax.set_title(f"{LEARNER_LABEL[learner]}")
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(
        f"{family} family: cost to criterion against n (log-log; median, min–max over seeds; "
        "red ring: some seeds not reached)",
        fontsize=10,
    )
    fig.tight_layout()
    _save(fig, path)


def plot_states_vs_n(results: dict[str, Any], rows: list[dict[str, Any]], path: Path) -> None:
    """Log-log: environment states per c, one agent's states and explored states, vs n.

    State counts come from every cell of the grid (counting is cheap), including cells
    whose learners were skipped; explored states from the single-agent trials.
    """
    plt = _plt()
    cells = results.get("cells") or rows
    families = sorted({r["family"] for r in cells})
    fig, axes = plt.subplots(
        1, len(families), figsize=(5.5 * len(families), 4.6), dpi=100, squeeze=False
    )
    cmap = plt.get_cmap("viridis")
    for j, family in enumerate(families):
        ax = axes[0][j]
        fc = [r for r in cells if r["family"] == family]
        cs = sorted({r["tls"] for r in fc})
        for k, c in enumerate(cs):
            color = cmap(k / max(1, len(cs) - 1) * 0.9)
            pts = sorted({(r["n"], r["env_states"]) for r in fc if r["tls"] == c})
            ax.plot(
                *zip(*pts, strict=True),
                color=color,
                marker="o",
                ms=3,
                label=f"environment, c = {c}",
            )
            ex = sorted(
                (r["n"], r["explored_median"])
                for r in rows
                if (r["family"], r["tls"], r["learner"]) == (family, c, "single")
                and r["explored_median"]
            )
            if ex:
                ax.plot(*zip(*ex, strict=True), color=color, marker="x", ls=":", ms=6)
        agent = sorted({(r["n"], r["agent_states"]) for r in fc})
        ax.plot(
            *zip(*agent, strict=True),
            color="k",
            ls="--",
            marker="s",
            ms=3,
            label="one of c agents (any c)",
        )
        ax.plot([], [], color="gray", marker="x", ls=":", label="explored by one agent (median)")
        ns_all = sorted({r["n"] for r in fc})
        _log_axes(ax, ns_all)
        ax.set_ylabel("states")
        ax.set_title(f"{family} family: state counts F·(n+1)^c")
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    _save(fig, path)


def _log_axes(ax: Any, ns: list[int]) -> None:
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(ns)
    ax.set_xticklabels([str(n) for n in ns])
    ax.minorticks_off()
    ax.set_xlabel("parts n")
    ax.grid(alpha=0.3, which="both")


def plot_time_vs_c(rows: list[dict[str, Any]], family: str, path: Path) -> None:
    """Learning seconds and steps to criterion against c, one line per n, per learner."""
    plt = _plt()
    learners = [x for x in LEARNER_LABEL if any(r["learner"] == x for r in rows)]
    fig, axes = plt.subplots(
        2, len(learners), figsize=(4.6 * len(learners), 8), dpi=100, squeeze=False, sharey="row"
    )
    fr = [r for r in rows if r["family"] == family]
    ns = sorted({r["n"] for r in fr})
    cmap = plt.get_cmap("plasma")
    for j, learner in enumerate(learners):
        for i, m in enumerate(("seconds", "steps")):
            ax = axes[i][j]
            for k, n in enumerate(ns):
                pts = sorted(
                    (r["tls"], r[f"{m}_median"])
                    for r in fr
                    if r["learner"] == learner and r["n"] == n and r[f"{m}_median"]
                )
                if pts:
                    ax.plot(
                        *zip(*pts, strict=True),
                        color=cmap(k / max(1, len(ns) - 1) * 0.85),
                        marker="o",
                        ms=4,
                        label=f"n = {n}",
                    )
            ax.set_yscale("log")
            cs = sorted({r["tls"] for r in fr})
            ax.set_xticks(cs)
            ax.set_xlabel("transfer locations c")
            ax.set_ylabel(
                "learning seconds to criterion" if m == "seconds" else "steps to criterion"
            )
            ax.set_title(LEARNER_LABEL[learner])
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=7)
    fig.suptitle(f"{family} family: cost to criterion against c (median over seeds)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def dump_results(doc: dict[str, Any]) -> str:
    """Strict JSON, one record per line: small, yet readable and diff-friendly."""

    def block(value: Any, indent: str) -> str:
        if isinstance(value, list) and value and isinstance(value[0], dict):
            inner = f",\n{indent} ".join(json.dumps(v, allow_nan=False) for v in value)
            return f"[\n{indent} {inner}\n{indent}]"
        if isinstance(value, dict) and any(isinstance(v, list | dict) for v in value.values()):
            items = (
                f"{indent} {json.dumps(k)}: {block(v, indent + ' ')}" for k, v in value.items()
            )
            return "{\n" + ",\n".join(items) + f"\n{indent}}}"
        return json.dumps(value, allow_nan=False)

    return block(doc, "") + "\n"


def plot_summary(rows: list[dict[str, Any]], path: Path, family: str = "module") -> None:
    """The paper's claims at a glance, for one family.

    Left: learning seconds to criterion against n (log-log) for one agent with c = 1
    and c = 3 and for three agents (separate and shared Q), with the paper's O(n) as a
    guide. Right: environment steps to criterion against c at the paper's n = 8 and at
    the largest n run, per learner (the paper: independent of c for c agents).
    """
    plt = _plt()
    fr = [r for r in rows if r["family"] == family]
    look = {(r["n"], r["tls"], r["learner"]): r for r in fr}
    ns = sorted({r["n"] for r in fr})
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.8), dpi=100)
    styles = {
        ("single", 1): ("one agent, c = 1", "tab:blue", "-"),
        ("single", 3): ("one agent, c = 3", "tab:red", "-"),
        ("multi", 3): ("3 agents", "tab:green", "-"),
        ("multi-shared", 3): ("3 agents, shared Q", "tab:green", "--"),
    }
    fit_rows = {(f["learner"], f["tls"]): f for f in fits(rows) if f["family"] == family}
    for (learner, c), (label, color, ls) in styles.items():
        pts = [(n, look[(n, c, learner)]) for n in ns if (n, c, learner) in look]
        pts = [(n, r["seconds_median"]) for n, r in pts if r["seconds_median"]]
        if not pts:
            continue
        f = fit_rows.get((learner, c), {})
        if f.get("seconds_exponent") is not None:
            label += f" (slope {f['seconds_exponent']:.1f})"
        ax1.plot(*zip(*pts, strict=True), color=color, ls=ls, marker="o", ms=4, label=label)
    base = [look[(n, 1, "single")]["seconds_median"] for n in ns if (n, 1, "single") in look]
    if base and base[0] and len(ns) > 1:
        ax1.plot(
            [ns[0], ns[-1]],
            [base[0], base[0] * ns[-1] / ns[0]],
            color="gray",
            ls=":",
            label="∝ n (paper's O(n))",
        )
    _log_axes(ax1, ns)
    ax1.set_ylabel("learning seconds to criterion (median)")
    ax1.set_title(f"{family} family: time to criterion against n")
    ax1.legend(fontsize=8, loc="upper left")
    picks = sorted({n for n in (8, ns[-1]) if n in ns})
    colors = {"single": "tab:red", "multi": "tab:green", "multi-shared": "tab:green"}
    for n in picks:
        for learner in LEARNER_LABEL:
            pts = sorted(
                (c, r["steps_median"])
                for (nn, c, lr), r in look.items()
                if nn == n and lr == learner and r["steps_median"]
            )
            if pts:
                ax2.plot(
                    *zip(*pts, strict=True),
                    color=colors[learner],
                    ls="--" if learner == "multi-shared" else "-",
                    marker="o" if n == picks[0] else "s",
                    alpha=1.0 if n == picks[0] else 0.55,
                    label=f"{LEARNER_LABEL[learner]}, n = {n}",
                )
    ax2.set_yscale("log")
    ax2.set_xticks(sorted({r["tls"] for r in fr}))
    ax2.set_xlabel("transfer locations c")
    ax2.set_ylabel("environment steps to criterion (median)")
    ax2.set_title("steps to criterion against c (paper: independent of c for c agents)")
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def write_report(results: dict[str, Any], out: str | Path) -> dict[str, str]:
    """Write ``results.json``, ``table.md`` and the plots into folder ``out``.

    Returns:
        Name -> path of every file written.
    """
    folder = Path(out)
    rows = aggregate(results)
    doc = {
        **results,
        "summary": {
            "cells": rows,
            "fits": fits(rows),
            "state_fits": state_fits(results.get("cells") or rows),
            "c_dependence": c_dependence(rows),
            "optimum_fits": optimum_fits(results["solves"]),
            "paper": PAPER,
            "ours": paper_comparison(rows, fits(rows)),
        },
    }
    files = {"results": folder / "results.json", "table": folder / "table.md"}
    atomic_write_text(files["results"], dump_results(doc))
    atomic_write_text(files["table"], markdown(results))
    if rows:
        if any(r["family"] == "module" for r in rows):
            files["summary_plot"] = folder / "summary.png"
            plot_summary(rows, files["summary_plot"])
        files["states_plot"] = folder / "states_vs_n.png"
        plot_states_vs_n(results, rows, files["states_plot"])
        for family in sorted({r["family"] for r in rows}):
            files[f"time_plot_{family}"] = folder / f"time_vs_n_{family}.png"
            plot_learning_vs_n(rows, family, files[f"time_plot_{family}"])
            files[f"c_plot_{family}"] = folder / f"time_vs_c_{family}.png"
            plot_time_vs_c(rows, family, files[f"c_plot_{family}"])
    return {k: str(v) for k, v in files.items()}
