"""The pictures of the calibration report, drawn from a calibration's numbers.

- :func:`bar_chart_image`: per-view (per-pair, per-camera) reprojection RMS as horizontal
  bars, with reference lines (the median, the rejection limits) and rejected rows in red;
- :func:`coverage_image`: every detected corner over the image frame, one colour per view,
  the board outlines and the shaded cells of the coverage grid the board reached;
- :func:`residual_vectors_image`: residual vectors (projected minus detected) at the detected
  points, scaled up by a stated factor (:func:`arrow_factor`), with a scale bar;
- :func:`residual_scatter_image`: the residuals (dx, dy) as dots around the origin, with the
  RMS circle.

Every picture is an (h, w, 3) uint8 RGB array; :mod:`meshwright.report.calibration_report`
saves them and places them on the page. Positions are image pixels with (0, 0) the centre of
the top-left pixel.

Hand-written: the pictures are drawn with OpenCV primitives (``cv2.line``,
``cv2.arrowedLine``, ``cv2.putText``) on numpy arrays; a plotting library is not a
dependency, and these few charts need only lines, dots and text.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

Colour = tuple[int, int, int]

_FONT = cv2.FONT_HERSHEY_SIMPLEX
_INK: Colour = (40, 40, 40)
GREY: Colour = (150, 150, 150)
_LIGHT: Colour = (225, 225, 225)
RED: Colour = (210, 40, 40)
LEFT: Colour = (40, 110, 220)
"""The left camera's (or the main series') colour."""
RIGHT: Colour = (235, 130, 20)
"""The right camera's colour."""
_COVERED: Colour = (222, 242, 222)
_MAX_CANVAS = (760, 570)


# -- drawing helpers --------------------------------------------------------------------------
def view_colours(n: int) -> list[Colour]:
    """``n`` distinct RGB colours (hues spread by the golden ratio, saturated, mid-bright)."""
    hues = (np.arange(max(n, 0)) * 0.618034) % 1.0
    hsv = np.stack([hues * 180, np.full(n, 200), np.full(n, 200)], axis=1).astype(np.uint8)
    rgb = cv2.cvtColor(hsv.reshape(-1, 1, 3), cv2.COLOR_HSV2RGB).reshape(-1, 3)
    return [(int(r), int(g), int(b)) for r, g, b in rgb]


def _canvas(width: int, height: int) -> np.ndarray:
    return np.full((int(height), int(width), 3), 255, dtype=np.uint8)


def _text(
    img: np.ndarray,
    text: str,
    org: tuple[float, float],
    *,
    scale: float = 0.42,
    colour: Colour = _INK,
    align: str = "left",
) -> None:
    (tw, _th), _ = cv2.getTextSize(text, _FONT, scale, 1)
    x, y = org
    if align == "right":
        x -= tw
    elif align == "centre":
        x -= tw / 2
    cv2.putText(img, text, (round(x), round(y)), _FONT, scale, colour, 1, cv2.LINE_AA)


def _text_width(text: str, scale: float = 0.42) -> int:
    return int(cv2.getTextSize(text, _FONT, scale, 1)[0][0])


def nice_step(span: float, ticks: int = 5) -> float:
    """A 1, 2 or 5 x 10^k step that divides ``span`` into about ``ticks`` parts."""
    if not math.isfinite(span) or span <= 0:
        return 1.0
    raw = span / ticks
    mag = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if raw <= m * mag:
            return m * mag
    return 10.0 * mag  # pragma: no cover - the loop always returns


