"""2-D pictures for reports: colormaps, depth and disparity maps with a legend, saving images.

Colormaps come from OpenCV's lookup tables (``cv2.applyColorMap``: viridis, turbo, jet, ...);
a ``_r`` suffix reverses any of them. The legend strip (a colour bar with the range and unit
written under it, drawn with ``cv2.putText``) is hand-written: a few lines, no plotting
library needed. Images are written with Pillow through :func:`meshwright.core.atomic_path`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from PIL import Image

from meshwright.core.atomic import atomic_path
from meshwright.core.checks import check_array
from meshwright.core.errors import UnsupportedFormatError, ValidationError
from meshwright.report.metrics import format_number

_CV2_MAPS = {
    "viridis": cv2.COLORMAP_VIRIDIS,
    "turbo": cv2.COLORMAP_TURBO,
    "jet": cv2.COLORMAP_JET,
    "inferno": cv2.COLORMAP_INFERNO,
    "magma": cv2.COLORMAP_MAGMA,
    "plasma": cv2.COLORMAP_PLASMA,
    "cividis": cv2.COLORMAP_CIVIDIS,
    "hot": cv2.COLORMAP_HOT,
    "bone": cv2.COLORMAP_BONE,
}
#: Colormap names accepted everywhere (each also with a ``_r`` suffix for reversed).
COLORMAPS = (*_CV2_MAPS, "gray")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
INVALID_COLOR = (200, 200, 200)
LEGEND_HEIGHT = 44


@lru_cache(maxsize=32)
def colormap_table(name: str) -> np.ndarray:
    """(256, 3) uint8 RGB lookup table of colormap ``name`` (see :data:`COLORMAPS`)."""
    if not isinstance(name, str):
        raise ValidationError(f"`colormap` must be a name, got {name!r}")
    base, reverse = (name[:-2], True) if name.endswith("_r") else (name, False)
    base = "gray" if base == "grey" else base
    if base == "gray":
        ramp = np.arange(256, dtype=np.uint8)
        table: np.ndarray = np.stack([ramp, ramp, ramp], axis=1)
    elif base in _CV2_MAPS:
        bgr = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(256, 1), _CV2_MAPS[base])
        table = np.ascontiguousarray(bgr[:, 0, ::-1], dtype=np.uint8)
    else:
        raise ValidationError(f"unknown `colormap` {name!r}; choose one of {', '.join(COLORMAPS)}")
    table = table[::-1] if reverse else table
    table.flags.writeable = False
    return table


def finite_range(
    values: np.ndarray, value_range: Sequence[float] | None = None
) -> tuple[float, float]:
    """The (low, high) used to map ``values``: ``value_range`` or the finite min and max.

    Returns (0, 1) when no value is finite.
    """
    if value_range is not None:
        try:
            lo, hi = (float(v) for v in value_range)
        except (TypeError, ValueError):
            raise ValidationError(
                f"`value_range` must be two numbers (low, high), got {value_range!r}"
            ) from None
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo:
            raise ValidationError(
                f"`value_range` must be finite with low <= high, got {value_range!r}"
            )
        return lo, hi
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0, 1.0
    return float(finite.min()), float(finite.max())


def apply_colormap(
    values: Any,
    *,
    colormap: str = "viridis",
    value_range: Sequence[float] | None = None,
    invalid_color: Sequence[int] = INVALID_COLOR,
) -> np.ndarray:
    """Map scalar values to RGB colours.

    Args:
        values: (...) float array; NaN and inf are invalid.
        colormap: a name from :data:`COLORMAPS`, optionally with ``_r``.
        value_range: (low, high) mapped to the ends of the colormap (values outside are
            clamped); default: the finite min and max.
        invalid_color: RGB for invalid values.

    Returns:
        (..., 3) uint8 RGB.
    """
    vals = np.asarray(values, dtype=np.float64)
    table = colormap_table(colormap)
    lo, hi = finite_range(vals, value_range)
    span = hi - lo
    finite = np.isfinite(vals)
    with np.errstate(invalid="ignore"):
        t = (vals - lo) / span if span > 0 else np.full(vals.shape, 0.5)
    idx = np.clip(np.round(np.where(finite, t, 0.0) * 255.0), 0, 255).astype(np.intp)
    out = table[idx]
    out[~finite] = np.asarray(invalid_color, dtype=np.uint8)
    return out


def legend_strip(
    width: int,
    *,
    colormap: str,
    value_range: tuple[float, float],
    unit: str | None = None,
    label: str | None = None,
) -> np.ndarray:
    """A (LEGEND_HEIGHT, width, 3) uint8 white strip: a colour bar with its range written below.

    Args:
        width: strip width in pixels (>= 64).
        colormap: the colormap the picture used.
        value_range: (low, high) of the colour bar.
        unit: unit appended to the numbers, e.g. "mm".
        label: what the colours show, e.g. "depth".
    """
    strip = np.full((LEGEND_HEIGHT, max(int(width), 64), 3), 255, dtype=np.uint8)
    w = strip.shape[1]
    left, right = max(4, w // 20), w - max(4, w // 20)
    table = colormap_table(colormap)
    ramp = np.linspace(0, 255, right - left).round().astype(np.intp)
    strip[4:18, left:right] = table[ramp][None, :, :]
    strip[3, left - 1 : right + 1] = strip[18, left - 1 : right + 1] = 90
    strip[3:19, left - 1] = strip[3:19, right] = 90
    suffix = f" {unit}" if unit else ""
    lo_text = format_number(value_range[0]) + suffix
    hi_text = format_number(value_range[1]) + suffix
    font, scale, colour = cv2.FONT_HERSHEY_SIMPLEX, 0.42, (40, 40, 40)
    cv2.putText(strip, lo_text, (left, 36), font, scale, colour, 1, cv2.LINE_AA)
    (tw, _), _ = cv2.getTextSize(hi_text, font, scale, 1)
    cv2.putText(strip, hi_text, (right - tw, 36), font, scale, colour, 1, cv2.LINE_AA)
    if label:
        (lw, _), _ = cv2.getTextSize(label, font, scale, 1)
        cv2.putText(strip, label, ((w - lw) // 2, 36), font, scale, colour, 1, cv2.LINE_AA)
    return strip


def _scalar_image(
    values: Any, name: str, threshold: float, **kwargs: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Validate a 2-D map, set values <= ``threshold`` to NaN, colour it."""
    arr = check_array(values, name, shape=(None, None), dtype=np.float64, finite=False)
    if arr.size == 0:
        raise ValidationError(f"`{name}` must not be empty")
    with np.errstate(invalid="ignore"):
        data = np.where(arr > threshold, arr, np.nan)
    return data, apply_colormap(data, **kwargs)


