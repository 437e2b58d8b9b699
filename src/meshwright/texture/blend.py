"""Blending weights per (sample, photo) and the weighted blend of seed 002 (eq. 2.17).

Seed 002 (section 2.2) colours every vertex by ``T(p) = sum_i k_i(p) C_i(p) / sum_i k_i(p)``
(eq. 2.17) with ``k_i(p) = n_v(p) . n_i`` (eq. 2.18), the "positional certainty": the cosine
between the vertex normal and the direction to photo ``i``; ``k_i`` must be zero where photo
``i`` does not see ``p`` (self-occlusion). Seed 000 names the two classic alternatives: the
*average* of all photos that see an element, and the *best* photo per element, chosen by
"quality and resolution of the image texture (angle & distance camera-object)".

Weight modes of :func:`blend_weights` (every weight is 0 where the photo does not see the
sample; ``c = vis.cos_angle``, ``f = vis.footprint`` = projected length of one mesh unit in
px, ``= fx / depth * c``):

- ``angle`` (seed 002, eq. 2.18): ``k = max(c, 0)``.
- ``average`` (seed 000): ``k = 1``.
- ``best`` (seed 000): ``k = 1`` for the photo with the largest ``c * f`` (the sharpest,
  most frontal view), 0 for the others: one photo per sample, so seams appear wherever the
  best photo changes and photos disagree radiometrically.
- ``smooth`` (default): ``k = c * f^2 * s(b / F) * s((o - M) / F)``: the angle term, times
  the resolution ``f^2`` (the projected area of a unit surface patch is ``(fx / depth)^2 c``,
  so ``c f^2 = (fx / depth)^2 c^3`` prefers near, frontal views and falls smoothly to 0 at
  grazing angles), times ramps ``s(x) = 3x^2 - 2x^3`` on ``[0, 1]`` (smoothstep, clipped)
  of the distance ``b`` to the image border and ``o`` to the nearest occlusion edge (depth
  jump or silhouette, the mesh's own outline included) of that view, with ``F =
  feather_px`` and ``M = edge_margin_px``. A photo's weight thus goes to 0 continuously where
  it stops seeing the surface, so the blend has no seams where the contributing photos
  change, and colours from near depth edges (where a small calibration error samples the
  wrong surface) get little weight. Within ``M`` (1 px) of an occlusion edge the weight is
  0: a bilinear lookup there mixes in the pixels beyond the edge (another surface, or the
  background beyond the mesh's boundary); such samples are better filled from their
  neighbours (on seed 002's set-up this lifts the PSNR of the face from 33 to 39 dB: the
  face's rim is 1 px from the mesh's outline in every photo).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from meshwright.core.checks import check_array
from meshwright.core.errors import ValidationError
from meshwright.texture.colours import VisibilityFields, visibility_shape

__all__ = ["WEIGHT_MODES", "WeightMode", "blend", "blend_weights", "drop_clipped", "smoothstep"]

WeightMode = Literal["smooth", "angle", "average", "best"]
WEIGHT_MODES: tuple[str, ...] = ("smooth", "angle", "average", "best")


def smoothstep(x: np.ndarray) -> np.ndarray:
    """``3 x^2 - 2 x^3`` of ``x`` clipped to [0, 1] (0 at 0, 1 at 1, zero slope at both);
    NaN gives 0."""
    t = np.clip(np.nan_to_num(np.asarray(x, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _field(vis: VisibilityFields, name: str, n: int, k: int) -> np.ndarray:
    arr = np.asarray(getattr(vis, name), dtype=np.float64)
    if arr.shape != (n, k):
        raise ValidationError(f"`vis.{name}` must have shape ({n}, {k}), got {tuple(arr.shape)}")
    return arr


def blend_weights(
    vis: VisibilityFields,
    mode: WeightMode = "smooth",
    *,
    feather_px: float = 20.0,
    edge_margin_px: float = 1.0,
) -> np.ndarray:
    """Blending weight ``k_i(p)`` of every photo ``i`` for every sample ``p``.

    Args:
        vis: visibility of n samples in k photos (see the module docstring for the fields
            each mode reads).
        mode: ``smooth`` (default), ``angle``, ``average`` or ``best`` (module docstring).
        feather_px: width of the ramps to 0 at image borders and occlusion edges, px
            (``smooth`` only); 0 turns the ramps off.
        edge_margin_px: distance from an occlusion edge within which the weight is 0, px
            (``smooth`` with ``feather_px`` > 0 only).

    Returns:
        (n, k) float64 weights >= 0; exactly 0 where ``vis.visible`` is false. Only ratios
        between the photos of one sample matter (``smooth`` weights are in px^2 per unit^2).
    """
    if mode not in WEIGHT_MODES:
        raise ValidationError(f"`mode` must be one of {', '.join(WEIGHT_MODES)}, got {mode!r}")
    feather = float(feather_px)
    if not np.isfinite(feather) or feather < 0:
        raise ValidationError(f"`feather_px` must be a finite number >= 0 px, got {feather_px!r}")
    margin = float(edge_margin_px)
    if not np.isfinite(margin) or margin < 0:
        raise ValidationError(
            f"`edge_margin_px` must be a finite number >= 0 px, got {edge_margin_px!r}"
        )
    n, k = visibility_shape(vis)
    visible = np.asarray(vis.visible, dtype=bool)
    if mode == "average":
        return visible.astype(np.float64)
    cos = np.where(visible, _field(vis, "cos_angle", n, k), 0.0)
    cos = np.clip(np.nan_to_num(cos, nan=0.0), 0.0, 1.0)
    if mode == "angle":
        return cos
    footprint = np.where(visible, _field(vis, "footprint", n, k), 0.0)
    footprint = np.maximum(np.nan_to_num(footprint, nan=0.0, posinf=0.0), 0.0)
    if mode == "best":
        quality = cos * footprint
        out = np.zeros((n, k))
        rows = np.flatnonzero((quality > 0).any(axis=1))
        out[rows, np.argmax(quality[rows], axis=1)] = 1.0
        return out
    weight = cos * footprint**2
    if feather > 0:
        border = _field(vis, "border_distance", n, k)
        occlusion = _field(vis, "occlusion_distance", n, k)
        weight = weight * smoothstep(border / feather) * smoothstep((occlusion - margin) / feather)
    return np.where(visible, weight, 0.0)


def drop_clipped(
    colours: np.ndarray, weights: np.ndarray, *, low: float = 0.5, high: float = 254.5
) -> np.ndarray:
    """Weights without the clipped colours of a sample that some photo sees unclipped.

    A saturated (or black) value says only that the true colour lies beyond the photo's
    range; after radiometric correction it is wrong. Where another photo with a positive
    weight sees the sample unclipped, the clipped photo's weight becomes 0; where all
    photos clip it, the weights stay (a clipped colour beats none).

    Args:
        colours: (n, k, 3) float64 colours (digital numbers, as sampled, before correction).
        weights: (n, k) float64 weights >= 0.
        low, high: values at or below ``low`` / at or above ``high`` in any channel count
            as clipped.

    Returns:
        (n, k) float64 weights.
    """
    c = np.asarray(colours, dtype=np.float64)
    if c.ndim != 3 or c.shape[2] != 3:
        raise ValidationError(f"`colours` must have shape (n, k, 3), got {tuple(c.shape)}")
    w = np.array(check_array(weights, "weights", shape=c.shape[:2], dtype=np.float64))
    with np.errstate(invalid="ignore"):
        clipped = ((c <= low) | (c >= high)).any(axis=2) & (w > 0)
    good = (w > 0) & ~clipped
    w[clipped & good.any(axis=1, keepdims=True)] = 0.0
    return w


def blend(colours: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted blend of the photos' colours, ``T(p) = sum_i k_i C_i / sum_i k_i`` (eq. 2.17).

    Args:
        colours: (n, k, 3) float64 colour of each sample in each photo (NaN where unseen),
            digital numbers.
        weights: (n, k) float64 weights >= 0 (:func:`blend_weights`); a colour with weight 0
            is ignored, NaN or not.

    Returns:
        (n, 3) float64 blended colour (NaN where no photo has weight) and (n,) bool ``seen``:
        the sample got colour from at least one photo.

    Raises:
        ValidationError: shapes disagree, a weight is negative or not finite, or a colour with
            a positive weight is NaN.
    """
    c = np.asarray(colours, dtype=np.float64)
    if c.ndim != 3 or c.shape[2] != 3:
        raise ValidationError(f"`colours` must have shape (n, k, 3), got {tuple(c.shape)}")
    n, k = c.shape[:2]
    w = check_array(weights, "weights", shape=(n, k), dtype=np.float64)
    if w.size and w.min() < 0:
        raise ValidationError(f"`weights` must be >= 0, got a minimum of {w.min()}")
    used = w > 0
    bad = used & ~np.isfinite(c).all(axis=2)
    if bad.any():
        raise ValidationError(
            f"`colours` are NaN at {int(bad.sum())} (sample, photo) pairs with a positive weight"
        )
    total = w.sum(axis=1)
    seen = total > 0
    out = np.full((n, 3), np.nan)
    if seen.any():
        cs = np.where(used[seen, :, None], c[seen], 0.0)
        ws = w[seen]
        out[seen] = np.einsum("nk,nkc->nc", ws, cs) / total[seen, None]
    return out, seen
