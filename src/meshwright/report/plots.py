"""Line plots and trajectory top views for the reports, drawn from a run's numbers.

- :func:`line_plot_image`: one or more series over a common x axis (per-frame tracking
  residuals, inlier fractions), with ticks, axis labels and a legend;
- :func:`top_view_image`: camera paths seen from above (x right, the other horizontal axis
  up), equal scale on both axes, a scale bar, start and end marked.

Every picture is an (h, w, 3) uint8 RGB array. Hand-written with OpenCV primitives, like
:mod:`meshwright.report.calibration_pictures` (whose drawing helpers it shares): a plotting
library is not a dependency.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from meshwright.report.calibration_pictures import (
    GREY,
    Colour,
    _canvas,
    _text,
    _text_width,
    nice_below,
    nice_step,
    ticks,
    view_colours,
)

_INK: Colour = (40, 40, 40)
_LIGHT: Colour = (225, 225, 225)
_RED: Colour = (210, 40, 40)


def _number(value: float) -> str:
    text = f"{value:.4g}"
    return "0" if text == "-0" else text


def _range(values: np.ndarray) -> tuple[float, float]:
    finite = values[np.isfinite(values)]
    if not finite.size:
        return 0.0, 1.0
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo < 1e-12:
        pad = max(abs(hi) * 0.1, 1e-6)
        return lo - pad, hi + pad
    return lo, hi


def line_plot_image(
    x: Sequence[float] | np.ndarray,
    series: Sequence[tuple[str, Sequence[float] | np.ndarray]],
    *,
    title: str,
    x_label: str,
    y_label: str,
    y_from_zero: bool = True,
    marks: Sequence[float] = (),
    width: int = 720,
    height: int = 300,
) -> np.ndarray:
    """Series over a shared x axis; NaN values leave gaps.

    Args:
        x: (n,) x values (frame indices, seconds).
        series: ``(name, values)`` with ``values`` of shape (n,).
        title, x_label, y_label: texts (the y label names the unit).
        y_from_zero: start the y axis at 0 (when all values are >= 0).
        marks: x positions drawn as red ticks under the axis (failed frames).
        width, height: picture size, pixels.

    Returns:
        (height, width, 3) uint8 RGB.
    """
    xs = np.asarray(x, dtype=np.float64)
    img = _canvas(width, height)
    left, right, top, bottom = 64, 16, 40, 44
    pw, ph = width - left - right, height - top - bottom
    ys = [np.asarray(v, dtype=np.float64) for _, v in series]
    all_y = np.concatenate(ys) if ys else np.zeros(0)
    y_lo, y_hi = _range(all_y)
    if y_from_zero and y_lo >= 0:
        y_lo = 0.0
    x_lo, x_hi = _range(xs)
    y_step = nice_step(y_hi - y_lo)
    y_lo = math.floor(y_lo / y_step) * y_step
    y_hi = math.ceil(y_hi / y_step) * y_step
    x_step = nice_step(x_hi - x_lo)

    def px(xv: Any) -> Any:
        return left + pw * (xv - x_lo) / max(x_hi - x_lo, 1e-12)

    def py(yv: Any) -> Any:
        return top + ph * (1.0 - (yv - y_lo) / max(y_hi - y_lo, 1e-12))

    for tick in ticks(y_lo, y_hi, y_step):
        yy = round(float(py(np.float64(tick))))
        cv2.line(img, (left, yy), (left + pw, yy), _LIGHT, 1)
        _text(img, _number(tick), (left - 6, yy + 4), scale=0.36, align="right")
    for tick in ticks(x_lo, x_hi, x_step):
        xx = round(float(px(np.float64(tick))))
        cv2.line(img, (xx, top + ph), (xx, top + ph + 4), _INK, 1)
        _text(img, _number(tick), (xx, top + ph + 16), scale=0.36, align="centre")
    cv2.rectangle(img, (left, top), (left + pw, top + ph), _INK, 1)
    colours = view_colours(len(series))
    legend_x = left
    for (name, _), y, colour in zip(series, ys, colours, strict=True):
        ok = np.isfinite(y) & np.isfinite(xs)
        pts = np.column_stack([px(xs), py(y)])
        # draw each finite run as one polyline (gaps at NaN)
        breaks = np.flatnonzero(np.diff(ok.astype(np.int8)) != 0) + 1
        for run in np.split(np.arange(len(xs)), breaks):
            if run.size and ok[run[0]]:
                poly = np.round(pts[run]).astype(np.int32).reshape(-1, 1, 2)
                if len(run) == 1:
                    cv2.circle(img, tuple(int(v) for v in poly[0, 0]), 2, colour, -1)
                else:
                    cv2.polylines(img, [poly], False, colour, 1, cv2.LINE_AA)
        cv2.rectangle(img, (legend_x, 26), (legend_x + 10, 34), colour, -1)
        _text(img, name, (legend_x + 14, 34), scale=0.38)
        legend_x += _text_width(name, 0.38) + 30
    for m in marks:
        xx = round(float(px(np.float64(m))))
        cv2.line(img, (xx, top + ph - 8), (xx, top + ph), _RED, 2)
    _text(img, x_label, (left + pw / 2, height - 8), scale=0.4, align="centre")
    _text(img, y_label, (6, top - 8), scale=0.38)
    _text(img, title, (10, 18), scale=0.5)
    return img


def top_view_image(
    paths: Sequence[tuple[str, np.ndarray]],
    *,
    title: str,
    unit: str = "m",
    up_axis: int = 1,
    size: int = 520,
) -> np.ndarray:
    """Camera paths seen from above, equal scale, with a scale bar.

    Args:
        paths: ``(name, positions)`` with positions (n, 3) in one world frame.
        title: the picture's title.
        unit: length unit of the positions.
        up_axis: the world's vertical axis (0, 1 or 2); the other two span the view (for
            camera frames, y points down, so 1).
        size: picture side, pixels.

    Returns:
        (size + 40, size, 3) uint8 RGB.
    """
    axes = [a for a in range(3) if a != up_axis]
    img = _canvas(size, size + 40)
    margin, top = 36, 46
    plot = size - 2 * margin
    xy = [np.asarray(p, dtype=np.float64)[:, axes] for _, p in paths]
    finite = [p[np.isfinite(p).all(axis=1)] for p in xy]
    stacked = np.concatenate([p for p in finite if len(p)] or [np.zeros((1, 2))])
    lo, hi = stacked.min(axis=0), stacked.max(axis=0)
    span = float(max(hi - lo)) or 1.0
    centre = (lo + hi) / 2

    def pix(p: np.ndarray) -> np.ndarray:
        q = (p - centre) / span * plot
        return np.column_stack([size / 2 + q[:, 0], top + plot / 2 - q[:, 1]])

    cv2.rectangle(img, (margin, top), (margin + plot, top + plot), _LIGHT, 1)
    colours = view_colours(len(paths))
    legend_x = margin
    for (name, _), p, colour in zip(paths, finite, colours, strict=True):
        if len(p):
            pts = np.round(pix(p)).astype(np.int32)
            cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, colour, 2, cv2.LINE_AA)
            cv2.circle(img, (int(pts[0, 0]), int(pts[0, 1])), 5, colour, 2)
            cv2.rectangle(
                img,
                (int(pts[-1, 0]) - 4, int(pts[-1, 1]) - 4),
                (int(pts[-1, 0]) + 4, int(pts[-1, 1]) + 4),
                colour,
                -1,
            )
        cv2.rectangle(img, (legend_x, 28), (legend_x + 10, 36), colour, -1)
        _text(img, name, (legend_x + 14, 36), scale=0.38)
        legend_x += _text_width(name, 0.38) + 30
    bar = nice_below(span / 4)
    bar_px = round(bar / span * plot)
    y_bar = top + plot + 22
    cv2.line(img, (margin, y_bar), (margin + bar_px, y_bar), _INK, 2)
    _text(img, f"{_number(bar)} {unit}", (margin + bar_px + 8, y_bar + 4), scale=0.38)
    names = "xyz"
    _text(
        img,
        f"seen from above: {names[axes[0]]} right, {names[axes[1]]} up; o start, square end",
        (margin + bar_px + 90, y_bar + 4),
        scale=0.34,
        colour=GREY,
    )
    _text(img, title, (10, 18), scale=0.5)
    return img
