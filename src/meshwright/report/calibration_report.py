"""The calibration report: ``report.html`` and its pictures for a board or DLT calibration.

A report module only presents what the calibration computed (:mod:`meshwright.calib.mono`,
:mod:`meshwright.calib.stereo`, :mod:`meshwright.geometry.dlt_calibration`): per-view
reprojection RMS (a table and a bar chart with the median and the rejection limit), where the
detected corners lay in the image (the coverage map, with the cells of the coverage grid the
board reached shaded), the residual vectors (projected minus detected, arrows scaled up by a
stated factor), the residuals' scatter, the intrinsics with their standard deviations and
the summary (RMS, sigma0, rejected views and why, skipped images).

The report folder follows :mod:`meshwright.report.run` (config.json, metrics.json,
report.html); the pictures are PNGs beside them:

- board calibration: ``view_rms.png``, ``coverage.png``, ``residual_vectors.png`` (all
  views), ``residual_vectors_worst.png`` (the worst view), ``residual_scatter.png``;
- stereo: ``pair_rms.png``, ``coverage_left.png`` / ``coverage_right.png``,
  ``residual_vectors_left.png`` / ``_right.png``, ``residual_scatter.png``;
- DLT: ``camera_rms.png`` and ``residuals_<camera>.png`` per camera (the first 12).

Hand-written: the pictures are drawn with OpenCV primitives (``cv2.line``,
``cv2.arrowedLine``, ``cv2.putText``) on numpy arrays; a plotting library is not a
dependency, and these few charts need only lines, dots and text.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from meshwright.calib.mono import (
    COVERAGE_GRID,
    INTRINSIC_NAMES,
    CalibrationResult,
    RejectedView,
    coverage_grid,
)
from meshwright.calib.stereo import StereoCalibrationResult
from meshwright.core.camera import DISTORTION_NAMES
from meshwright.report.images import save_image
from meshwright.report.metrics import quantity
from meshwright.report.run import RunOutput, open_run

Colour = tuple[int, int, int]

_FONT = cv2.FONT_HERSHEY_SIMPLEX
_INK: Colour = (40, 40, 40)
_GREY: Colour = (150, 150, 150)
_LIGHT: Colour = (225, 225, 225)
_RED: Colour = (210, 40, 40)
_LEFT: Colour = (40, 110, 220)
_RIGHT: Colour = (235, 130, 20)
_COVERED: Colour = (222, 242, 222)
_MAX_CANVAS = (760, 570)
_MAX_DLT_FIGURES = 12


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
            img, str(lab), (x0 - 6, y + row_h / 2 + 4), colour=_RED if red else _INK, align="right"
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
            colour=_GREY,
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
                cv2.circle(frame.img, (int(x), int(y)), 3, _GREY, -1, cv2.LINE_AA)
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
    cv2.line(img, (int(cx), top), (int(cx), top + size), _GREY, 1)
    cv2.line(img, (margin, int(cy)), (margin + size, int(cy)), _GREY, 1)
    for res, colour in zip(residual_sets, cols, strict=True):
        for dx, dy in _finite_points(res):
            cv2.circle(img, (round(cx + dx * s), round(cy + dy * s)), 2, colour, -1, cv2.LINE_AA)
    if rms is not None and math.isfinite(rms) and rms > 0:
        cv2.circle(img, (round(cx), round(cy)), round(rms * s), _RED, 1, cv2.LINE_AA)
        _text(
            img,
            f"RMS {rms:.3f} px",
            (margin + size, top + 14),
            scale=0.38,
            colour=_RED,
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


# -- report content ---------------------------------------------------------------------------
def _safe_name(name: str) -> str:
    text = re.sub(r"[^A-Za-z0-9._-]+", "_", str(name)).strip("._")
    return text or "camera"


def _save(run: RunOutput, name: str, image: np.ndarray, caption: str) -> Path:
    path = save_image(image, run.path(name))
    run.add_image(caption, path)
    return path


def intrinsics_table(result: CalibrationResult) -> dict[str, Any]:
    """fx, fy, cx, cy (px) and k1..k3 with their standard deviations as notes."""
    cam = result.camera
    values = {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy}
    values.update(zip(DISTORTION_NAMES, (float(v) for v in cam.dist), strict=True))
    fixed = set(result.fixed)
    table: dict[str, Any] = {}
    for name in INTRINSIC_NAMES:
        unit = "px" if name in ("fx", "fy", "cx", "cy") else ""
        std = float(result.std.get(name, float("nan")))
        if name in fixed:
            note = "held fixed"
        elif name == "fx" and "fix-aspect-ratio" in result.flags:
            note = f"± {std:.3g} {unit} (fx = fy x fixed aspect ratio)"
        else:
            note = f"± {std:.3g} {unit}".rstrip()
        table[name] = quantity(values[name], unit, note=note)
    return table


def _rejected_table(items: Sequence[RejectedView]) -> dict[str, str] | str:
    if not items:
        return "none"
    return {
        r.name: r.reason + (f" (RMS {r.rms:.3f} px)" if r.rms is not None else "") for r in items
    }


def _limit_lines(
    median: float, reject_factor: float | None, max_rms: float | None
) -> list[tuple[str, float, Colour, bool]]:
    lines: list[tuple[str, float, Colour, bool]] = [("median", median, _GREY, True)]
    if reject_factor is not None:
        lines.append((f"limit {reject_factor:g} x median", reject_factor * median, _RED, False))
    if max_rms is not None:
        lines.append(("max-rms", float(max_rms), _RED, True))
    return lines


def _headline_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics without their per-view lists (those have their own tables)."""
    return {k: v for k, v in metrics.items() if k not in ("views", "rejected", "skipped")}


