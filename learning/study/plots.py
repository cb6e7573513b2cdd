"""PNG plots of the complexity study (matplotlib, headless Agg backend, atomic writes).

Every plot takes the rows of :func:`learning.study.analysis.aggregate` (and, for the
state counts, the grid's cells); medians over seeds with min–max bars; log axes, since
the questions are about growth exponents.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from learning.study._plotting import (
    _color,
    _errorbar,
    _fixed_n,
    _log_axes,
    _plt,
    _save,
    _series,
)
from learning.study.analysis import LEARNER_LABEL, TIME, fits


# -- explored Q-table rows -------------------------------------------------------------
def plot_explored_vs_n(rows: list[dict[str, Any]], path: Path) -> None:
    """Log-log: Q-table rows explored at the criterion against n, per family and learner.

    One panel per (family, learner), one colour per c. Solid: the largest single table
    (median, min–max); for c agents with separate tables also the sum over the agents
    (dotted, open markers). Dashed: the theoretical table size, one agent ``F (n+1)^c``
    per c, one of c agents ``F (n+1)`` (black, the same for every c).
    """
    plt = _plt()
    families = sorted({r["family"] for r in rows})
    learners = [x for x in LEARNER_LABEL if any(r["learner"] == x for r in rows)]
    fig, axes = plt.subplots(
        len(families),
        len(learners),
        figsize=(4.8 * len(learners), 4.2 * len(families)),
        dpi=100,
        squeeze=False,
    )
    fit = {(f["family"], f["learner"], f["tls"]): f for f in fits(rows)}
    for i, family in enumerate(families):
        fr = [r for r in rows if r["family"] == family]
        ns_all = sorted({r["n"] for r in fr})
        cs = sorted({r["tls"] for r in fr})
        for j, learner in enumerate(learners):
            ax = axes[i][j]
            for k, c in enumerate(cs):
                color = _color(plt, k, len(cs))
                mine = sorted(
                    (r for r in fr if (r["learner"], r["tls"]) == (learner, c)),
                    key=lambda r: r["n"],
                )
                if not mine:
                    continue
                if learner == "single":
                    ax.plot(
                        [r["n"] for r in mine],
                        [r["table_states"] for r in mine],
                        color=color,
                        ls="--",
                        lw=1,
                    )
                rs = [r for r in mine if r["explored_max_median"]]
                if not rs:
                    continue
                f = fit.get((family, learner, c), {})
                exp = f.get("explored_max_exponent")
                label = f"c = {c}" + (f": slope {exp:.2f}" if exp is not None else "")
                if exp is not None and f.get("explored_max_theory_exponent") is not None:
                    label += f" (table {f['explored_max_theory_exponent']:.2f})"
                _errorbar(
                    ax, [r["n"] for r in rs], rs, "explored_max", color=color, marker="o", ms=4,
                    label=label,
                )  # fmt: skip
                if learner == "multi" and c > 1:
                    ax.plot(
                        [r["n"] for r in rs],
                        [r["explored_sum_median"] for r in rs],
                        color=color,
                        ls=":",
                        marker="o",
                        mfc="none",
                        ms=4,
                    )
            if learner != "single":
                agent = sorted({(r["n"], r["table_states"]) for r in fr if r["learner"] == learner})
                if agent:
                    ax.plot(*zip(*agent, strict=True), color="k", ls="--", lw=1)
            # Legend entries for the line styles (drawn once per panel).
            theory = "F·(n+1)^c per c" if learner == "single" else "F·(n+1), any c"
            ax.plot([], [], color="gray", ls="--", lw=1, label=f"table size {theory}")
            if learner == "multi":
                ax.plot(
                    [], [], color="gray", ls=":", marker="o", mfc="none", label="sum over agents"
                )
            _log_axes(ax, ns_all)
            ax.set_ylabel("rows explored" + (" (largest table)" if learner == "multi" else ""))
            ax.set_title(f"{family}: {LEARNER_LABEL[learner]}")
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(
        "Q-table rows (states) explored when the criterion was met, against n "
        "(log-log; median, min–max over seeds; legend: fitted slope, and the table "
        "size's slope over the same n)",
        fontsize=10,
    )
    fig.tight_layout()
    _save(fig, path)


def _explored_vs_c_panel(ax: Any, rows: list[dict[str, Any]], family: str, n: int) -> None:
    fr = [r for r in rows if (r["family"], r["n"]) == (family, n)]
    cs = sorted({r["tls"] for r in fr})
    styles = {
        "single": ("tab:red", "-", "o"),
        "multi": ("tab:green", "-", "s"),
        "multi-shared": ("tab:olive", "--", "^"),
        "sbc-single": ("tab:orange", ":", "D"),
        "sbc-multi": ("tab:purple", ":", "v"),
    }
    for learner, (color, ls, marker) in styles.items():
        mine = sorted((r for r in fr if r["learner"] == learner), key=lambda r: r["tls"])
        rs = [r for r in mine if r["explored_max_median"]]
        if rs:
            label = LEARNER_LABEL[learner] + (" (largest table)" if learner == "multi" else "")
            _errorbar(
                ax, [r["tls"] for r in rs], rs, "explored_max", color=color, ls=ls,
                marker=marker, ms=5, label=label,
            )  # fmt: skip
            if learner == "multi":
                ax.plot(
                    [r["tls"] for r in rs],
                    [r["explored_sum_median"] for r in rs],
                    color=color,
                    ls=":",
                    marker=marker,
                    mfc="none",
                    ms=5,
                    label="c agents, sum over the c tables",
                )
        if mine and learner == "single":
            ax.plot(
                [r["tls"] for r in mine],
                [r["table_states"] for r in mine],
                color=color,
                ls="--",
                lw=1,
                label="F·(n+1)^c (one agent's table)",
            )
        if mine and learner == "multi":
            ax.plot(
                [r["tls"] for r in mine],
                [r["table_states"] for r in mine],
                color="k",
                ls="--",
                lw=1,
                label="F·(n+1) (one of c agents' table)",
            )
            ax.plot(
                [r["tls"] for r in mine],
                [r["learner_states"] for r in mine],
                color=color,
                ls="--",
                lw=0.8,
                alpha=0.6,
                label="c·F·(n+1) (all c tables)",
            )
    ax.set_yscale("log")
    ax.set_xticks(cs)
    # Major ticks per decade suffice; log minor ticks cost most of a figure's drawing.
    ax.minorticks_off()
    ax.set_xlabel("transfer locations c")
    ax.set_ylabel("rows explored at the criterion")
    ax.set_title(f"{family}, n = {n}")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left")


def plot_explored_vs_c(rows: list[dict[str, Any]], path: Path) -> None:
    """Rows explored at the criterion against c at fixed n (n = 8 where run), per
    family, with the theoretical table sizes (``F (n+1)^c``, ``F (n+1)``, ``c F (n+1)``)."""
    plt = _plt()
    families = sorted({r["family"] for r in rows})
    fig, axes = plt.subplots(
        1, len(families), figsize=(5.2 * len(families), 4.6), dpi=100, squeeze=False
    )
    for j, family in enumerate(families):
        n = _fixed_n(rows, family)
        if n is not None:
            _explored_vs_c_panel(axes[0][j], rows, family, n)
    fig.suptitle("Q-table rows explored at the criterion against c (median, min–max)")
    fig.tight_layout()
    _save(fig, path)


# -- cost to criterion ---------------------------------------------------------------
def plot_learning_vs_n(rows: list[dict[str, Any]], family: str, path: Path) -> None:
    """Log-log, one column per learner: learning CPU seconds, environment steps, and steps
    per optimal episode (the learner's cost without the episode-length effect) to the
    criterion against n, one line per c, with fitted slopes."""
    plt = _plt()
    fit_rows = {(f["learner"], f["tls"]): f for f in fits(rows) if f["family"] == family}
    learners = [x for x in LEARNER_LABEL if any(r["learner"] == x for r in rows)]
    metrics = (TIME, "steps", "optimal_episodes")
    ylabel = {
        TIME: "learning CPU seconds to criterion",
        "steps": "environment steps to criterion",
        "optimal_episodes": "steps / optimal episode length",
    }
    fig, axes = plt.subplots(
        len(metrics), len(learners), figsize=(4.6 * len(learners), 11), dpi=100, squeeze=False
    )
    cs = sorted({r["tls"] for r in rows if r["family"] == family})
    ns_all = sorted({r["n"] for r in rows if r["family"] == family})
    for j, learner in enumerate(learners):
        for i, m in enumerate(metrics):
            ax = axes[i][j]
            for k, c in enumerate(cs):
                rs = _series(rows, m, family=family, learner=learner, tls=c)
                if not rs:
                    continue
                f = fit_rows.get((learner, c), {})
                exp = f.get(f"{m}_exponent")
                label = f"c = {c}" + (f": slope {exp:.2f} (R² {f[f'{m}_r2']:.2f})" if exp else "")
                _errorbar(
                    ax, [r["n"] for r in rs], rs, m, color=_color(plt, k, len(cs)), marker="o",
                    ms=4, label=label,
                )  # fmt: skip
                # Open red rings: some seeds never met the criterion (censored spread).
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
            _log_axes(ax, ns_all)
            ax.set_ylabel(ylabel[m])
            ax.set_title(LEARNER_LABEL[learner])
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(
        f"{family} family: cost to criterion against n (log-log; median, min–max over seeds; "
        "red ring: some seeds not reached)",
        fontsize=10,
    )
    fig.tight_layout()
    _save(fig, path)


def plot_time_vs_c(rows: list[dict[str, Any]], family: str, path: Path) -> None:
    """Learning CPU seconds and steps to criterion against c, one line per n, per learner."""
    plt = _plt()
    learners = [x for x in LEARNER_LABEL if any(r["learner"] == x for r in rows)]
    fig, axes = plt.subplots(
        2, len(learners), figsize=(4.6 * len(learners), 8), dpi=100, squeeze=False, sharey="row"
    )
    fr = [r for r in rows if r["family"] == family]
    ns = sorted({r["n"] for r in fr})
    cs = sorted({r["tls"] for r in fr})
    for j, learner in enumerate(learners):
        for i, m in enumerate((TIME, "steps")):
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
                        color=_color(plt, k, len(ns), "plasma"),
                        marker="o",
                        ms=4,
                        label=f"n = {n}",
                    )
            ax.set_yscale("log")
            ax.set_xticks(cs)
            ax.minorticks_off()  # as in _explored_vs_c_panel: drawing time
            ax.set_xlabel("transfer locations c")
            ax.set_ylabel(
                "learning CPU seconds to criterion" if m == TIME else "steps to criterion"
            )
            ax.set_title(LEARNER_LABEL[learner])
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=7)
    fig.suptitle(f"{family} family: cost to criterion against c (median over seeds)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


# -- state counts ------------------------------------------------------------------
def plot_states_vs_n(cells: list[dict[str, Any]], rows: list[dict[str, Any]], path: Path) -> None:
    """Log-log: environment states per c, one agent's states and the rows one agent
    explored, against n.

    State counts come from every cell of the grid (counting is cheap), including cells
    whose learners were skipped; explored rows from the single-agent trials.
    """
    plt = _plt()
    cells = cells or rows
    families = sorted({r["family"] for r in cells})
    fig, axes = plt.subplots(
        1, len(families), figsize=(5.5 * len(families), 4.6), dpi=100, squeeze=False
    )
    for j, family in enumerate(families):
        ax = axes[0][j]
        fc = [r for r in cells if r["family"] == family]
        cs = sorted({r["tls"] for r in fc})
        for k, c in enumerate(cs):
            color = _color(plt, k, len(cs))
            pts = sorted({(r["n"], r["env_states"]) for r in fc if r["tls"] == c})
            ax.plot(
                *zip(*pts, strict=True),
                color=color,
                marker="o",
                ms=3,
                label=f"environment, c = {c}",
            )
            ex = [
                (r["n"], r["explored_max_median"])
                for r in _series(rows, "explored_max", family=family, tls=c, learner="single")
            ]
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
        _log_axes(ax, sorted({r["n"] for r in fc}))
        ax.set_ylabel("states")
        ax.set_title(f"{family} family: state counts F·(n+1)^c")
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    _save(fig, path)


# -- the paper's claims at a glance -----------------------------------------------------
def plot_summary(rows: list[dict[str, Any]], path: Path, family: str = "module") -> None:
    """The paper's claims at a glance, for one family (2 x 2 panels).

    Top left: rows explored at the criterion against n, one agent (c = 1, 3) and three
    agents (largest table, sum), with ``F (n+1)^c`` and ``F (n+1)``. Top right: the same
    against c at n = 8. Bottom left: learning CPU seconds to criterion against n. Bottom
    right: steps to criterion split into the optimal episode length (the exact optimum)
    and the learner's cost in optimal episodes.
    """
    plt = _plt()
    fr = [r for r in rows if r["family"] == family]
    look = {(r["n"], r["tls"], r["learner"]): r for r in fr}
    ns = sorted({r["n"] for r in fr})
    fig, axes = plt.subplots(2, 2, figsize=(13, 9.5), dpi=100)
    (ax1, ax2), (ax3, ax4) = axes
    # Every series differs from the others in colour or marker, not in dashes alone
    # (a legend's short sample shows "-" and "--" alike).
    styles = {
        ("single", 1): ("one agent, c = 1", "tab:blue", "-", "o"),
        ("single", 3): ("one agent, c = 3", "tab:red", "-", "o"),
        ("multi", 3): ("3 agents", "tab:green", "-", "o"),
        ("multi-shared", 3): ("3 agents, shared Q", "tab:olive", "--", "^"),
        ("sbc-single", 3): ("SBC one agent, c = 3", "tab:orange", ":", "D"),
        ("sbc-multi", 3): ("SBC 3 agents", "tab:purple", ":", "v"),
    }
    fit_rows = {(f["learner"], f["tls"]): f for f in fits(rows) if f["family"] == family}

    def line(
        ax: Any, learner: str, c: int, m: str, label: str, color: str, ls: str, **kw: Any
    ) -> None:
        pts = [(n, look[(n, c, learner)][f"{m}_median"]) for n in ns if (n, c, learner) in look]
        pts = [p for p in pts if p[1]]
        if pts:
            kw.setdefault("marker", "o")
            ax.plot(*zip(*pts, strict=True), color=color, ls=ls, ms=4, label=label, **kw)

    # Top left: explored rows against n.
    for (learner, c), (label, color, ls, mk) in styles.items():
        f = fit_rows.get((learner, c), {})
        exp = f.get("explored_max_exponent")
        lab = label + (" (largest table)" if learner == "multi" else "")
        if exp is not None:
            lab += f": slope {exp:.2f} (table {f['explored_max_theory_exponent']:.2f})"
        line(ax1, learner, c, "explored_max", lab, color, ls, marker=mk)
        if learner == "multi":
            line(
                ax1,
                learner,
                c,
                "explored_sum",
                "3 agents, sum of the 3 tables",
                color,
                ":",
                mfc="none",
            )
    pts = [(n, look[(n, 3, "single")]["table_states"]) for n in ns if (n, 3, "single") in look]
    if pts:
        ax1.plot(*zip(*pts, strict=True), color="tab:red", ls="--", lw=1, label="F·(n+1)^3")
    # F (n+1): the table of one agent at c = 1 and of each of c agents at any c.
    agent = sorted(
        {(r["n"], r["table_states"]) for r in fr if r["tls"] == 1 or r["learner"] != "single"}
    )
    if agent:
        ax1.plot(
            *zip(*agent, strict=True),
            color="k",
            ls="--",
            lw=1,
            label="F·(n+1): one agent at c = 1, each of c agents",
        )
    _log_axes(ax1, ns)
    ax1.set_ylabel("Q-table rows explored at the criterion (median)")
    ax1.set_title(f"{family}: states explored against n (paper: O(n^c) vs O(n))")
    ax1.legend(fontsize=7, loc="upper left")

    # Top right: explored rows against c at fixed n.
    n_fixed = _fixed_n(rows, family)
    if n_fixed is not None:
        _explored_vs_c_panel(ax2, rows, family, n_fixed)
        ax2.set_title(f"{family}, n = {n_fixed}: states explored against c")

    # Bottom left: learning time against n (the paper's measure), as CPU seconds.
    for (learner, c), (label, color, ls, mk) in styles.items():
        f = fit_rows.get((learner, c), {})
        lab = label + (
            f" (slope {f[f'{TIME}_exponent']:.1f})" if f.get(f"{TIME}_exponent") is not None else ""
        )
        line(ax3, learner, c, TIME, lab, color, ls, marker=mk)
    _log_axes(ax3, ns)
    ax3.set_ylabel("learning CPU seconds to criterion (median)")
    ax3.set_title(f"{family}: time to criterion against n")
    ax3.legend(fontsize=7, loc="upper left")

    # Bottom right: steps = optimal episode length x steps per optimal episode.
    for c, ls, colour, mk in ((1, "-", "k", "s"), (3, "--", "tab:gray", "D")):
        pts = sorted({(r["n"], r["optimum"]) for r in fr if r["tls"] == c and r["optimum"]})
        if pts:
            f = fit_rows.get(("single", c), {})
            lab = f"optimal episode length, c = {c} (cycles)"
            if f.get("optimum_exponent") is not None:
                lab += f": slope {f['optimum_exponent']:.2f}"
            ax4.plot(*zip(*pts, strict=True), color=colour, ls=ls, marker=mk, ms=4, label=lab)
    for (learner, c), (label, color, ls, mk) in styles.items():
        f = fit_rows.get((learner, c), {})
        exp = f.get("optimal_episodes_exponent")
        lab = f"{label}: steps / optimal episode" + (
            f" (slope {exp:.2f})" if exp is not None else ""
        )
        line(ax4, learner, c, "optimal_episodes", lab, color, ls, marker=mk)
    _log_axes(ax4, ns)
    ax4.set_ylabel("cycles, or optimal episodes (median)")
    ax4.set_title(f"{family}: steps to criterion = episode length × learner's cost")
    ax4.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    _save(fig, path)
