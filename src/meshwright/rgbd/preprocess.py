"""Frame preprocessing for RGB-D tracking and fusion: depth range, bilateral depth filter,
intensity, colour registration.

- :func:`prepare_depth`: depths outside ``[min_depth, max_depth]`` become invalid (0), then an
  edge-preserving bilateral filter (KinectFusion's first step) smooths the sensor noise
  (``cv2.bilateralFilter`` on float32, ~6 ms a 640x480 frame). Invalid pixels are given a
  depth at least ``max(1 m, 40 sigma_depth)`` beyond every valid one before filtering, so
  their range weight ``exp(-dz^2 / 2 sigma_depth^2)`` is exactly 0 in float32: the mean runs
  over the *valid* neighbours only (normalised weights), invalid pixels neither pull depths
  nor get filled, and the same range weight keeps the filter from smoothing across depth
  edges (a 10 cm step at sigma 3 cm has weight 0.004).
- :func:`intensity_of`: the grey value (ITU-R 601 luma, as Open3D's RGB-D odometry) in [0, 1].
- :func:`register_color` (defined in :mod:`meshwright.io.rgbd_folder`, which needs it to
  read frames, and re-exported here): the colour of every depth pixel through a colour camera
  that differs from the depth camera.

Hand-written glue around OpenCV (``cv2.bilateralFilter``, ``cv2.remap``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from meshwright.core.errors import ValidationError
from meshwright.io.rgbd_folder import register_color

__all__ = ["intensity_of", "prepare_depth", "register_color"]

#: range sigma of the bilateral depth filter, metres (KinectFusion used ~3-4 cm).
BILATERAL_SIGMA_DEPTH = 0.03
#: spatial sigma of the bilateral depth filter, pixels.
BILATERAL_SIGMA_PX = 2.0
LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)


def _number(value: Any, name: str, *, minimum: float = 0.0) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValidationError(f"`{name}` must be a number, got {value!r}") from None
    if math.isnan(v) or v < minimum:
        raise ValidationError(f"`{name}` must be >= {minimum:g}, got {value!r}")
    return v


def prepare_depth(
    depth: Any,
    *,
    min_depth: float,
    max_depth: float,
    bilateral_sigma_depth: float = BILATERAL_SIGMA_DEPTH,
    bilateral_sigma_px: float = BILATERAL_SIGMA_PX,
) -> np.ndarray:
    """Depth range and bilateral filtering of one depth image.

    Args:
        depth: (h, w) depth in metres; 0, NaN or inf = invalid.
        min_depth, max_depth: valid range in metres; depths outside become 0.
        bilateral_sigma_depth: range sigma, metres (0 = no filtering).
        bilateral_sigma_px: spatial sigma, pixels (0 = no filtering); the window is
            ``2 * ceil(1.5 sigma) + 1`` pixels wide.

    Returns:
        (h, w) float32 metres, 0 = invalid: exactly the valid pixels of the input within the
        range stay valid (the filter fills no hole and removes no pixel); NaN and infinite
        depths count as invalid.

    Raises:
        ValidationError: not an (h, w) array, negative depths, a bad range.
    """
    import cv2

    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2 or d.size == 0:
        raise ValidationError(f"`depth` must be a non-empty (h, w) image, got shape {d.shape}")
    lo = _number(min_depth, "min_depth")
    hi = _number(max_depth, "max_depth")
    if hi <= lo:
        raise ValidationError(f"`max_depth` ({hi:g} m) must exceed `min_depth` ({lo:g} m)")
    sd = _number(bilateral_sigma_depth, "bilateral_sigma_depth")
    sp = _number(bilateral_sigma_px, "bilateral_sigma_px")
    if np.any(d < 0):
        raise ValidationError("`depth` holds negative values; depth is >= 0 metres")
    # NaN fails every comparison; +inf fails d <= max_depth unless max_depth is inf
    low = lo if lo > 0 else float(np.nextafter(np.float32(0), np.float32(1)))
    valid = (d >= np.float32(low)) & (d <= np.float32(hi)) & (d < np.float32(np.inf))
    zero = np.float32(0.0)
    out = np.where(valid, d, zero)
    if sd == 0 or sp == 0 or not valid.any():
        return out
    size = 2 * math.ceil(1.5 * sp) + 1
    # invalid pixels are set so far beyond every valid depth that their range weight is 0
    far = np.float32(float(out.max()) + max(1.0, 40.0 * sd))
    filtered = np.asarray(cv2.bilateralFilter(np.where(valid, d, far), size, sd, sp))
    filtered[~valid] = zero
    return filtered


def intensity_of(color: Any) -> np.ndarray:
    """Grey intensity of a colour image: ``(0.299 R + 0.587 G + 0.114 B) / 255``.

    Args:
        color: (h, w, 3) uint8 RGB (or (h, w) uint8 grey; float images are taken as [0, 1]).

    Returns:
        (h, w) float32 in [0, 1].
    """
    c = np.asarray(color)
    if c.ndim == 2:
        grey = c.astype(np.float32)
    elif c.ndim == 3 and c.shape[2] in (3, 4):
        grey = c[:, :, :3].astype(np.float32) @ LUMA
    else:
        raise ValidationError(f"`color` must be (h, w, 3) RGB or (h, w) grey, got {c.shape}")
    if c.dtype == np.uint8:
        grey = grey / np.float32(255.0)
    elif c.dtype == np.uint16:
        grey = grey / np.float32(65535.0)
    return np.clip(grey, 0.0, 1.0).astype(np.float32)
