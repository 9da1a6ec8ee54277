"""Inline SVG for the report: line charts, the φ(g(p)) map and the stick-figure animation.

Hand-written SVG (no plotting library, no external assets): every element carries its data, so
a page prints, scales and can be checked by a test for what it shows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from html import escape
from typing import TypeAlias

import numpy as np

Values: TypeAlias = Sequence[float] | np.ndarray
"""A chart's coordinates: numbers or a 1-D array of them."""

OKABE_ITO = {"black": "#000000", "orange": "#E69F00", "sky_blue": "#56B4E9", "bluish_green": "#009E73",
             "yellow": "#F0E442", "blue": "#0072B2", "vermillion": "#D55E00", "reddish_purple": "#CC79A7"}
"""Okabe & Ito (2008): told apart with the common colour-vision deficiencies."""


def colour_words(colour: str) -> str:
    """'reddish purple' for OKABE_ITO's #CC79A7: what the report's notes call a colour."""
    return next(k for k, v in OKABE_ITO.items() if v == colour).replace("_", " ")


@dataclass(frozen=True)
class Style:
    """How one outcome is drawn: colour, dash pattern (SVG stroke-dasharray; "" solid) and width,
    so that a greyscale copy keeps the outcomes apart."""

    colour: str
    dash: str
    width: float
    short: str
    """The in-chart legend's word."""


STYLES = {"preop": Style(OKABE_ITO["orange"], "6 3", 1.8, "today (model)"),
          "nominal": Style(OKABE_ITO["blue"], "", 1.8, "as planned"),
          "worst": Style(OKABE_ITO["reddish_purple"], "1.5 2.5", 2.2, "worst case"),
          "best": Style(OKABE_ITO["bluish_green"], "7 2 1.5 2", 1.8, "best treatment"),
          "calibrated": Style(OKABE_ITO["sky_blue"], "10 3", 1.8, "calibrated model"),
          "measured": Style(OKABE_ITO["black"], "", 2.4, "measured")}
LIMB_COLOURS = {"left": OKABE_ITO["vermillion"], "right": OKABE_ITO["bluish_green"], "trunk": "#444444"}
"""The gait-lab habit: left red, right green; the trunk dark grey."""
NORMAL_FILL = "#d4d4d4"
INK = OKABE_ITO["black"]
"""Axes, ground lines, arrows, the markers' rims, dark labels."""
PAPER = "#ffffff"
"""A missing value's cell, light labels, the plan's marker."""
GRID, FRAME, OUTLINE = "#eeeeee", "#bbbbbb", "#333333"
"""The charts' grid lines, their frames, and the outlines on the heat map."""
NORMAL_MEAN = "#8c8c8c"
"""The normal band's mean and the normal events (clinical.py), and the clinical verdict's edge."""
CHANGE_COLOURS = {"improves": "#005a8c", "worsens": "#a33c00"}
"""Table cells that move towards or away from normal: the palette's blue and vermillion darkened
to a text contrast of at least 4.5 : 1 on white."""
_VIRIDIS = ((0.0, (68, 1, 84)), (0.25, (59, 82, 139)), (0.5, (33, 145, 140)), (0.75, (94, 201, 98)),
            (1.0, (253, 231, 37)))


def _f(v: float) -> str:
    return f"{v:.2f}".rstrip("0").rstrip(".")


def nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """About ``n`` round tick values covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return []
    if hi - lo < 1e-12:
        lo, hi = lo - 1.0, hi + 1.0
    raw = (hi - lo) / max(n - 1, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first = math.floor(lo / step) * step
    return [first + i * step for i in range(int(math.ceil((hi - first) / step)) + 1)]


def _label(v: float) -> str:
    return f"{v:.3g}".replace("-", "\u2212") if abs(v) >= 1e-9 else "0"


@dataclass(frozen=True)
class Series:
    label: str
    x: Values
    y: Values
    colour: str
    dash: str = ""
    width: float = 1.6

    @classmethod
    def styled(cls, label: str, x: Values, y: Values, style: Style) -> Series:
        return cls(label, x, y, style.colour, style.dash, style.width)


@dataclass(frozen=True)
class Band:
    """A normative corridor: mean ± 1 SD over x."""

    label: str
    x: Values
    mean: Values
    sd: Values


@dataclass(frozen=True)
class VLine:
    """A vertical event line (foot off), drawn in its outcome's colour and dash."""

    x: float
    label: str
    colour: str
    dash: str = ""