def render_depth_colormap(
    depth: Any,
    *,
    colormap: str = "turbo_r",
    value_range: Sequence[float] | None = None,
    unit: str | None = None,
    legend: bool = True,
) -> np.ndarray:
    """Colour a depth map for a report (near red, far blue with the default colormap).

    Args:
        depth: (h, w) float depth (camera z) in ``unit``; 0, negative and non-finite values
            are invalid (grey).
        colormap: colormap name (see :data:`COLORMAPS`).
        value_range: (near, far) mapped to the colormap ends; default: valid min and max.
        unit: depth unit printed in the legend.
        legend: append a colour bar with the range below the picture.

    Returns:
        (h, w, 3) uint8 RGB, or (h + LEGEND_HEIGHT, w, 3) with the legend.
    """
    data, image = _scalar_image(depth, "depth", 0.0, colormap=colormap, value_range=value_range)
    if not legend:
        return image
    rng = finite_range(data, value_range)
    strip = legend_strip(
        image.shape[1], colormap=colormap, value_range=rng, unit=unit, label="depth"
    )
    return _stack_legend(image, strip)


def render_disparity(
    disparity: Any,
    *,
    colormap: str = "turbo",
    value_range: Sequence[float] | None = None,
    invalid_at_or_below: float = 0.0,
    legend: bool = True,
) -> np.ndarray:
    """Colour a disparity map (near = large disparity = red with the default colormap).

    Args:
        disparity: (h, w) float disparity in pixels; values <= ``invalid_at_or_below`` (0 is
            "unknown" in Middlebury ground truth, SGBM marks holes negative) and non-finite
            values are invalid (grey).
        colormap: colormap name (see :data:`COLORMAPS`).
        value_range: (low, high) in pixels; default: valid min and max.
        invalid_at_or_below: threshold for invalid pixels, px.
        legend: append a colour bar with the range below the picture.

    Returns:
        (h, w, 3) uint8 RGB, or (h + LEGEND_HEIGHT, w, 3) with the legend.
    """
    data, image = _scalar_image(
        disparity,
        "disparity",
        float(invalid_at_or_below),
        colormap=colormap,
        value_range=value_range,
    )
    if not legend:
        return image
    rng = finite_range(data, value_range)
    strip = legend_strip(
        image.shape[1], colormap=colormap, value_range=rng, unit="px", label="disparity"
    )
    return _stack_legend(image, strip)


def _stack_legend(image: np.ndarray, strip: np.ndarray) -> np.ndarray:
    if strip.shape[1] != image.shape[1]:  # images narrower than 64 px: pad the picture
        pad = np.full((image.shape[0], strip.shape[1], 3), 255, dtype=np.uint8)
        pad[:, : image.shape[1]] = image
        image = pad
    return np.concatenate([image, strip], axis=0)


def save_image(image: Any, path: str | os.PathLike[str]) -> Path:
    """Write an image atomically; the format follows the suffix (PNG, JPEG, BMP, TIFF).

    Args:
        image: (h, w) grey, (h, w, 3) RGB or (h, w, 4) RGBA uint8; row 0 is the top.
        path: target file name ending in one of :data:`IMAGE_SUFFIXES`.

    Returns:
        the path written.

    Raises:
        ValidationError: wrong shape or dtype, or RGBA to a format without alpha.
        UnsupportedFormatError: unknown suffix.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise UnsupportedFormatError(
            f"cannot write images as {suffix or 'files without a suffix'}; use "
            + ", ".join(IMAGE_SUFFIXES),
            path=target,
        )
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        raise ValidationError(f"`image` must be uint8, got {arr.dtype} (scale it to 0..255 first)")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] in (3, 4))) or 0 in arr.shape:
        raise ValidationError(
            f"`image` must have shape (h, w), (h, w, 3) or (h, w, 4), got {arr.shape}"
        )
    if arr.ndim == 3 and arr.shape[2] == 4 and suffix in (".jpg", ".jpeg", ".bmp"):
        raise ValidationError(f"{suffix} cannot hold transparency; save RGBA images as .png")
    picture = Image.fromarray(np.ascontiguousarray(arr))  # L, RGB or RGBA from the shape
    with atomic_path(target) as tmp:
        picture.save(tmp, format=Image.registered_extensions()[suffix])
    return target
