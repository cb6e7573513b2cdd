"""PNG plots of learning curves (matplotlib, headless Agg backend)."""

from __future__ import annotations

import io
from pathlib import Path

from learning.trainer import CurvePoint
from sbc.atomic import atomic_write_with


def plot_learning_curve(
    curve: list[CurvePoint], optimum: float | None, path: str | Path, title: str = ""
) -> None:
    """Write :func:`learning_curve_png` to ``path`` atomically."""
    png = learning_curve_png(curve, optimum, title)
    atomic_write_with(path, lambda fh: fh.write(png))


def learning_curve_png(curve: list[CurvePoint], optimum: float | None, title: str = "") -> bytes:
    """PNG of the exact mean cycles (and success probability) of the greedy strategy
    against training episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    eps = [p.episodes for p in curve]
    cyc = [p.evaluation.mean_cycles for p in curve]
    succ = [p.evaluation.success_probability for p in curve]
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    ax.plot(eps, cyc, marker="o", ms=3, label="greedy strategy: mean cycles (exact)")
    if optimum is not None:
        ax.axhline(optimum, color="k", ls="--", lw=1, label=f"exact optimum {optimum:.2f}")
    ax.set_xlabel("training episodes")
    ax.set_ylabel("mean cycles to completion")
    ax2 = ax.twinx()
    ax2.plot(eps, succ, color="tab:green", alpha=0.5, label="success probability (exact)")
    ax2.set_ylim(-0.02, 1.05)
    ax2.set_ylabel("success probability")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="upper right", fontsize=8)
    ax.set_title(title or "learning curve")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()