def _open(
    folder: str | os.PathLike[str],
    pipeline: str,
    title: str,
    config: Mapping[str, Any] | None,
    command: Sequence[str] | None,
    inputs: Mapping[str, Any] | None,
    warnings: Sequence[str],
) -> RunOutput:
    run = open_run(
        folder, pipeline=pipeline, config=dict(config or {}), command=command, title=title
    )
    for key, value in (inputs or {}).items():
        run.add_input(key, value)
    for text in warnings:
        run.add_warning(text)
    return run


def _mono_content(
    run: RunOutput,
    result: CalibrationResult,
    *,
    prefix: str = "",
    label: str = "",
    reject_factor: float | None = None,
    max_rms: float | None = None,
) -> None:
    """The figures and tables of one camera's calibration."""
    cam = result.camera
    size = (cam.width, cam.height)
    views = result.views
    names = [v.name for v in views]
    rms = [v.rms for v in views]
    rejected_rms = [r for r in result.rejected if r.rms is not None]
    labels = names + [f"{r.name} (rejected)" for r in rejected_rms]
    chart = bar_chart_image(
        labels,
        [("RMS", rms + [float(r.rms or 0.0) for r in rejected_rms], _LEFT)],
        title=f"{label}reprojection RMS per view",
        lines=_limit_lines(float(np.median(rms)), reject_factor, max_rms),
        highlight=[False] * len(names) + [True] * len(rejected_rms),
    )
    _save(run, f"{prefix}view_rms.png", chart, f"{label}reprojection RMS per view (px)")
    points = [v.image_points for v in views]
    cells = result.coverage
    cover = coverage_image(
        size,
        points,
        title=f"{label}detected corners ({len(views)} views)",
        pattern=result.board.pattern if result.board.kind != "acircles" else None,
        cells=cells,
    )
    _save(
        run,
        f"{prefix}coverage.png",
        cover,
        f"{label}corner coverage: every detected corner over the image; shaded: the "
        f"{cells.mean():.0%} of the {COVERAGE_GRID[0]}x{COVERAGE_GRID[1]} cells the board "
        "reached (distortion is only known there)",
    )
    colours = view_colours(len(views))
    vectors, k = residual_vectors_image(
        size, points, [v.residuals for v in views], title=f"{label}residuals", colours=colours
    )
    _save(
        run,
        f"{prefix}residual_vectors.png",
        vectors,
        f"{label}residual vectors (projected minus detected) of all views, x{k:g}",
    )
    worst = int(np.argmax(rms))
    wv = views[worst]
    vectors, k = residual_vectors_image(
        size,
        [wv.image_points],
        [wv.residuals],
        title=f"{label}worst view {wv.name}",
        colours=[colours[worst]],
    )
    _save(
        run,
        f"{prefix}residual_vectors_worst.png",
        vectors,
        f"{label}residual vectors of the worst view, {wv.name} (RMS {wv.rms:.3f} px), x{k:g}",
    )
    scatter = residual_scatter_image(
        [v.residuals for v in views],
        title=f"{label}residuals dx, dy (px)",
        colours=colours,
        rms=result.rms,
    )
    _save(
        run,
        f"{prefix}residual_scatter.png",
        scatter,
        f"{label}residuals of all corners (dx, dy), one colour per view; circle: RMS",
    )
    run.add_section(f"{label}Intrinsics (± standard deviation)", intrinsics_table(result))
    run.add_section(
        f"{label}Per-view residuals",
        {
            v.name: quantity(
                v.rms,
                "px",
                note=f"max {v.max_error:.3f} px, {len(v.residuals)} corners, board at "
                f"{float(np.linalg.norm(v.pose.t)):.3f} m",
            )
            for v in views
        },
    )
    run.add_section(f"{label}Rejected views", _rejected_table(result.rejected))
    if result.skipped:
        run.add_section(f"{label}Skipped images (other size)", _rejected_table(result.skipped))