def line_chart(title: str, series: Sequence[Series], x_label: str, y_label: str,
               width: int = 340, height: int = 210, bands: Sequence[Band] = (), vlines: Sequence[VLine] = (),
               legend: bool = False) -> str:
    """One chart: the series as polylines (a jump in x repeated twice is drawn as a step), normative
    bands beneath them, event lines, and (``legend``) a legend inside the chart, so that every
    printed chart carries its own."""
    rows = 0
    if legend:
        items = len(series) + len(bands)
        rows = (items + 1) // 2
    left, right, top, bottom = 48, 10, 24, 36 + 13 * rows
    height += 13 * rows
    pw, ph = width - left - right, height - top - bottom
    xs = np.concatenate([np.asarray(s.x, float) for s in series] + [np.asarray(b.x, float) for b in bands]) \
        if series or bands else np.zeros(1)
    ys = np.concatenate([np.asarray(s.y, float) for s in series]
                        + [np.asarray(b.mean, float) + k * np.asarray(b.sd, float) for b in bands for k in (-1, 1)]) \
        if series or bands else np.zeros(1)
    ys = ys[np.isfinite(ys)]
    xt = nice_ticks(float(xs.min()), float(xs.max()))
    yt = nice_ticks(float(ys.min()) if ys.size else 0.0, float(ys.max()) if ys.size else 1.0)
    x0, x1, y0, y1 = xt[0], xt[-1], yt[0], yt[-1]

    def px(v: float) -> float:
        return left + (v - x0) / (x1 - x0) * pw

    def py(v: float) -> float:
        return top + ph - (v - y0) / (y1 - y0) * ph

    out = [f'<svg class="chart" xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {height}" '
           f'role="img" aria-label="{escape(title)}">',
           f'<title>{escape(title)}</title>',
           f'<text x="{left}" y="15" class="ct">{escape(title)}</text>',
           f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="{FRAME}"/>']
    for b in bands:
        m, sd = np.asarray(b.mean, float), np.asarray(b.sd, float)
        upper = [f"{_f(px(a))},{_f(py(v))}" for a, v in zip(b.x, m + sd, strict=True)]
        lower = [f"{_f(px(a))},{_f(py(v))}" for a, v in zip(b.x, m - sd, strict=True)]
        out.append(f'<polygon class="band" data-label="{escape(b.label)}" points="{" ".join(upper + lower[::-1])}" '
                   f'fill="{NORMAL_FILL}" stroke="none"/>')
        mean = " ".join(f"{_f(px(a))},{_f(py(v))}" for a, v in zip(b.x, m, strict=True))
        out.append(f'<polyline class="band-mean" points="{mean}" fill="none" stroke="{NORMAL_MEAN}" '
                   'stroke-width="0.8"/>')
    for v in xt:
        out.append(f'<line x1="{_f(px(v))}" x2="{_f(px(v))}" y1="{top}" y2="{top + ph}" stroke="{GRID}"/>'
                   f'<text x="{_f(px(v))}" y="{top + ph + 13}" class="tk" text-anchor="middle">{_label(v)}</text>')
    for v in yt:
        out.append(f'<line x1="{left}" x2="{left + pw}" y1="{_f(py(v))}" y2="{_f(py(v))}" stroke="{GRID}"/>'
                   f'<text x="{left - 4}" y="{_f(py(v) + 3)}" class="tk" text-anchor="end">{_label(v)}</text>')
    out.append(f'<text x="{left + pw / 2}" y="{top + ph + 27}" class="al" '
               f'text-anchor="middle">{escape(x_label)}</text>')
    out.append(f'<text transform="translate(11 {top + ph / 2}) rotate(-90)" class="al" '
               f'text-anchor="middle">{escape(y_label)}</text>')
    for vl in vlines:
        out.append(f'<line class="event" data-label="{escape(vl.label)}" x1="{_f(px(vl.x))}" x2="{_f(px(vl.x))}" '
                   f'y1="{top}" y2="{top + ph}" stroke="{vl.colour}" stroke-width="1" stroke-dasharray="{vl.dash}"/>')
    for s in series:
        pts = " ".join(f"{_f(px(a))},{_f(py(b))}" for a, b in zip(s.x, s.y, strict=True) if math.isfinite(b))
        dash = f' stroke-dasharray="{s.dash}"' if s.dash else ""
        out.append(f'<polyline class="series" data-label="{escape(s.label)}" data-n="{len(s.x)}" points="{pts}" '
                   f'fill="none" stroke="{s.colour}" stroke-width="{s.width:g}"{dash}/>')
    if legend:
        entries = [(s.label, s.colour, s.dash, s.width) for s in series] + \
                  [(b.label, NORMAL_FILL, "", 8.0) for b in bands]
        col_w = (width - left + 30) / 2
        for i, (label, c, dash, w) in enumerate(entries):
            lx, ly = left - 30 + (i % 2) * col_w, top + ph + 40 + 13 * (i // 2)
            d = f' stroke-dasharray="{dash}"' if dash else ""
            out.append(f'<g class="legend-item"><line x1="{_f(lx)}" x2="{_f(lx + 20)}" y1="{_f(ly - 3)}" '
                       f'y2="{_f(ly - 3)}" stroke="{c}" stroke-width="{w:g}"{d}/>'
                       f'<text x="{_f(lx + 24)}" y="{_f(ly)}" class="tk">{escape(label)}</text></g>')
    out.append("</svg>")
    return "".join(out)


def colour(t: float) -> str:
    """Viridis at t ∈ [0, 1] (perceptually even, readable in grey when printed)."""
    t = min(max(t, 0.0), 1.0)
    for (a, ca), (b, cb) in zip(_VIRIDIS, _VIRIDIS[1:], strict=False):
        if t <= b:
            w = (t - a) / (b - a)
            return "#" + "".join(f"{round(u + w * (v - u)):02x}" for u, v in zip(ca, cb, strict=True))
    return "#" + "".join(f"{v:02x}" for v in _VIRIDIS[-1][1])


@dataclass(frozen=True)
class Marker:
    label: str
    p: Sequence[float]
    shape: str
    """'circle', 'cross' or 'square'."""
    colour: str


def phi_map(title: str, axes: tuple[str, str], box: Sequence[Sequence[float]], points: Sequence[Sequence[float]],
            values: Sequence[float], markers: Sequence[Marker], grid: bool, value_label: str,
            size: int = 360, reference: tuple[str, float] | None = None) -> str:
    """φ over a 2-D Ω_p: a heat map of grid cells (``grid``) or coloured dots (BOBYQA's points).
    The colour bar also covers ``reference`` (today's value), marked on it; the axes reach beyond
    Ω_p so that no marker sits on the frame."""
    left, top, pw = 56, 26, size
    width, height = left + pw + 120, top + pw + 44
    (ax0, ax1), (ay0, ay1) = box
    xs, ys = sorted({p[0] for p in points}), sorted({p[1] for p in points})
    cells = grid and len(xs) > 1 and len(ys) > 1
    if cells:  # each grid point is the centre of its cell: the axes reach half a cell beyond Ω_p
        cw, chh = xs[1] - xs[0], ys[1] - ys[0]
        ax0, ax1, ay0, ay1 = xs[0] - cw / 2, xs[-1] + cw / 2, ys[0] - chh / 2, ys[-1] + chh / 2
    else:
        px_, py_ = 0.07 * ((ax1 - ax0) or 1.0), 0.07 * ((ay1 - ay0) or 1.0)
        ax0, ax1, ay0, ay1 = ax0 - px_, ax1 + px_, ay0 - py_, ay1 + py_
    vals = np.asarray(values, float)
    finite = vals[np.isfinite(vals)]
    if reference is not None and math.isfinite(reference[1]):
        finite = np.append(finite, reference[1])
    vlo, vhi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    span = vhi - vlo if vhi > vlo else 1.0

    def px(v: float) -> float:
        return left + (v - ax0) / ((ax1 - ax0) or 1.0) * pw

    def py(v: float) -> float:
        return top + pw - (v - ay0) / ((ay1 - ay0) or 1.0) * pw

    out = [f'<svg class="map" xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {height}" role="img" '
           f'aria-label="{escape(title)}"><title>{escape(title)}</title>',
           f'<text x="{left}" y="16" class="ct">{escape(title)}</text>']
    for p, v in zip(points, vals, strict=True):
        fill = colour((v - vlo) / span) if math.isfinite(v) else PAPER
        if cells:
            w, h = cw / (ax1 - ax0) * pw, chh / (ay1 - ay0) * pw
            out.append(f'<rect class="cell" data-p="{_f(p[0])},{_f(p[1])}" data-value="{v:.6g}" '
                       f'x="{_f(px(p[0]) - w / 2)}" y="{_f(py(p[1]) - h / 2)}" width="{_f(w)}" height="{_f(h)}" '
                       f'fill="{fill}"/>')
            text = PAPER if math.isfinite(v) and (v - vlo) / span < 0.55 else INK
            out.append(f'<text x="{_f(px(p[0]))}" y="{_f(py(p[1]) + 4)}" class="tk" text-anchor="middle" '
                       f'style="fill:{text}">{v:.3g}</text>')  # a style: the page's .tk rule overrides fill=
        else:
            out.append(f'<circle class="cell" data-p="{_f(p[0])},{_f(p[1])}" data-value="{v:.6g}" '
                       f'cx="{_f(px(p[0]))}" cy="{_f(py(p[1]))}" r="6" fill="{fill}" stroke="{OUTLINE}"/>')
    (bx0, bx1), (by0, by1) = box
    out.append(f'<rect class="frame" x="{left}" y="{top}" width="{pw}" height="{pw}" fill="none" stroke="{FRAME}"/>')
    out.append(f'<rect class="box" x="{_f(px(bx0))}" y="{_f(py(by1))}" width="{_f(px(bx1) - px(bx0))}" '
               f'height="{_f(py(by0) - py(by1))}" fill="none" stroke="{OUTLINE}" stroke-dasharray="4"/>')
    for v in nice_ticks(ax0, ax1):
        if ax0 - 1e-9 <= v <= ax1 + 1e-9:
            out.append(f'<text x="{_f(px(v))}" y="{top + pw + 14}" class="tk" text-anchor="middle">{_label(v)}</text>')
    for v in nice_ticks(ay0, ay1):
        if ay0 - 1e-9 <= v <= ay1 + 1e-9:
            out.append(f'<text x="{left - 4}" y="{_f(py(v) + 3)}" class="tk" text-anchor="end">{_label(v)}</text>')
    out.append(f'<text x="{left + pw / 2}" y="{height - 6}" class="al" text-anchor="middle">{escape(axes[0])}</text>')
    out.append(f'<text transform="translate(12 {top + pw / 2}) rotate(-90)" class="al" '
               f'text-anchor="middle">{escape(axes[1])}</text>')
    for m in markers:
        x, y = px(m.p[0]), py(m.p[1])
        if m.shape == "cross":
            shape = (f'<path d="M{_f(x - 7)},{_f(y - 7)}L{_f(x + 7)},{_f(y + 7)}M{_f(x - 7)},{_f(y + 7)}'
                     f'L{_f(x + 7)},{_f(y - 7)}" stroke="{m.colour}" stroke-width="3"/>')
        elif m.shape == "square":
            shape = f'<rect x="{_f(x - 6)}" y="{_f(y - 6)}" width="12" height="12" fill="none" ' \
                    f'stroke="{m.colour}" stroke-width="2.5"/>'
        else:
            shape = (f'<circle cx="{_f(x)}" cy="{_f(y)}" r="7" fill="none" stroke="{INK}" stroke-width="4.5"/>'
                     f'<circle cx="{_f(x)}" cy="{_f(y)}" r="7" fill="none" stroke="{m.colour}" stroke-width="2"/>')
        out.append(f'<g class="marker" data-label="{escape(m.label)}">{shape}</g>')
    # colour bar
    bx = left + pw + 20
    for i in range(20):
        out.append(f'<rect x="{bx}" y="{_f(top + pw * (1 - (i + 1) / 20))}" width="14" height="{_f(pw / 20 + 0.5)}" '
                   f'fill="{colour((i + 0.5) / 20)}"/>')
    out.append(f'<text x="{bx + 18}" y="{top + 8}" class="tk">{vhi:.3g}</text>'
               f'<text x="{bx + 18}" y="{top + pw}" class="tk">{vlo:.3g}</text>'
               f'<text transform="translate({bx + 30} {top + pw / 2}) rotate(90)" class="al" '
               f'text-anchor="middle">{escape(value_label)}</text>')
    if reference is not None and math.isfinite(reference[1]):
        ry = top + pw * (1 - (reference[1] - vlo) / span)
        out.append(f'<g class="reference" data-value="{reference[1]:.6g}"><line x1="{bx - 4}" x2="{bx + 18}" '
                   f'y1="{_f(ry)}" y2="{_f(ry)}" stroke="{INK}" stroke-width="2"/>'
                   f'<text x="{bx + 52}" y="{_f(ry + 3)}" class="tk">{escape(reference[0])}</text></g>')
    out.append("</svg>")
    return "".join(out)


@dataclass(frozen=True)
class Walker:
    """One outcome's gait cycle for the animation: frames of the 6 joint points (n, 6, 2) in m,
    evenly spaced over its cycle."""

    label: str
    duration_s: float
    points: np.ndarray


@dataclass(frozen=True)
class Snapshot:
    """One outcome at the right leg's gait events: ``points`` (len(events), 6, 2) in m."""

    label: str
    events: tuple[str, ...]
    points: np.ndarray


def _poly(pts: np.ndarray, x0: float, scale: float, ground: float) -> str:
    return " ".join(f"{_f((p[0] - x0) * scale)},{_f(ground - p[1] * scale)}" for p in pts)


_LIMBS = (("trunk", (0, 5), LIMB_COLOURS["trunk"]), ("left", (0, 1, 2), LIMB_COLOURS["left"]),
          ("right", (0, 3, 4), LIMB_COLOURS["right"]))


def _arrow(x: float, y: float, length: float) -> str:
    return (f'<g class="direction"><line x1="{_f(x)}" x2="{_f(x + length)}" y1="{_f(y)}" y2="{_f(y)}" stroke="{INK}" '
            f'stroke-width="1.2"/><path d="M{_f(x + length)},{_f(y)}l-6,-3.5v7z" fill="{INK}"/>'
            f'<text x="{_f(x)}" y="{_f(y - 5)}" class="tk">walking direction</text></g>')


def stick_animation(walkers: Sequence[Walker], panel_m: float = 1.7, scale: float = 120.0,
                    clock_s: float = 1.5) -> str:
    """Fig. 7.12 side by side: each outcome walks one cycle (SMIL animation, repeating) on one
    shared normalised clock — every figure takes ``clock_s`` per cycle, so that the same phase
    of the cycle shows at the same moment; the real duration is written under each."""
    pw, h = panel_m * scale, 1.75 * scale
    ground = h - 16
    out = [f'<svg class="walkers" xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {_f(pw * len(walkers))} '
           f'{_f(h + 22)}" style="max-width:{320 * len(walkers)}px" role="img" '
           f'aria-label="stick figures of one gait cycle per outcome">'
           f'<title>One gait cycle per outcome</title>']
    for i, w in enumerate(walkers):
        x0 = float(w.points[0, 0, 0]) - 0.35
        out.append(f'<g class="walker" data-label="{escape(w.label)}" data-frames="{len(w.points)}" '
                   f'transform="translate({_f(i * pw)} 0)">')
        out.append(f'<line x1="4" x2="{_f(pw - 4)}" y1="{_f(ground)}" y2="{_f(ground)}" stroke="{INK}" '
                   f'stroke-width="1.5"/>')
        out.append(_arrow(10, 18, 60))
        out.append(f'<text x="{_f(pw / 2)}" y="{_f(h + 4)}" class="al" text-anchor="middle">{escape(w.label)}'
                   f'<tspan x="{_f(pw / 2)}" dy="13">{w.duration_s:.2f} s per cycle</tspan></text>')
        for name, idx, c in _LIMBS:
            frames = [_poly(w.points[k, list(idx)], x0, scale, ground) for k in range(len(w.points))]
            frames.append(frames[0])
            out.append(f'<polyline class="limb-{name}" points="{frames[0]}" fill="none" stroke="{c}" '
                       f'stroke-width="4" stroke-linecap="round" stroke-linejoin="round">'
                       f'<animate attributeName="points" dur="{clock_s:.3f}s" repeatCount="indefinite" '
                       f'calcMode="linear" values="{";".join(frames)}"/></polyline>')
        out.append("</g>")
    out.append("</svg>")
    return "".join(out)


def stick_snapshots(shots: Sequence[Snapshot], scale: float = 80.0) -> str:
    """The printed frames: one row per outcome, one figure per gait event, each on its own ground
    line and labelled, the walking direction marked."""
    n = max((len(s.events) for s in shots), default=0)
    cell_w, row_h, label_w = 1.45 * scale, 1.95 * scale, 100.0
    width, height = label_w + n * cell_w, 30 + len(shots) * row_h
    out = [f'<svg class="snapshots" xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {_f(width)} {_f(height)}" '
           f'role="img" aria-label="stick figures at the gait events"><title>The gait events of each outcome</title>',
           _arrow(label_w, 22, 70)]
    for r, shot in enumerate(shots):
        ground = 30 + (r + 1) * row_h - 22
        out.append(f'<g class="snapshot-row" data-label="{escape(shot.label)}" data-frames="{len(shot.points)}">'
                   f'<text x="4" y="{_f(ground - row_h / 2)}" class="al">{escape(shot.label)}</text>')
        for k, event in enumerate(shot.events):
            cx = label_w + k * cell_w
            pts = shot.points[k]
            x0 = float(pts[0, 0]) - 0.5 * cell_w / scale
            out.append(f'<g class="frame" data-event="{escape(event)}" transform="translate({_f(cx)} 0)">'
                       f'<line x1="3" x2="{_f(cell_w - 3)}" y1="{_f(ground)}" y2="{_f(ground)}" stroke="{INK}"/>')
            for name, idx, c in _LIMBS:
                out.append(f'<polyline class="limb-{name}" points="{_poly(pts[list(idx)], x0, scale, ground)}" '
                           f'fill="none" stroke="{c}" stroke-width="3" stroke-linecap="round" '
                           f'stroke-linejoin="round"/>')
            out.append(f'<text x="{_f(cell_w / 2)}" y="{_f(ground + 14)}" class="tk" '
                       f'text-anchor="middle">{escape(event)}</text></g>')
        out.append("</g>")
    out.append("</svg>")
    return "".join(out)
