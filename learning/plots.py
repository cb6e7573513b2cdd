"""The learning-curve PNG of ``sbc learn``, drawn with Pillow.

Drawn directly rather than with matplotlib: importing matplotlib alone takes about half
a second, more than the whole training of the 3-TL module with three agents, and a
learning curve is a simple chart. (The complexity study's plots use matplotlib.)

The chart: exact mean cycles of the greedy strategy (left axis) and its exact success
probability (right axis, 0..1) against training episodes on a logarithmic axis (the
curve's points are spaced geometrically), with the exact optimum as a dashed line.
"""

from __future__ import annotations

import io
import math
from typing import TYPE_CHECKING

from learning.trainer import CurvePoint

if TYPE_CHECKING:
    from PIL import Image

_W, _H = 760, 444
#: The legend is one row below the axis label, outside the plot box, so it never covers
#: the curve or the optimum's line (which the curve approaches from above, at the bottom).
_LEFT, _RIGHT, _TOP, _BOTTOM = 70, 70, 52, 80
_BLUE, _GREEN, _GREY, _BLACK = (31, 119, 180), (44, 160, 44), (150, 150, 150), (0, 0, 0)


def _nice_ticks(lo: float, hi: float, count: int = 6) -> list[float]:
    """Round tick values (1, 2, 5 times a power of ten) covering ``lo..hi``."""
    span = max(hi - lo, 1e-9)
    raw = span / max(count - 1, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    first = math.floor(lo / step) * step
    ticks = []
    t = first
    while t <= hi + step * 1e-9:
        if t >= lo - step * 1e-9:
            ticks.append(round(t, 10))
        t += step
    return ticks


def _log_ticks(lo: float, hi: float) -> list[float]:
    out = []
    for e in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1):
        for m in (1, 2, 5):
            v = m * 10.0**e
            if lo <= v <= hi:
                out.append(v)
    return out


def _label(v: float) -> str:
    if v >= 1e6:
        return f"{v / 1e6:g}M"
    if v >= 1e3:
        return f"{v / 1e3:g}k"
    return f"{v:g}"


def learning_curve_png(curve: list[CurvePoint], optimum: float | None, title: str = "") -> bytes:
    """PNG bytes of the learning curve (see the module doc)."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.new("RGB", (_W, _H), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default(size=13)
    small = ImageFont.load_default(size=11)
    x0, x1, y0, y1 = _LEFT, _W - _RIGHT, _TOP, _H - _BOTTOM  # plot box (y0 = top)
    # a time-objective curve is in seconds per module, the paper's in cycles
    unit = "seconds" if curve and hasattr(curve[0].evaluation, "mean_seconds") else "cycles"
    pts = [(p.episodes, getattr(p.evaluation, f"mean_{unit}"), p.evaluation.success_probability)
           for p in curve if p.episodes > 0]  # fmt: skip
    draw.text((_W / 2, 14), title or "learning curve", fill=_BLACK, font=font, anchor="mt")
    draw.rectangle([x0, y0, x1, y1], outline=_BLACK)
    if not pts:
        draw.text(((x0 + x1) / 2, (y0 + y1) / 2), "no curve points", fill=_GREY, font=font,
                  anchor="mm")  # fmt: skip
        return _png(img)
    e_lo: float
    e_hi: float
    e_lo, e_hi = min(p[0] for p in pts), max(p[0] for p in pts)
    if e_hi <= e_lo:
        e_lo, e_hi = e_lo / 2, e_hi * 2
    lx_lo, lx_hi = math.log10(e_lo), math.log10(e_hi)

    def x_of(e: float) -> float:
        return x0 + (math.log10(e) - lx_lo) / (lx_hi - lx_lo) * (x1 - x0)

    means = [m for _, m, _ in pts if math.isfinite(m)]
    if optimum is not None:
        means.append(optimum)
    c_lo, c_hi = (min(means), max(means)) if means else (0.0, 1.0)
    pad = max((c_hi - c_lo) * 0.08, 0.5)
    c_lo, c_hi = max(0.0, c_lo - pad), c_hi + pad

    def y_cycles(v: float) -> float:
        return y1 - (v - c_lo) / (c_hi - c_lo) * (y1 - y0)

    def y_prob(v: float) -> float:
        return y1 - v * (y1 - y0)

    for t in _log_ticks(e_lo, e_hi):
        x = x_of(t)
        draw.line([x, y1, x, y1 + 4], fill=_BLACK)
        draw.line([x, y0, x, y1], fill=(235, 235, 235))
        draw.text((x, y1 + 6), _label(t), fill=_BLACK, font=small, anchor="mt")
    for t in _nice_ticks(c_lo, c_hi):
        y = y_cycles(t)
        draw.line([x0 - 4, y, x0, y], fill=_BLACK)
        draw.line([x0, y, x1, y], fill=(235, 235, 235))
        draw.text((x0 - 6, y), f"{t:g}", fill=_BLUE, font=small, anchor="rm")
    for t in (0.0, 0.25, 0.5, 0.75, 1.0):
        y = y_prob(t)
        draw.line([x1, y, x1 + 4, y], fill=_BLACK)
        draw.text((x1 + 6, y), f"{t:g}", fill=_GREEN, font=small, anchor="lm")
    draw.text(((x0 + x1) / 2, y1 + 32), "training episodes (log scale)", fill=_BLACK, font=font,
              anchor="mm")  # fmt: skip
    draw.text((x0 - 60, y0 - 8), f"mean {unit}", fill=_BLUE, font=font, anchor="ls")
    draw.text((x1 + 60, y0 - 8), "success probability", fill=_GREEN, font=font, anchor="rs")
    if optimum is not None and c_lo <= optimum <= c_hi:
        y = y_cycles(optimum)
        for xs in range(int(x0), int(x1), 12):
            draw.line([xs, y, min(xs + 6, x1), y], fill=_BLACK, width=1)
    # success probability, then mean cycles on top (gaps where no episode completes)
    prob = [(x_of(e), y_prob(s)) for e, _, s in pts]
    if len(prob) > 1:
        draw.line(prob, fill=(150, 210, 150), width=2)
    run: list[tuple[float, float]] = []
    for e, m, _ in [*pts, (None, math.nan, None)]:
        if e is not None and math.isfinite(m):
            run.append((x_of(e), y_cycles(m)))
            continue
        if len(run) > 1:
            draw.line(run, fill=_BLUE, width=2)
        for x, y in run:
            draw.ellipse([x - 3, y - 3, x + 3, y + 3], fill=_BLUE)
        run = []
    legend = [(_BLUE, f"greedy strategy: mean {unit} (exact)"),
              ((150, 210, 150), "success probability (exact)")]  # fmt: skip
    if optimum is not None:
        legend.append((_BLACK, f"exact optimum {optimum:.2f}"))
    lx, ly = float(x0), _H - 16  # one row under the plot box
    for colour, text in legend:
        if colour == _BLACK:  # the optimum's line is dashed
            for xs in range(int(lx), int(lx) + 20, 8):
                draw.line([xs, ly, xs + 4, ly], fill=colour, width=2)
        else:
            draw.line([lx, ly, lx + 20, ly], fill=colour, width=3)
        draw.text((lx + 26, ly), text, fill=_BLACK, font=small, anchor="lm")
        lx += 26 + draw.textlength(text, font=small) + 24
    return _png(img)


def plot_box() -> tuple[int, int, int, int]:
    """The learning curve's plot box in pixels: ``(left, right, top, bottom)``."""
    return _LEFT, _W - _RIGHT, _TOP, _H - _BOTTOM


def _png(img: Image.Image) -> bytes:
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    return buf.getvalue()