def write_calibration_report(
    result: CalibrationResult,
    folder: str | os.PathLike[str],
    *,
    config: Mapping[str, Any] | None = None,
    command: Sequence[str] | None = None,
    inputs: Mapping[str, Any] | None = None,
    warnings: Sequence[str] = (),
    reject_factor: float | None = None,
    max_rms: float | None = None,
) -> Path:
    """Write the report of a single-camera board calibration into ``folder``.

    Args:
        result: the calibration.
        folder: the report folder (created; config.json, metrics.json, report.html, PNGs).
        config: the options the calibration ran with.
        command: the command line.
        inputs: lines of the report's input table (images, cameras file, ...).
        warnings: warnings of the run (skipped images, ...).
        reject_factor, max_rms: the rejection limits used (drawn in the RMS chart).

    Returns:
        the path of ``report.html``.
    """
    run = _open(
        folder,
        "calibrate chessboard",
        "Camera calibration (Zhang's method)",
        config,
        command,
        inputs,
        warnings,
    )
    cam = result.camera
    run.add_summary("reprojection RMS", result.rms, unit="px")
    run.add_summary("sigma0", result.sigma0, unit="px")
    run.add_summary("views used", len(result.views))
    run.add_summary("views rejected", len(result.rejected))
    if result.skipped:
        run.add_summary("images skipped (other size)", len(result.skipped))
    run.add_summary("board coverage", round(100.0 * float(result.coverage.mean()), 1), unit="%")
    run.add_summary("image size", f"{cam.width}x{cam.height} px")
    for name in ("fx", "fy", "cx", "cy"):
        run.add_summary(name, getattr(cam, name), unit="px")
    _mono_content(run, result, reject_factor=reject_factor, max_rms=max_rms)
    run.add_metrics({"calibration": _headline_metrics(result.metrics())})
    return run.finish()


