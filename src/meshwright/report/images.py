"""2-D pictures for reports: colormaps, depth and disparity maps with a colour bar, saving
images.

Colormaps come from OpenCV's lookup tables (``cv2.applyColorMap``: viridis, turbo, jet, ...);
a ``_r`` suffix reverses any of them. The colour bar beside a picture (the range, a middle
value and the unit) is drawn by :mod:`meshwright.report.legend`. Images are written with
Pillow through :func:`meshwright.core.atomic_path`.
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
from meshwright.report.legend import ColorBar, attach_panel, draw_legend, panel_width, title_of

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
#: Pictures shorter than this get white rows below so their colour bar's numbers fit.
MIN_BAR_HEIGHT = 64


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


def color_bar(
    *, colormap: str, value_range: tuple[float, float], unit: str | None, label: str
) -> ColorBar:
    """The :class:`~meshwright.report.legend.ColorBar` of a colour-mapped picture."""
    return ColorBar(colormap_table(colormap), value_range[0], value_range[1], title_of(label, unit))


def with_color_bar(image: np.ndarray, bar: ColorBar) -> np.ndarray:
    """``image`` (h, w, 3) uint8 with the colour bar ``bar`` beside it at the right.

    Pictures less than :data:`MIN_BAR_HEIGHT` rows tall get white rows below first, so the
    numbers fit.
    """
    if image.shape[0] < MIN_BAR_HEIGHT:
        pad = np.full((MIN_BAR_HEIGHT, image.shape[1], 3), 255, dtype=np.uint8)
        pad[: image.shape[0]] = image
        image = pad
    h, w = image.shape[:2]
    width = panel_width(bar, h, max_width=max(w // 3, 120))
    return attach_panel(image, draw_legend(bar, h, width=width))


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
    invalid_color: Sequence[int] = INVALID_COLOR,
) -> np.ndarray:
    """Colour a depth map for a report (near red, far blue with the default colormap).

    Args:
        depth: (h, w) float depth (camera z) in ``unit``; 0, negative and non-finite values
            are invalid.
        colormap: colormap name (see :data:`COLORMAPS`).
        value_range: (near, far) mapped to the colormap ends; default: valid min and max.
        unit: depth unit written on the colour bar.
        legend: put a colour bar with the range and unit at the right of the picture.
        invalid_color: RGB of invalid pixels (default light grey).

    Returns:
        (h, w, 3) uint8 RGB, or (max(h, 64), w + bar width, 3) with the colour bar.
    """
    data, image = _scalar_image(
        depth,
        "depth",
        0.0,
        colormap=colormap,
        value_range=value_range,
        invalid_color=invalid_color,
    )
    if not legend:
        return image
    rng = finite_range(data, value_range)
    return with_color_bar(
        image, color_bar(colormap=colormap, value_range=rng, unit=unit, label="depth")
    )


def render_disparity(
    disparity: Any,
    *,
    colormap: str = "turbo",
    value_range: Sequence[float] | None = None,
    invalid_at_or_below: float = 0.0,
    legend: bool = True,
    invalid_color: Sequence[int] = INVALID_COLOR,
) -> np.ndarray:
    """Colour a disparity map (near = large disparity = red with the default colormap).

    Args:
        disparity: (h, w) float disparity in pixels; values <= ``invalid_at_or_below`` (0 is
            "unknown" in Middlebury ground truth, SGBM marks holes negative) and non-finite
            values are invalid.
        colormap: colormap name (see :data:`COLORMAPS`).
        value_range: (low, high) in pixels; default: valid min and max.
        invalid_at_or_below: threshold for invalid pixels, px.
        legend: put a colour bar with the range in px at the right of the picture.
        invalid_color: RGB of invalid pixels (default light grey).

    Returns:
        (h, w, 3) uint8 RGB, or (max(h, 64), w + bar width, 3) with the colour bar.
    """
    data, image = _scalar_image(
        disparity,
        "disparity",
        float(invalid_at_or_below),
        colormap=colormap,
        value_range=value_range,
        invalid_color=invalid_color,
    )
    if not legend:
        return image
    rng = finite_range(data, value_range)
    return with_color_bar(
        image, color_bar(colormap=colormap, value_range=rng, unit="px", label="disparity")
    )


#: Depth units a depth picture can be drawn in, with their size in metres.
DEPTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254}


def render_map_picture(
    values: Any,
    *,
    kind: str,
    unit: str | None = None,
    colormap: str | None = None,
    value_range: Sequence[float] | None = None,
    legend: bool = True,
    size: tuple[int | None, int | None] = (None, None),
    invalid_color: Sequence[int] = (0, 0, 0),
) -> np.ndarray:
    """The picture of a disparity or depth map a user asked for (``meshwright render``).

    Args:
        values: (h, w) float map in ``unit``; NaN, inf and values <= 0 are invalid.
        kind: ``"disparity"`` (colormap turbo, near = red) or ``"depth"`` (turbo_r, near = red).
        unit: unit of the values for the colour bar (``px`` for disparity).
        colormap: colormap name; default per ``kind``.
        value_range: (low, high) of the colours; default: valid min and max.
        legend: put the colour bar at the right.
        size: (width, height) in pixels of the map part; one of them keeps the aspect ratio;
            (None, None) keeps the map's own size. Resampled nearest-neighbour, so invalid
            pixels stay invalid.
        invalid_color: RGB of invalid pixels (default black).

    Raises:
        ValidationError: no valid pixel (the picture would be blank), unknown ``kind``.
    """
    if kind not in ("disparity", "depth"):
        raise ValidationError(f"`kind` must be 'disparity' or 'depth', got {kind!r}")
    arr = check_array(values, kind, shape=(None, None), dtype=np.float64, finite=False)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(arr) & (arr > 0)
    if not valid.any():
        raise ValidationError(
            f"no pixel holds a {kind} (all {arr.size:,} are 0 or invalid); the picture would "
            "be blank"
        )
    cmap = colormap or ("turbo" if kind == "disparity" else "turbo_r")
    image = apply_colormap(
        np.where(valid, arr, np.nan),
        colormap=cmap,
        value_range=value_range,
        invalid_color=invalid_color,
    )
    width, height = size
    if width is not None or height is not None:
        h, w = arr.shape
        out_w = int(width) if width is not None else max(1, round(w * int(height or h) / h))
        out_h = int(height) if height is not None else max(1, round(h * out_w / w))
        image = cv2.resize(image, (out_w, out_h), interpolation=cv2.INTER_NEAREST)
    if not legend:
        return image
    rng = finite_range(np.where(valid, arr, np.nan), value_range)
    return with_color_bar(image, color_bar(colormap=cmap, value_range=rng, unit=unit, label=kind))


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
