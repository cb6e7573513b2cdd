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


def line_png(runs: Sequence[tuple[str, Line]], hours: float, title: str = "") -> bytes:
    """PNG bytes of the runs ``(label, line)`` (each run with ``record=True``)."""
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
        hist = line.buffer.history or [(0.0, 0)]
        ts = [t / 3600.0 for t, _ in hist] + [hours]
        levels = [lv for _, lv in hist] + [hist[-1][1]]
        ax_buf.step(ts, levels, where="post", color="#444444", linewidth=0.8)
        ax_buf.axhline(line.buffer.capacity, color="#d62728", linestyle="--", linewidth=0.8)
        ax_buf.set_xlim(0, hours)
        ax_buf.set_ylim(-0.3, max(1, line.buffer.capacity, line.buffer.max_level) + 0.5)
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
        if r == rows - 1:
            ax_buf.set_xlabel("simulated hours")
            ax_busy.set_xlabel("simulated hours")
            ax_gantt.set_xlabel("simulated seconds")
    fig.suptitle(
        (title or "line runs") + "   [tasks: colour = TL of the Pick&Place, grey = stop, "
        "number = part, black tick = module done]"
    )
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()