def write_stereo_calibration_report(
    result: StereoCalibrationResult,
    folder: str | os.PathLike[str],
    *,
    config: Mapping[str, Any] | None = None,
    command: Sequence[str] | None = None,
    inputs: Mapping[str, Any] | None = None,
    warnings: Sequence[str] = (),
    reject_factor: float | None = None,
    max_rms: float | None = None,
) -> Path:
    """Write the report of a stereo rig calibration into ``folder`` (see
    :func:`write_calibration_report` for the arguments).

    Returns:
        the path of ``report.html``.
    """
    run = _open(
        folder, "calibrate stereo", "Stereo rig calibration", config, command, inputs, warnings
    )
    cam_l, cam_r = result.left_camera, result.right_camera
    run.add_summary("stereo reprojection RMS", result.rms, unit="px")
    run.add_summary("sigma0", result.sigma0, unit="px")
    run.add_summary("baseline", result.baseline, unit="m")
    run.add_summary("baseline std", result.baseline_std, unit="m")
    run.add_summary("baseline in squares", result.baseline_squares)
    run.add_summary("rotation between the cameras", result.rotation_angle, unit="deg")
    run.add_summary("pairs used", len(result.pairs))
    run.add_summary("pairs rejected", len(result.rejected))
    if result.skipped:
        run.add_summary("pairs skipped (other size)", len(result.skipped))
    run.add_summary("left RMS (single camera)", result.left.rms, unit="px")
    run.add_summary("right RMS (single camera)", result.right.rms, unit="px")
    pairs = result.pairs
    rejected_rms = [r for r in result.rejected if r.rms is not None]
    labels = [p.name for p in pairs] + [f"{r.name} (rejected)" for r in rejected_rms]
    nan = [float("nan")] * len(rejected_rms)
    chart = bar_chart_image(
        labels,
        [
            ("left", [p.rms_left for p in pairs] + nan, _LEFT),
            ("right", [p.rms_right for p in pairs] + nan, _RIGHT),
            *(
                [
                    (
                        "both (rejected)",
                        [float("nan")] * len(pairs) + [float(r.rms or 0) for r in rejected_rms],
                        _RED,
                    )
                ]
                if rejected_rms
                else []
            ),
        ],
        title="stereo reprojection RMS per pair",
        lines=_limit_lines(float(np.median(result.per_pair_rms)), reject_factor, max_rms),
        highlight=[False] * len(pairs) + [True] * len(rejected_rms),
    )
    _save(run, "pair_rms.png", chart, "stereo reprojection RMS per pair and camera (px)")
    colours = view_colours(len(pairs))
    pattern = result.board.pattern if result.board.kind != "acircles" else None
    scatter_sets = []
    for side, cam, mono in (("left", cam_l, result.left), ("right", cam_r, result.right)):
        size = (cam.width, cam.height)
        found = [p.points_left if side == "left" else p.points_right for p in pairs]
        points = [np.zeros((0, 2)) if p is None else p for p in found]
        residuals = [p.residuals_left if side == "left" else p.residuals_right for p in pairs]
        cells = coverage_grid(points, size)
        cover = coverage_image(
            size, points, title=f"{side} camera: detected corners", pattern=pattern, cells=cells
        )
        _save(
            run,
            f"coverage_{side}.png",
            cover,
            f"{side} camera: corners of the used pairs over the image; shaded: the "
            f"{cells.mean():.0%} of the {COVERAGE_GRID[0]}x{COVERAGE_GRID[1]} cells reached",
        )
        vectors, k = residual_vectors_image(
            size, points, residuals, title=f"{side} camera: stereo residuals", colours=colours
        )
        _save(
            run,
            f"residual_vectors_{side}.png",
            vectors,
            f"{side} camera: residual vectors of the stereo fit (projected minus detected), x{k:g}",
        )
        scatter_sets.append(np.concatenate([np.asarray(r).reshape(-1, 2) for r in residuals]))
        run.add_section(
            f"{side} camera: intrinsics (± standard deviation of its own calibration)",
            _stereo_intrinsics(cam, mono, result.refine_intrinsics),
        )
    scatter = residual_scatter_image(
        scatter_sets,
        title="stereo residuals dx, dy (px)",
        colours=[_LEFT, _RIGHT],
        names=["left", "right"],
        rms=result.rms,
    )
    _save(run, "residual_scatter.png", scatter, "stereo residuals (dx, dy) of both cameras")
    rvec = cv2.Rodrigues(np.asarray(result.R))[0].ravel()
    run.add_section(
        "Rig: left to right camera (x_r = R x_l + T)",
        {
            "baseline": quantity(result.baseline, "m", note=f"± {result.baseline_std:.3g} m"),
            **{
                f"T{a}": quantity(
                    float(result.T[i]), "m", note=f"± {result.translation_std[i]:.3g} m"
                )
                for i, a in enumerate("xyz")
            },
            **{
                f"rotation vector {a}": quantity(
                    float(rvec[i]), "rad", note=f"± {result.rotation_std[i]:.3g} rad"
                )
                for i, a in enumerate("xyz")
            },
            "rotation angle": quantity(result.rotation_angle, "deg"),
        },
    )
    run.add_section(
        "Per-pair residuals",
        {
            p.name: quantity(
                p.rms, "px", note=f"left {p.rms_left:.3f} px, right {p.rms_right:.3f} px"
            )
            for p in pairs
        },
    )
    run.add_section("Rejected pairs", _rejected_table(result.rejected))
    if result.skipped:
        run.add_section("Skipped pairs (other image size)", _rejected_table(result.skipped))
    if result.renumbered:
        run.add_note(
            "right images renumbered to match the left numbering (board turned by about "
            f"90 deg): {', '.join(result.renumbered)}"
        )
    metrics = result.metrics()
    run.add_metrics(
        {
            "left": _headline_metrics(metrics["left"]),
            "right": _headline_metrics(metrics["right"]),
            "stereo": {
                k: v
                for k, v in metrics["stereo"].items()
                if k not in ("pairs", "R", "rejected", "skipped")
            },
        }
    )
    return run.finish()


def _stereo_intrinsics(cam: Any, mono: CalibrationResult, refined: bool) -> dict[str, Any]:
    table = intrinsics_table(mono)
    if not refined:
        return table
    values = {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy}
    values.update(zip(DISTORTION_NAMES, (float(v) for v in cam.dist), strict=True))
    out = {}
    for name, q in table.items():
        note = f"{q.get('note', '')}; refined in the stereo fit from {q['value']:.6g}"
        out[name] = quantity(values[name], q["unit"], note=note.strip("; "))
    return out


