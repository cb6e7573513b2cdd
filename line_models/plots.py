"""Pictures of line runs: buffer level and robot state over time, and a Gantt strip.

One PNG holds one row per run (strategy): the upstream buffer's level over the whole
run, the robot's busy share per ten-minute window over the whole run, and the robot's
tasks over the first ``gantt_minutes`` (a bar per Pick&Place coloured by its TL, the
``stop`` grey, module completions as ticks). Drawn with matplotlib's Agg backend (no
display); returned as bytes so the caller writes them with ``sbc.kernel.atomic``.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

import numpy as np

from line_models.sim import Line

#: Window of the robot's busy share [s].
BUSY_WINDOW_S = 600.0


def _busy_share(line: Line, horizon_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Robot busy share per :data:`BUSY_WINDOW_S` window (window starts, shares)."""
    edges = np.arange(0.0, horizon_s + BUSY_WINDOW_S, BUSY_WINDOW_S)
    busy = np.zeros(len(edges) - 1)
    for t in line.tasks:
        lo = np.searchsorted(edges, t.start_s, side="right") - 1
        hi = np.searchsorted(edges, t.end_s, side="right") - 1
        for k in range(max(lo, 0), min(hi, len(busy) - 1) + 1):
            busy[k] += max(0.0, min(t.end_s, edges[k + 1]) - max(t.start_s, edges[k]))
    width = np.diff(edges)
    return edges[:-1], busy / width


def _buffer_panel(ax: Any, line: Line, hours: float) -> None:
    """The upstream buffer's level over the run, drawn over its capacity line; a run
    whose buffer never held a part says so (and why, for the paper's feed)."""
    cap = line.buffer.capacity
    ax.set_xlim(0, hours)
    ax.set_ylim(-0.3, max(1, cap, line.buffer.max_level) + 0.5)
    ax.axhline(cap, color="#d62728", linestyle="--", linewidth=0.8, zorder=2, label="capacity")
    if line.buffer.max_level == 0:
        why = (
            "the paper's feed puts each part\nstraight onto TL 1"
            if line.config.arrivals.process == "uniform"
            else "every part went\nstraight onto TL 1"
        )
        ax.text(hours / 2, cap / 2, f"buffer never used:\n{why}", ha="center", va="center",
                fontsize=9, color="#444444")  # fmt: skip
        return
    hist = line.buffer.history or [(0.0, 0)]
    ts = [t / 3600.0 for t, _ in hist] + [hours]
    levels = [lv for _, lv in hist] + [hist[-1][1]]
    # Above the capacity line (a full buffer stays visible), thicker and darker.
    ax.step(ts, levels, where="post", color="#1f3b73", linewidth=1.4, zorder=3, label="level")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)


def _task_legend(ax: Any, tls: int, colours: Sequence[str]) -> None:
    """What the colours of the task strip mean: the TL of each Pick&Place, stop."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = [
        Patch(color=colours[(k - 1) % len(colours)], label=f"TL {k}") for k in range(1, tls + 1)
    ]
    handles.append(Patch(color="#999999", label="stop"))
    handles.append(Line2D([], [], color="black", linewidth=0.8, label="module done"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 1.22), ncol=len(handles),
              fontsize=7, frameon=False, handlelength=1.2)  # fmt: skip


def line_png(runs: Sequence[tuple[str, Line]], hours: float, title: str = "") -> bytes:
    """PNG bytes of the runs ``(label, line)`` (each run with ``record=True``)."""
    fig = line_figure(runs, hours, title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def line_figure(runs: Sequence[tuple[str, Line]], hours: float, title: str = "") -> Any:
    """The matplotlib figure :func:`line_png` draws (one row of three panels per run)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    horizon = float(hours) * 3600.0
    rows = max(1, len(runs))
    fig = Figure(figsize=(15, 2.6 * rows + 0.6), dpi=80)
    axes = fig.subplots(rows, 3, squeeze=False, gridspec_kw={"width_ratios": [1, 1, 1.6]})
    colours = (
        "#1f77b4",
        "#ff7f0e",
        "#2ca02c",
        "#d62728",
        "#9467bd",
        "#8c564b",
        "#e377c2",
        "#17becf",
    )
    for r, (label, line) in enumerate(runs):
        ax_buf, ax_busy, ax_gantt = axes[r]
        _buffer_panel(ax_buf, line, hours)
        ax_buf.set_ylabel(f"{label}\nbuffer level")
        starts, share = _busy_share(line, horizon)
        ax_busy.bar(starts / 3600.0, share, width=BUSY_WINDOW_S / 3600.0, align="edge",
                    color="#1f77b4", edgecolor="none")  # fmt: skip
        ax_busy.set_xlim(0, hours)
        ax_busy.set_ylim(0, 1)
        ax_busy.set_ylabel("robot busy share")
        window = line.config.gantt_minutes * 60.0
        for t in line.tasks:
            if t.start_s >= window:
                break
            colour = "#999999" if t.kind == "stop" else colours[(t.tl - 1) % len(colours)]
            ax_gantt.broken_barh([(t.start_s, t.end_s - t.start_s)], (0.1, 0.8), color=colour)
            if t.kind == "pick_place" and t.end_s - t.start_s > window / 120:
                ax_gantt.text((t.start_s + t.end_s) / 2, 0.5, str(t.part), ha="center",
                              va="center", fontsize=7, color="white")  # fmt: skip
        for done in line.count.completions_s:
            if done < window:
                ax_gantt.axvline(done, color="black", linewidth=0.8, ymax=0.1)
        ax_gantt.set_xlim(0, window)
        ax_gantt.set_ylim(0, 1)
        ax_gantt.set_yticks([])
        ax_gantt.set_ylabel("tasks")
        if r == 0:
            _task_legend(ax_gantt, line.c, colours)
        if r == rows - 1:
            ax_buf.set_xlabel("simulated hours")
            ax_busy.set_xlabel("simulated hours")
            ax_gantt.set_xlabel("simulated seconds")
    fig.suptitle((title or "line runs") + "   [tasks: number = part]")
    fig.tight_layout()
    return fig
