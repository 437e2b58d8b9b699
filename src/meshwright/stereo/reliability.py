"""Unreliable disparity detection (seed 003 f, g): uniqueness, left-right consistency, speckles.

The seed only drops disparities that are zero or NaN after matching (SGM's uniqueness test).
Here each test returns its own boolean mask (True = rejected) so a report can show what each
removed, and :func:`detect_unreliable` chains them:

- uniqueness: pixels the matcher's uniqueness test rejected (NaN in its output), told apart
  from the left border band where no match is possible;
- left-right consistency: ``|d_L(x) - d_R(x - d_L(x))| > max_diff`` (occlusions, mismatches);
- speckles: small connected regions of similar disparity (``cv2.filterSpeckles``).

Hand-written: the left-right check (array indexing); the speckle search is OpenCV's.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from meshwright.core.checks import check_positive, frozen
from meshwright.core.errors import ValidationError
from meshwright.stereo.sgm import SgmResult


@dataclass(frozen=True, eq=False)
class ReliabilityMasks:
    """What each test rejected; all (h, w) bool, True = rejected.

    Attributes:
        uniqueness: rejected by the matcher (ambiguous cost minimum), border band excluded.
        border: the left band of ``min_disparity + num_disparities - 1`` columns no match can
            reach, where the matcher left no disparity (all False when the SGBM run padded
            the images, see :func:`meshwright.stereo.sgm.compute_disparity`).
        left_right: failed the left-right check (among pixels the matcher kept).
        speckle: in a speckle (among pixels that passed the tests above).
        reliable: True where the disparity survives every test (note: not rejected).
    """

    uniqueness: np.ndarray
    border: np.ndarray
    left_right: np.ndarray
    speckle: np.ndarray
    reliable: np.ndarray

    def __post_init__(self) -> None:
        for name in ("uniqueness", "border", "left_right", "speckle", "reliable"):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name), dtype=bool)))

    def fractions(self) -> dict[str, float]:
        """Share of all pixels each mask holds (unitless, 0..1), for reports."""
        n = self.reliable.size
        return {
            name: float(np.count_nonzero(getattr(self, name))) / n
            for name in ("uniqueness", "border", "left_right", "speckle", "reliable")
        }


def _check_disparity(disparity: object, name: str) -> np.ndarray:
    arr = np.asarray(disparity)
    if arr.ndim != 2 or min(arr.shape) == 0:
        raise ValidationError(f"`{name}` must be a non-empty (h, w) disparity map, got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise ValidationError(f"`{name}` must be float (NaN = invalid), got {arr.dtype}")
    return arr.astype(np.float32, copy=False)


def uniqueness_mask(result: SgmResult) -> tuple[np.ndarray, np.ndarray]:
    """Pixels the matcher's uniqueness test rejected, and the unreachable left border band.

    Args:
        result: SGBM output (:func:`meshwright.stereo.sgm.compute_disparity`).

    Returns:
        (uniqueness, border): (h, w) bool each, True = no disparity for that reason.
    """
    invalid = np.isnan(result.left)
    if result.padded:  # the border bands were matched too: every rejection is the matcher's
        return invalid, np.zeros_like(invalid)
    band = max(
        0, min(invalid.shape[1], result.params.min_disparity + result.params.num_disparities - 1)
    )
    border = np.zeros_like(invalid)
    border[:, :band] = invalid[:, :band]
    return invalid & ~border, border


def left_right_mask(
    left_disparity: np.ndarray,
    right_disparity: np.ndarray,
    *,
    max_diff: float = 1.0,
    right_border: int = 0,
) -> np.ndarray:
    """Left-right consistency: True where ``|d_L(x) - d_R(x - d_L(x))| > max_diff``.

    Args:
        left_disparity: (h, w) float left-view disparity, px, NaN = invalid.
        right_disparity: (h, w) float right-view disparity (positive), px, NaN = invalid.
        max_diff: px tolerance.
        right_border: px; the right matcher cannot match its last ``right_border`` columns
            (its search runs off the left image there): a right pixel without disparity in
            that band is no evidence against the left one and passes.

    Returns:
        (h, w) bool, True where a valid left disparity is inconsistent (its right pixel is
        outside the image, has no disparity, or disagrees). Invalid left pixels are False.

    Raises:
        ValidationError: shapes differ, non-float maps, ``max_diff`` not positive.
    """
    dl = _check_disparity(left_disparity, "left_disparity")
    dr = _check_disparity(right_disparity, "right_disparity")
    if dl.shape != dr.shape:
        raise ValidationError(f"disparity maps differ in shape: left {dl.shape}, right {dr.shape}")
    tol = check_positive(max_diff, "max_diff")
    h, w = dl.shape
    valid = np.isfinite(dl)
    xr = np.rint(np.arange(w, dtype=np.float32)[None, :] - np.where(valid, dl, 0.0)).astype(
        np.int64
    )
    inside = valid & (xr >= 0) & (xr < w)
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    other = np.full((h, w), np.nan, dtype=np.float32)
    other[inside] = dr[rows[inside], xr[inside]]
    with np.errstate(invalid="ignore"):
        ok = np.abs(dl - other) <= tol
    if right_border > 0:
        ok |= inside & np.isnan(other) & (xr >= w - int(right_border))
    return valid & ~ok


def speckle_mask(
    disparity: np.ndarray, *, max_size: int | None = None, max_diff: float = 1.0
) -> np.ndarray:
    """Speckles: connected regions (4-neighbour steps of at most ``max_diff`` px) smaller
    than ``max_size`` pixels.

    Args:
        disparity: (h, w) float disparity, px, NaN = invalid.
        max_size: region size in pixels below which it is a speckle; None = 0.1 % of the
            image area, at least 50 (100 for a 320x320 image).
        max_diff: px, the largest disparity step inside one region.

    Returns:
        (h, w) bool, True on valid pixels that lie in a speckle.
    """
    d = _check_disparity(disparity, "disparity")
    tol = check_positive(max_diff, "max_diff")
    size = max(50, d.size // 1000) if max_size is None else int(max_size)
    if size < 1:
        raise ValidationError(f"`max_size` must be >= 1 pixel, got {max_size}")
    valid = np.isfinite(d)
    lo = float(np.min(d[valid])) if valid.any() else 0.0
    # filterSpeckles works on int16 16x fixed point; shift so every valid value is >= 0
    fixed = np.where(valid, np.rint((d - lo) * 16.0) + 16, 0).astype(np.int16)
    cv2.filterSpeckles(fixed, 0, size, round(tol * 16))
    return valid & (fixed == 0)


def apply_mask(disparity: np.ndarray, rejected: np.ndarray) -> np.ndarray:
    """A copy of ``disparity`` ((h, w) float, px) with NaN where ``rejected`` ((h, w) bool)."""
    d = _check_disparity(disparity, "disparity")
    mask = np.asarray(rejected, dtype=bool)
    if mask.shape != d.shape:
        raise ValidationError(f"`rejected` must have shape {d.shape}, got {mask.shape}")
    out = d.copy()
    out[mask] = np.nan
    return out


def detect_unreliable(
    result: SgmResult,
    *,
    max_lr_diff: float = 1.0,
    speckle_size: int | None = None,
    speckle_diff: float = 1.0,
) -> ReliabilityMasks:
    """Run the uniqueness, left-right and speckle tests on an SGBM result.

    Args:
        result: SGBM output; the left-right test needs ``result.right`` (skipped when None).
        max_lr_diff: px, left-right tolerance.
        speckle_size, speckle_diff: see :func:`speckle_mask`.

    Returns:
        ReliabilityMasks; ``apply_mask(result.left, ~masks.reliable)`` is the cleaned map.
    """
    unique, border = uniqueness_mask(result)
    if result.right is not None:
        p = result.params
        lr = left_right_mask(
            result.left,
            result.right,
            max_diff=max_lr_diff,
            right_border=0 if result.padded else max(0, p.min_disparity + p.num_disparities - 1),
        )
    else:
        lr = np.zeros(result.left.shape, dtype=bool)
    kept = apply_mask(result.left, lr)
    speckle = speckle_mask(kept, max_size=speckle_size, max_diff=speckle_diff)
    reliable = np.isfinite(result.left) & ~lr & ~speckle
    return ReliabilityMasks(unique, border, lr, speckle, reliable)