def nice_below(value: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above ``value`` (> 0)."""
    if not math.isfinite(value) or value <= 0:
        return 1.0
    mag = 10.0 ** math.floor(math.log10(value))
    for m in (5.0, 2.0, 1.0):
        if m * mag <= value:
            return m * mag
    return mag  # pragma: no cover


def _number(value: float) -> str:
    text = f"{value:.4g}"
    return "0" if text == "-0" else text


def ticks(lo: float, hi: float, step: float) -> list[float]:
    """The multiples of ``step`` in [lo, hi] (computed from integers: no drift)."""
    first = math.ceil(lo / step - 1e-9)
    last = math.floor(hi / step + 1e-9)
    return [i * step for i in range(first, last + 1)]


def _dashed_vline(img: np.ndarray, x: int, y0: int, y1: int, colour: Colour) -> None:
    for y in range(y0, y1, 8):
        cv2.line(img, (x, y), (x, min(y + 4, y1)), colour, 1, cv2.LINE_AA)


def bar_chart_image(
    labels: Sequence[str],
    series: Sequence[tuple[str, Sequence[float], Colour]],
    *,
    title: str,
    unit: str = "px",
    lines: Sequence[tuple[str, float, Colour, bool]] = (),
    highlight: Sequence[bool] | None = None,
) -> np.ndarray:
    """A horizontal bar chart: one row per label, one bar per series in each row.

    Args:
        labels: row names (view names).
        series: ``(name, values, colour)``; NaN values draw no bar.
        title: the chart's title.
        unit: unit of the values (axis label).
        lines: ``(label, value, colour, dashed)`` vertical reference lines (median, limit).
        highlight: per row, draw its label in red (rejected views).

    Returns:
        (h, w, 3) uint8 RGB.
    """
    n = len(labels)
    k = max(len(series), 1)
    bar_h = 10 if k == 1 else 7
    row_h = bar_h * k + 6
    label_w = max([_text_width(str(lab)) for lab in labels] + [40]) + 12
    plot_w = 460
    top, bottom = 46, 40
    width = label_w + plot_w + 30
    height = top + n * row_h + bottom
    img = _canvas(width, height)
    values = [float(v) for _, vals, _ in series for v in vals if math.isfinite(float(v))]
    values += [float(v) for _, v, _, _ in lines if math.isfinite(float(v))]
    vmax = max([*values, 1e-12]) * 1.08
    step = nice_step(vmax)
    vmax = math.ceil(vmax / step) * step
    x0 = label_w

    def xpos(v: float) -> int:
        return round(x0 + plot_w * v / vmax)

    y_end = top + n * row_h
    for tick in ticks(0.0, vmax, step):
        x = xpos(tick)
        cv2.line(img, (x, top - 4), (x, y_end), _LIGHT, 1)
        _text(img, _number(tick), (x, y_end + 14), scale=0.38, align="centre")
    _text(img, f"RMS ({unit})", (x0 + plot_w / 2, y_end + 32), scale=0.4, align="centre")
    for i, lab in enumerate(labels):
        y = top + i * row_h
        red = highlight is not None and highlight[i]
        _text(
            img, str(lab), (x0 - 6, y + row_h / 2 + 4), colour=RED if red else _INK, align="right"
        )
        for j, (_, vals, colour) in enumerate(series):
            v = float(vals[i])
            if not math.isfinite(v):
                continue
            yb = y + 3 + j * bar_h
            cv2.rectangle(img, (x0, yb), (max(xpos(v), x0 + 1), yb + bar_h - 2), colour, -1)
    cv2.line(img, (x0, top - 4), (x0, y_end), _INK, 1)
    legend_x = x0
    for name, v, colour, dashed in lines:
        if not math.isfinite(float(v)):
            continue
        x = xpos(float(v))
        if dashed:
            _dashed_vline(img, x, top - 4, y_end, colour)
        else:
            cv2.line(img, (x, top - 4), (x, y_end), colour, 1, cv2.LINE_AA)
        text = f"{name} {_number(float(v))} {unit}"
        _text(img, text, (legend_x, 36), scale=0.38, colour=colour)
        legend_x += _text_width(text, 0.38) + 16
    if len(series) > 1:
        for name, _, colour in series:
            cv2.rectangle(img, (legend_x, 28), (legend_x + 10, 36), colour, -1)
            _text(img, name, (legend_x + 14, 36), scale=0.38)
            legend_x += _text_width(name, 0.38) + 30
    _text(img, title, (10, 18), scale=0.5)
    return img


class _Frame:
    """The image frame (width x height px) drawn on a canvas, scaled to fit."""

    def __init__(self, image_size: tuple[int, int], title: str, *, legend: int = 0) -> None:
        w, h = (max(int(v), 1) for v in image_size)
        self.size = (w, h)
        self.scale = min(_MAX_CANVAS[0] / w, _MAX_CANVAS[1] / h)
        self.left, self.top = 12, 30
        self.width = round(w * self.scale)
        self.height = round(h * self.scale)
        self.img = _canvas(self.width + 2 * self.left, self.height + self.top + 12 + legend)
        self.title = title

    def xy(self, points: np.ndarray) -> np.ndarray:
        """Pixel positions -> canvas positions (pixel centres, (0, 0) = top-left pixel)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return np.column_stack(
            [self.left + (p[:, 0] + 0.5) * self.scale, self.top + (p[:, 1] + 0.5) * self.scale]
        )

    def shade(self, cells: np.ndarray) -> None:
        rows, cols = cells.shape
        for j in range(rows):
            for i in range(cols):
                x0 = self.left + round(i * self.width / cols)
                x1 = self.left + round((i + 1) * self.width / cols)
                y0 = self.top + round(j * self.height / rows)
                y1 = self.top + round((j + 1) * self.height / rows)
                if cells[j, i]:
                    cv2.rectangle(self.img, (x0, y0), (x1, y1), _COVERED, -1)
                cv2.rectangle(self.img, (x0, y0), (x1, y1), _LIGHT, 1)

    def finish(self) -> np.ndarray:
        cv2.rectangle(
            self.img,
            (self.left, self.top),
            (self.left + self.width, self.top + self.height),
            _INK,
            1,
        )
        w, h = self.size
        _text(self.img, self.title, (self.left, 19), scale=0.5)
        _text(
            self.img,
            f"{w}x{h} px",
            (self.left + self.width, 19),
            scale=0.4,
            colour=GREY,
            align="right",
        )
        return self.img


def _finite_points(p: np.ndarray | None) -> np.ndarray:
    if p is None:
        return np.zeros((0, 2))
    a = np.asarray(p, dtype=np.float64).reshape(-1, 2)
    return a[np.all(np.isfinite(a), axis=1)]


def coverage_image(
    image_size: tuple[int, int],
    point_sets: Sequence[np.ndarray],
    *,
    title: str,
    pattern: tuple[int, int] | None = None,
    cells: np.ndarray | None = None,
) -> np.ndarray:
    """Every detected corner over the image frame, one colour per view.

    Args:
        image_size: (width, height) px.
        point_sets: (n, 2) detected points per view, px.
        title: the picture's title.
        pattern: (cols, rows) of a board grid: its outline (the outer corners) is drawn too.
        cells: (rows, cols) bool coverage cells to shade (see
            :func:`meshwright.calib.mono.coverage_grid`).

    Returns:
        (h, w, 3) uint8 RGB.
    """
    frame = _Frame(image_size, title)
    if cells is not None:
        frame.shade(np.asarray(cells, dtype=bool))
    for pts, colour in zip(point_sets, view_colours(len(point_sets)), strict=True):
        p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        if pattern is not None and len(p) == pattern[0] * pattern[1] and np.isfinite(p).all():
            cols, rows = pattern
            g = p.reshape(rows, cols, 2)
            outline = np.array([g[0, 0], g[0, -1], g[-1, -1], g[-1, 0]])
            poly = np.round(frame.xy(outline)).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(frame.img, [poly], True, colour, 1, cv2.LINE_AA)
        for x, y in np.round(frame.xy(_finite_points(p))).astype(int):
            cv2.circle(frame.img, (int(x), int(y)), 2, colour, -1, cv2.LINE_AA)
    return frame.finish()


def arrow_factor(
    residual_sets: Sequence[np.ndarray], image_size: tuple[int, int], fraction: float = 0.035
) -> float:
    """A 1, 2 or 5 x 10^k factor that draws the 95th-percentile residual at ``fraction`` of
    the image width."""
    lengths = np.concatenate(
        [np.linalg.norm(_finite_points(r), axis=1) for r in residual_sets] + [np.zeros(0)]
    )
    if lengths.size == 0 or not np.any(lengths > 0):
        return 1.0
    p95 = float(np.percentile(lengths, 95))
    return nice_below(fraction * image_size[0] / max(p95, 1e-12))


def residual_vectors_image(
    image_size: tuple[int, int],
    point_sets: Sequence[np.ndarray],
    residual_sets: Sequence[np.ndarray],
    *,
    title: str,
    factor: float | None = None,
    colours: Sequence[Colour] | None = None,
    mark_points: bool = False,
) -> tuple[np.ndarray, float]:
    """Residual vectors (projected minus detected) drawn at the detected points, scaled up.

    Args:
        image_size: (width, height) px.
        point_sets: (n, 2) detected points per view, px.
        residual_sets: (n, 2) residuals per view, px, in the order of the points.
        title: the picture's title.
        factor: the scale-up of the arrows (default: :func:`arrow_factor`).
        colours: per view (default: :func:`view_colours`).
        mark_points: draw a dot at each point as well (for sparse points).

    Returns:
        ((h, w, 3) uint8 RGB, the factor used).
    """
    k = factor if factor is not None else arrow_factor(residual_sets, image_size)
    frame = _Frame(image_size, f"{title} (arrows x{k:g})", legend=20)
    cols = list(colours) if colours is not None else view_colours(len(point_sets))
    for pts, res, colour in zip(point_sets, residual_sets, cols, strict=True):
        p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        r = np.asarray(res, dtype=np.float64).reshape(-1, 2)
        ok = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(r), axis=1)
        a = frame.xy(p[ok])
        b = a + r[ok] * k * frame.scale
        if mark_points:
            for x, y in np.round(a).astype(int):
                cv2.circle(frame.img, (int(x), int(y)), 3, GREY, -1, cv2.LINE_AA)
        for (x0, y0), (x1, y1) in zip(
            np.round(a).astype(int), np.round(b).astype(int), strict=True
        ):
            if (x0, y0) == (x1, y1):
                cv2.circle(frame.img, (int(x0), int(y0)), 1, colour, -1)
            else:
                cv2.arrowedLine(
                    frame.img,
                    (int(x0), int(y0)),
                    (int(x1), int(y1)),
                    colour,
                    1,
                    cv2.LINE_AA,
                    tipLength=0.3,
                )
    # scale bar: an arrow for a round residual length near the picture's typical one
    bar_px = nice_below(0.04 * image_size[0] / k) if k > 0 else 1.0
    y = frame.top + frame.height + 18
    x0 = frame.left
    x1 = x0 + round(bar_px * k * frame.scale)
    cv2.arrowedLine(frame.img, (x0, y - 4), (max(x1, x0 + 2), y - 4), _INK, 1, cv2.LINE_AA, 0, 0.3)
    _text(frame.img, f"= {bar_px:g} px residual", (max(x1, x0 + 2) + 8, y), scale=0.4)
    return frame.finish(), k


