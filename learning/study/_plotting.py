"""What the plots of the complexity study (:mod:`learning.study.plots`) share: the
headless matplotlib, atomic PNG writes, log axes, colours, the median series with their
min–max bars, and the n of a family's against-c plot.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from learning.study.grid import PAPER_N
from sbc.kernel.atomic import atomic_write_with


def _plt():  # noqa: ANN202
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> None:
    atomic_write_with(path, lambda fh: fig.savefig(fh, format="png"))
    _plt().close(fig)


def _log_axes(ax: Any, ns: list[int], label: str = "parts n") -> None:
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(ns)
    ax.set_xticklabels([str(n) for n in ns])
    ax.minorticks_off()
    ax.set_xlabel(label)
    ax.grid(alpha=0.3, which="both")


def _color(plt: Any, k: int, count: int, cmap: str = "viridis") -> Any:
    return plt.get_cmap(cmap)(k / max(1, count - 1) * 0.9)


def _series(rows: list[dict[str, Any]], m: str, **match: Any) -> list[dict[str, Any]]:
    """Rows matching ``match`` whose median of ``m`` exists, by n then c."""
    rs = [r for r in rows if all(r[k] == v for k, v in match.items()) and r[f"{m}_median"]]
    return sorted(rs, key=lambda r: (r["n"], r["tls"]))


def _errorbar(ax: Any, xs: list[int], rs: list[dict[str, Any]], m: str, **kw: Any) -> None:
    med = [r[f"{m}_median"] for r in rs]
    lo = [r[f"{m}_median"] - r[f"{m}_min"] for r in rs]
    hi = [r[f"{m}_max"] - r[f"{m}_median"] for r in rs]
    ax.errorbar(xs, med, yerr=[lo, hi], capsize=3, **kw)


def _fixed_n(rows: list[dict[str, Any]], family: str) -> int | None:
    """The n of a family's against-c plot: the paper's n = 8 if run, else the largest n
    with the most c values."""
    ns = sorted({r["n"] for r in rows if r["family"] == family})
    if not ns:
        return None
    if PAPER_N in ns:
        return PAPER_N
    return max(
        ns, key=lambda n: (len({r["tls"] for r in rows if (r["family"], r["n"]) == (family, n)}), n)
    )
