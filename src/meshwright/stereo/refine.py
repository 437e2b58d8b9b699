"""Disparity refinement (seed 003 g, eq. 8): edge-preserving smoothing and hole filling.

Methods (``method=``):

- ``"joint-bilateral"`` (alias ``"seed"``): eq. 8 as the seed describes it: a normalised
  joint bilateral average over the reliable neighbours,
  ``D'(p) = sum D(q) W(p, q) / sum W(p, q)`` with ``W`` a spatial Gaussian times a
  colour-similarity Gaussian on the left image. It fills only holes narrower than its
  window; wider ones stay NaN (the seed's maps are not dense).
- ``"bilateral"``, ``"wmf"``, ``"wls"``, ``"fgs"``: first :func:`fill_holes` (every hole takes
  the smaller, background, disparity of its row neighbours: occluded pixels belong to the far
  surface), then a joint bilateral filter, the weighted median
  (``cv2.ximgproc.weightedMedianFilter``), the weighted-least-squares disparity filter
  (``cv2.ximgproc.createDisparityWLSFilterGeneric``) or the fast global smoother
  (``cv2.ximgproc.fastGlobalSmootherFilter``), each guided by the left image: 100 % density.
  The smoothers may move a disparity at most ``max_change`` px (1 px) off the filled map:
  unclipped, WLS smears the large jumps of aloe (bad-2 13.9 % against 7.4 % clipped).
- ``"fill"``: hole filling only.

Hand-written: the row fill (vectorised numpy); the filters are OpenCV contrib's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from meshwright.core.checks import frozen
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.stereo.reliability import ReliabilityMasks, apply_mask, detect_unreliable
from meshwright.stereo.sgm import (
    SgmMode,
    SgmParams,
    SgmResult,
    compute_disparity,
    derive_sgm_params,
    to_opencv,
)

RefineMethod = Literal["joint-bilateral", "bilateral", "wmf", "wls", "fgs", "fill", "seed"]
METHODS: tuple[str, ...] = ("joint-bilateral", "bilateral", "wmf", "wls", "fgs", "fill")
#: Older names still accepted: ``seed`` was the joint bilateral average of the reliable pixels.
METHOD_ALIASES: dict[str, str] = {"seed": "joint-bilateral"}


@dataclass(frozen=True, eq=False)
class RefineResult:
    """A refined disparity map.

    Attributes:
        disparity: (h, w) float32 px; NaN only where ``"joint-bilateral"`` could not fill.
        filled: (h, w) bool, pixels that had no reliable disparity and got one.
        method: the method used.
    """

    disparity: np.ndarray
    filled: np.ndarray
    method: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "disparity", frozen(np.asarray(self.disparity)))
        object.__setattr__(self, "filled", frozen(np.asarray(self.filled)))

    @property
    def density(self) -> float:
        """Share of pixels with a disparity (0..1)."""
        return float(np.isfinite(self.disparity).mean())


def _check_inputs(disparity: object, image: object | None) -> tuple[np.ndarray, np.ndarray | None]:
    d = np.asarray(disparity)
    if d.ndim != 2 or min(d.shape) == 0 or not np.issubdtype(d.dtype, np.floating):
        raise ValidationError(
            f"`disparity` must be a non-empty (h, w) float map (NaN = invalid), got "
            f"{d.shape} {d.dtype}"
        )
    if np.isinf(d).any():
        raise ValidationError("`disparity` holds inf: mark invalid pixels with NaN in memory")
    if image is None:
        return d.astype(np.float32), None
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.shape[:2] != d.shape or img.ndim not in (2, 3):
        raise ValidationError(
            f"`image` must be (h, w) or (h, w, 3) uint8 of the disparity's size {d.shape}, "
            f"got {img.shape} {img.dtype}"
        )
    return d.astype(np.float32), img


def _fill_along_rows(d: np.ndarray) -> np.ndarray:
    h, w = d.shape
    valid = np.isfinite(d)
    cols = np.arange(w)[None, :]
    left_idx = np.maximum.accumulate(np.where(valid, cols, -1), axis=1)
    right_idx = np.minimum.accumulate(np.where(valid, cols, w)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(h)[:, None]
    left_val = np.where(left_idx >= 0, d[rows, np.clip(left_idx, 0, w - 1)], np.inf)
    right_val = np.where(right_idx < w, d[rows, np.clip(right_idx, 0, w - 1)], np.inf)
    fill = np.minimum(left_val, right_val)
    out = np.where(valid, d, fill)
    out[np.isinf(out)] = np.nan
    return out.astype(np.float32)


def fill_holes(disparity: np.ndarray) -> np.ndarray:
    """Fill every invalid pixel, background first: the smaller of the nearest valid
    disparities to its left and right in its row (rows with none take the nearest such row).

    Args:
        disparity: (h, w) float disparity, px, NaN = invalid.

    Returns:
        (h, w) float32, no NaN.

    Raises:
        ValidationError: bad array; DegenerateGeometryError: no valid pixel at all.
    """
    d, _ = _check_inputs(disparity, None)
    if not np.isfinite(d).any():
        raise DegenerateGeometryError("no disparity found: every pixel is invalid, nothing to fill")
    out = _fill_along_rows(d)
    empty = np.isnan(out[:, 0])
    if empty.any():
        full = np.flatnonzero(~empty)
        nearest = full[np.abs(np.arange(out.shape[0])[:, None] - full[None, :]).argmin(axis=1)]
        out = out[nearest]
    return out


def _guide(image: np.ndarray) -> np.ndarray:
    return to_opencv(image)


def seed_smoothing(
    disparity: np.ndarray,
    image: np.ndarray,
    *,
    radius: int = 4,
    sigma_space: float = 3.0,
    sigma_color: float = 12.0,
) -> np.ndarray:
    """Eq. 8: normalised joint bilateral average over the valid neighbours.

    Args:
        disparity: (h, w) float px, NaN = invalid (those get weight 0).
        image: (h, w[, 3]) uint8 RGB left image (colour similarity).
        radius: px, window half side; sigma_space: px; sigma_color: grey levels.

    Returns:
        (h, w) float32 px; NaN where no valid neighbour lies within the window.
    """
    d, img = _check_inputs(disparity, image)
    assert img is not None
    valid = np.isfinite(d)
    guide = _guide(img).astype(np.float32)
    num = np.where(valid, d, 0.0).astype(np.float32)
    den = valid.astype(np.float32)
    size = 2 * radius + 1
    num_f = cv2.ximgproc.jointBilateralFilter(guide, num, size, sigma_color, sigma_space)
    den_f = cv2.ximgproc.jointBilateralFilter(guide, den, size, sigma_color, sigma_space)
    out = np.full(d.shape, np.nan, dtype=np.float32)
    ok = den_f > 1e-3
    out[ok] = num_f[ok] / den_f[ok]
    return out


def refine_disparity(
    disparity: np.ndarray,
    image: np.ndarray,
    *,
    method: RefineMethod = "wls",
    wls_lambda: float = 8000.0,
    wls_sigma: float = 1.5,
    wmf_radius: int = 7,
    wmf_sigma: float = 25.5,
    bilateral_radius: int = 4,
    bilateral_sigma_color: float = 12.0,
    bilateral_sigma_space: float = 3.0,
    fgs_lambda: float = 200.0,
    fgs_sigma: float = 4.0,
    max_change: float | None = 1.0,
) -> RefineResult:
    """Smooth a cleaned disparity map without crossing image edges, and fill its holes.

    Args:
        disparity: (h, w) float left-view disparity, px, NaN = unreliable (see
            :mod:`meshwright.stereo.reliability`).
        image: (h, w) or (h, w, 3) uint8 RGB left image, the guide.
        method: see the module docstring.
        wls_lambda, wls_sigma: WLS smoothness (OpenCV's lambda) and edge sensitivity (its
            sigmaColor; smaller keeps more image edges).
        wmf_radius, wmf_sigma: weighted median window half side (px) and colour sigma.
        bilateral_radius, bilateral_sigma_color, bilateral_sigma_space: joint bilateral (also
            the seed's eq. 8 window).
        fgs_lambda, fgs_sigma: fast global smoother parameters.
        max_change: px; the smoothers (``"wls"``, ``"fgs"``, ``"bilateral"``) may move a
            disparity at most this far from the filled map, so they cannot smear large
            disparity jumps (aloe bad-2 with WLS: 13.9 % unclipped, 7.4 % at 1 px); None =
            unclipped.

    Returns:
        RefineResult (float32 px; dense except for ``"joint-bilateral"``).

    Raises:
        ValidationError: bad arrays or an unknown method.
        DegenerateGeometryError: no valid disparity at all.
    """
    d, img = _check_inputs(disparity, image)
    assert img is not None
    method = METHOD_ALIASES.get(method, method)  # type: ignore[assignment]
    if method not in METHODS:
        raise ValidationError(f"`method` must be one of {', '.join(METHODS)}, got {method!r}")
    holes = ~np.isfinite(d)
    if holes.all():
        raise DegenerateGeometryError("no disparity found: every pixel is unreliable")
    if method == "joint-bilateral":
        out = seed_smoothing(
            d,
            img,
            radius=bilateral_radius,
            sigma_space=bilateral_sigma_space,
            sigma_color=bilateral_sigma_color,
        )
        return RefineResult(out, holes & np.isfinite(out), method)
    filled = fill_holes(d)
    guide = _guide(img)
    if method == "fill":
        out = filled
    elif method == "bilateral":
        out = cv2.ximgproc.jointBilateralFilter(
            guide.astype(np.float32),
            filled,
            2 * bilateral_radius + 1,
            bilateral_sigma_color,
            bilateral_sigma_space,
        )
    elif method == "wmf":
        out = cv2.ximgproc.weightedMedianFilter(
            guide, filled, wmf_radius, sigma=wmf_sigma, weightType=cv2.ximgproc.WMF_EXP
        )
    elif method == "fgs":
        out = cv2.ximgproc.fastGlobalSmootherFilter(guide, filled, fgs_lambda, fgs_sigma)
    else:
        wls = cv2.ximgproc.createDisparityWLSFilterGeneric(False)
        wls.setLambda(wls_lambda)
        wls.setSigmaColor(wls_sigma)
        fixed = np.clip(np.rint(filled * 16.0), -32768, 32767).astype(np.int16)
        h, w = d.shape
        out = wls.filter(fixed, guide, None, None, (0, 0, w, h), None).astype(np.float32) / 16.0
    out = np.asarray(out, dtype=np.float32)
    if max_change is not None and method in ("wls", "fgs", "bilateral"):
        limit = float(max_change)
        if not limit >= 0:
            raise ValidationError(f"`max_change` must be >= 0 px or None, got {max_change!r}")
        out = filled + np.clip(out - filled, -limit, limit)
    return RefineResult(out, holes, method)


@dataclass(frozen=True, eq=False)
class StereoDisparity:
    """The whole disparity step for one rectified pair.

    Attributes:
        disparity: (h, w) float32 final left-view disparity, px, NaN = none.
        raw: the SGBM output (left and right views, parameters).
        masks: what the reliability tests rejected.
        refined: the refinement result; None when refinement was off (then ``disparity`` is
            the raw left map with the rejected pixels NaN).
    """

    disparity: np.ndarray
    raw: SgmResult
    masks: ReliabilityMasks
    refined: RefineResult | None

    def __post_init__(self) -> None:
        object.__setattr__(self, "disparity", frozen(np.asarray(self.disparity)))


def stereo_disparity(
    left: np.ndarray,
    right: np.ndarray,
    *,
    params: SgmParams | None = None,
    max_disparity: int | None = None,
    mode: SgmMode = "3way",
    refine: RefineMethod | None = "wls",
    max_lr_diff: float = 1.0,
    max_change: float | None = 1.0,
    pad_borders: bool = True,
    min_reliable: float = 0.2,
) -> StereoDisparity:
    """SGBM with derived parameters, reliability tests, then refinement.

    Args:
        left, right: (h, w) or (h, w, 3) uint8 RGB rectified images of one size.
        params: SGBM settings; None derives them (``max_disparity``, ``mode``: see
            :func:`meshwright.stereo.sgm.derive_sgm_params`).
        refine: refinement method, or None for the cleaned raw map (NaN holes).
        max_lr_diff: px, left-right tolerance.
        max_change: px, see :func:`refine_disparity`.
        pad_borders: match the border bands too, see
            :func:`meshwright.stereo.sgm.compute_disparity`.
        min_reliable: the least share of pixels (0..1) that must pass the reliability tests;
            real rectified pairs measured 80-94 %, unrelated or swapped images 4-15 %.

    Returns:
        StereoDisparity.

    Raises:
        ValidationError: a bad pair; DegenerateGeometryError: no disparity found.
    """
    if params is None:
        params = derive_sgm_params(left, right, max_disparity=max_disparity, mode=mode)
    raw = compute_disparity(left, right, params, with_right=True, pad_borders=pad_borders)
    masks = detect_unreliable(raw, max_lr_diff=max_lr_diff)
    share = float(masks.reliable.mean())
    if share < min_reliable:
        raise DegenerateGeometryError(
            f"no disparity found: only {share:.1%} of the pixels passed the reliability tests "
            f"(need {min_reliable:.0%}); are the images a rectified pair, left image first, "
            "with the scene inside the disparity range?"
        )
    cleaned = apply_mask(raw.left, ~masks.reliable)
    if refine is None:
        return StereoDisparity(cleaned, raw, masks, None)
    refined = refine_disparity(cleaned, np.asarray(left), method=refine, max_change=max_change)
    return StereoDisparity(refined.disparity, raw, masks, refined)