def residual_scatter_image(
    residual_sets: Sequence[np.ndarray],
    *,
    title: str,
    colours: Sequence[Colour] | None = None,
    names: Sequence[str] | None = None,
    rms: float | None = None,
    size: int = 420,
) -> np.ndarray:
    """The residuals (dx, dy) as dots around the origin, one colour per set.

    Args:
        residual_sets: (n, 2) residuals per view or camera, px.
        title: the picture's title.
        colours: per set (default: :func:`view_colours`).
        names: per set, shown as a legend when given (use for a few sets only).
        rms: px, drawn as a circle.
        size: side of the square plot, px.

    Returns:
        (h, w, 3) uint8 RGB.
    """
    cols = list(colours) if colours is not None else view_colours(len(residual_sets))
    all_res = np.concatenate([_finite_points(r) for r in residual_sets] + [np.zeros((0, 2))])
    extent = float(np.max(np.abs(all_res))) if all_res.size else 1.0
    extent = max(extent, (rms or 0.0) * 1.2, 1e-6) * 1.1
    step = nice_step(extent, 3)
    extent = math.ceil(extent / step) * step
    margin, top = 46, 34
    img = _canvas(size + margin + 16, size + top + 40)
    cx, cy = margin + size / 2, top + size / 2
    s = size / (2 * extent)
    for tick in ticks(-extent, extent, step):
        x = round(cx + tick * s)
        y = round(cy + tick * s)
        cv2.line(img, (x, top), (x, top + size), _LIGHT, 1)
        cv2.line(img, (margin, y), (margin + size, y), _LIGHT, 1)
        _text(img, _number(tick), (x, top + size + 14), scale=0.36, align="centre")
        _text(img, _number(tick), (margin - 4, y + 4), scale=0.36, align="right")
    cv2.line(img, (int(cx), top), (int(cx), top + size), GREY, 1)
    cv2.line(img, (margin, int(cy)), (margin + size, int(cy)), GREY, 1)
    for res, colour in zip(residual_sets, cols, strict=True):
        for dx, dy in _finite_points(res):
            cv2.circle(img, (round(cx + dx * s), round(cy + dy * s)), 2, colour, -1, cv2.LINE_AA)
    if rms is not None and math.isfinite(rms) and rms > 0:
        cv2.circle(img, (round(cx), round(cy)), round(rms * s), RED, 1, cv2.LINE_AA)
        _text(
            img,
            f"RMS {rms:.3f} px",
            (margin + size, top + 14),
            scale=0.38,
            colour=RED,
            align="right",
        )
    _text(img, "dx (px), right", (cx, top + size + 32), scale=0.38, align="centre")
    _text(img, "dy (px), down", (margin + size - 4, top + size - 6), scale=0.38, align="right")
    _text(img, title, (10, 20), scale=0.5)
    if names is not None:
        x = margin + 4
        for name, colour in zip(names, cols, strict=True):
            cv2.circle(img, (x + 4, top + 10), 4, colour, -1)
            _text(img, name, (x + 12, top + 14), scale=0.38)
            x += _text_width(name, 0.38) + 28
    return img