def write_dlt_report(
    result: Any,
    observations: Any,
    folder: str | os.PathLike[str],
    *,
    unit: str | None = None,
    config: Mapping[str, Any] | None = None,
    command: Sequence[str] | None = None,
    inputs: Mapping[str, Any] | None = None,
    warnings: Sequence[str] = (),
) -> Path:
    """Write the report of a DLT calibration from control points into ``folder``.

    Args:
        result: the :class:`meshwright.geometry.dlt_calibration.DLTResult`.
        observations: the :class:`meshwright.core.observations.Observations` it used (the
            measured image points the residuals refer to).
        folder: the report folder.
        unit: the control points' length unit.
        config, command, inputs, warnings: see :func:`write_calibration_report`.

    Returns:
        the path of ``report.html``.
    """
    run = _open(
        folder,
        "calibrate dlt",
        "Camera calibration from control points (DLT)",
        config,
        command,
        inputs,
        warnings,
    )
    u = unit or ""
    cams = result.cameras
    run.add_summary("reprojection RMS", result.rms, unit="px")
    run.add_summary("images", len(cams))
    run.add_summary("control points", len(result.points))
    if result.iterations:
        run.add_summary("iterations (points re-intersected)", result.iterations)
        run.add_summary("converged", bool(result.converged))
    chart = bar_chart_image(
        [c.name for c in cams],
        [
            ("refined", [float(c.rms) for c in cams], _LEFT),
            ("linear DLT", [float(c.rms_linear) for c in cams], _GREY),
        ],
        title="reprojection RMS per image",
        lines=[("median", float(np.median([c.rms for c in cams])), _GREY, True)],
    )
    _save(run, "camera_rms.png", chart, "reprojection RMS per image (px), refined and linear")
    for c in cams[:_MAX_DLT_FIGURES]:
        cam = c.camera
        index, uv = observations.for_camera(c.name)
        by_name = {observations.point_names[i]: p for i, p in zip(index, uv, strict=True)}
        points = np.array([by_name.get(n, (np.nan, np.nan)) for n in c.point_names], np.float64)
        img, k = residual_vectors_image(
            (cam.width, cam.height),
            [points.reshape(-1, 2)],
            [np.asarray(c.residuals)],
            title=f"{c.name}: control points",
            colours=[_LEFT],
            mark_points=True,
        )
        _save(
            run,
            f"residuals_{_safe_name(c.name)}.png",
            img,
            f"{c.name}: measured control points and residual vectors (projected minus "
            f"measured), x{k:g}; RMS {c.rms:.3f} px",
        )
    if len(cams) > _MAX_DLT_FIGURES:
        run.add_note(f"residual pictures are drawn for the first {_MAX_DLT_FIGURES} images only")
    table: dict[str, Any] = {}
    for c in cams:
        std = c.std
        entry: dict[str, Any] = {
            "rms": quantity(c.rms, "px"),
            "rms_linear": quantity(c.rms_linear, "px"),
            "points": len(c.point_names),
        }
        for name in ("fx", "fy", "cx", "cy"):
            note = f"± {std[name]:.3g} px" if name in std else None
            entry[name] = quantity(getattr(c.camera, name), "px", note=note)
        refined = c.covariance is not None
        for name, value in zip(DISTORTION_NAMES, c.camera.dist, strict=True):
            note = f"± {std[name]:.3g}" if name in std else ("held fixed" if refined else None)
            entry[name] = quantity(float(value), "", note=note)
        entry["skew_linear"] = quantity(c.skew, "px")
        entry["center"] = quantity(c.camera.center.tolist(), u)
        table[c.name] = entry
    run.add_section("Cameras (± standard deviation)", table)
    run.add_section(
        "Worst control points",
        {name: quantity(r, "px") for name, r in result.worst_points(10)},
    )
    if result.ignored_points:
        run.add_note(
            f"{len(result.ignored_points)} observed points are not control points and were "
            f"left out: {', '.join(result.ignored_points[:10])}"
        )
    run.add_metrics(
        {
            "dlt": {
                "rms": quantity(result.rms, "px"),
                "n_cameras": len(cams),
                "n_points": len(result.points),
                "iterations": result.iterations,
                "converged": bool(result.converged),
            }
        }
    )
    return run.finish()
