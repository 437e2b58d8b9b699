"""Colour of every surface sample in every photo: bilinear lookup at the projected pixel.

Seed 002 (section 2.2, eq. 2.17) blends ``C_i(p)``, "the color data from the i-th image" at the
projection of the point ``p``; this module computes ``C_i(p)`` for all samples and photos at
once from a :class:`~meshwright.texture.visibility.Visibility` (the projected pixels and which
photo sees which sample). The lookup is bilinear on the pixel grid (pixel (0, 0) is the centre
of the top-left pixel, so pixel ``(u, v)`` lies between columns ``floor(u)`` and
``floor(u) + 1``), vectorised numpy in float64: OpenCV's ``remap`` quantises the sub-pixel
position to 1/32 px, which costs accuracy on fine texture for no gain in speed here (one
gather per photo).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from meshwright.core.errors import ValidationError

__all__ = ["VisibilityFields", "bilinear", "sample_colours"]


class VisibilityFields(Protocol):
    """The fields of :class:`~meshwright.texture.visibility.Visibility` the blending reads.

    Any object with these (n, k) arrays works (tests build one from ground truth).
    """

    @property
    def visible(self) -> np.ndarray: ...
    @property
    def pixels(self) -> np.ndarray: ...
    @property
    def cos_angle(self) -> np.ndarray: ...
    @property
    def depth(self) -> np.ndarray: ...
    @property
    def border_distance(self) -> np.ndarray: ...
    @property
    def occlusion_distance(self) -> np.ndarray: ...
    @property
    def footprint(self) -> np.ndarray: ...


def visibility_shape(vis: VisibilityFields) -> tuple[int, int]:
    """(n samples, k photos) of ``vis``, after checking that its fields agree."""
    visible = np.asarray(vis.visible)
    if visible.ndim != 2:
        raise ValidationError(f"`vis.visible` must have shape (n, k), got {tuple(visible.shape)}")
    n, k = visible.shape
    pixels = np.asarray(vis.pixels)
    if pixels.shape != (n, k, 2):
        raise ValidationError(
            f"`vis.pixels` must have shape ({n}, {k}, 2), got {tuple(pixels.shape)}"
        )
    return int(n), int(k)


def _image(image: object, index: int) -> np.ndarray:
    arr = np.asarray(image)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3 or arr.shape[2] not in (1, 3) or min(arr.shape[:2]) == 0:
        raise ValidationError(
            f"`images[{index}]` must be an (h, w, 3) RGB or (h, w) grey image, "
            f"got shape {tuple(arr.shape)}"
        )
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise ValidationError(f"`images[{index}]` must be numeric, got {arr.dtype}")
    return arr


def bilinear(image: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Bilinear lookup of an image at sub-pixel positions.

    Args:
        image: (h, w, c) image (any numeric dtype); pixel (0, 0) is the centre of the top-left
            pixel.
        pixels: (n, 2) float64 positions (u = column, v = row), px. Positions beyond the outer
            pixel centres (within the half-pixel rim of the image) take the edge pixel.

    Returns:
        (n, c) float64 values; NaN rows where the position is not finite.
    """
    img = np.asarray(image)
    h, w, c = img.shape
    uv = np.asarray(pixels, dtype=np.float64)
    out = np.full((len(uv), c), np.nan)
    ok = np.isfinite(uv).all(axis=1)
    if not ok.any():
        return out
    u = np.clip(uv[ok, 0], 0.0, w - 1.0)
    v = np.clip(uv[ok, 1], 0.0, h - 1.0)
    u0 = np.minimum(np.floor(u).astype(np.int64), max(w - 2, 0))
    v0 = np.minimum(np.floor(v).astype(np.int64), max(h - 2, 0))
    u1 = np.minimum(u0 + 1, w - 1)
    v1 = np.minimum(v0 + 1, h - 1)
    fu = (u - u0)[:, None]
    fv = (v - v0)[:, None]
    flat = img.reshape(h * w, c)
    top = flat[v0 * w + u0] * (1.0 - fu) + flat[v0 * w + u1] * fu
    bottom = flat[v1 * w + u0] * (1.0 - fu) + flat[v1 * w + u1] * fu
    out[ok] = top * (1.0 - fv) + bottom * fv
    return out


def sample_colours(images: Sequence[np.ndarray], vis: VisibilityFields) -> np.ndarray:
    """Colour ``C_i(p)`` of every sample ``p`` in every photo ``i`` (bilinear).

    Args:
        images: k photos, each (h_i, w_i, 3) uint8 RGB (grey (h, w) images are repeated to
            three channels), row 0 at the top, in the order of ``vis``'s photos.
        vis: visibility of n samples in the k photos (``visible`` (n, k) bool, ``pixels``
            (n, k, 2) float64 projected pixels).

    Returns:
        (n, k, 3) float64 colours in [0, 255] (digital numbers of the photos); NaN where photo
        ``i`` does not see sample ``p`` (``vis.visible`` false).

    Raises:
        ValidationError: the number of images differs from the photos in ``vis``, or an
            image is not an (h, w, 3) / (h, w) array.
    """
    n, k = visibility_shape(vis)
    imgs = list(images)
    if len(imgs) != k:
        raise ValidationError(
            f"`images` holds {len(imgs)} photos but the visibility covers {k} photos"
        )
    visible = np.asarray(vis.visible, dtype=bool)
    pixels = np.asarray(vis.pixels, dtype=np.float64)
    out = np.full((n, k, 3), np.nan)
    for i, image in enumerate(imgs):
        img = _image(image, i)
        sel = np.flatnonzero(visible[:, i])
        if not len(sel):
            continue
        values = bilinear(img, pixels[sel, i])
        if values.shape[1] == 1:
            values = np.repeat(values, 3, axis=1)
        out[sel, i] = values
    return out
