"""Foreground / background masks of stereo images (seed 003 d), the seed's and better ones.

Masks are (h, w) bool arrays, True on the foreground (the object to reconstruct).

- :func:`edge_mask`, the seed's background extraction: Canny edges of the grey image, then
  morphology with a disk structuring element (dilation, hole filling, erosion), giving the
  region enclosed by edges. Seed 003 itself found it weak: on a textured background every
  textured region has edges and stays in the mask (its shoulders and clothes).
- :func:`disparity_mask`, depth-based: the background is a smooth surface in disparity space
  (a plane ``d = a x + b y + c``: any 3D plane is affine in the disparity of a rectified
  pair; or just "far", by Otsu's threshold), fitted robustly; the foreground is what stands
  out of it towards the cameras by more than ``threshold`` px, its largest connected part,
  holes filled.
- :func:`grabcut_mask`: OpenCV's GrabCut (colour models + graph cut) seeded from another
  mask: definite foreground deep inside it, definite background far outside, the band
  between decided by colour; it snaps a depth mask's outline to the colour edges.

:func:`apply_mask` zeroes the background of an image (the seed's ``BG_img``), and
:func:`mask_scores` measures a mask against a ground-truth mask (IoU, precision, recall).

Hand-written here: the robust plane fit (iterated least squares with a MAD cut-off, numpy),
the seeding of GrabCut and the clean-up (scipy.ndimage labelling and hole filling).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from scipy import ndimage

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.stereo.rectify import check_image
from meshwright.stereo.reproject import check_disparity

BACKGROUNDS = ("plane", "far")


def _disk(radius: int) -> np.ndarray:
    return np.asarray(cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1,) * 2))


def _check_radius(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ValidationError(f"`{name}` must be an integer >= 0 (px), got {value!r}")
    return int(value)


def _gray(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else np.asarray(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY))


def check_mask(mask: Any, shape: tuple[int, ...], name: str = "mask") -> np.ndarray:
    """A (h, w) bool mask of the given image shape, or a ValidationError naming it."""
    m = np.asarray(mask)
    if m.shape != tuple(shape[:2]):
        raise ValidationError(f"`{name}` must have shape {tuple(shape[:2])}, got {m.shape}")
    if m.dtype != bool:
        raise ValidationError(f"`{name}` must be a boolean array, got dtype {m.dtype}")
    return m


def largest_component(mask: Any, *, fill_holes: bool = True) -> np.ndarray:
    """The largest 8-connected True region of an (h, w) bool mask, holes filled if asked.

    Returns an all-False mask for an all-False input.
    """
    m = np.asarray(mask, dtype=bool)
    labels, n = ndimage.label(m, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return np.zeros_like(m)
    sizes = np.bincount(labels.ravel())[1:]
    out = labels == (int(np.argmax(sizes)) + 1)
    return np.asarray(ndimage.binary_fill_holes(out)) if fill_holes else out


def edge_mask(
    image: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    dilate: int = 5,
    erode: int = 5,
    fill: bool = True,
) -> np.ndarray:
    """The seed's background extraction: Canny edges, dilation, hole filling, erosion.

    Args:
        image: (h, w) grey or (h, w, 3) RGB uint8.
        low, high: Canny hysteresis thresholds (grey levels); default from the median grey
            level m: ``0.66 m`` and ``1.33 m`` (at least 10 and 20).
        dilate, erode: radii of the disk structuring elements, px.
        fill: fill the regions enclosed by the dilated edges (the seed's "create binary mask
            from the refined edges").

    Returns:
        (h, w) bool foreground mask.
    """
    img = check_image(image, "image")
    r_d, r_e = _check_radius(dilate, "dilate"), _check_radius(erode, "erode")
    gray = _gray(img)
    med = float(np.median(gray))
    lo = max(10.0, 0.66 * med) if low is None else float(low)
    hi = max(20.0, 1.33 * med) if high is None else float(high)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo <= hi):
        raise ValidationError(f"Canny thresholds must satisfy 0 <= low <= high, got {lo}, {hi}")
    edges = np.asarray(cv2.Canny(gray, lo, hi)) > 0
    m = edges.astype(np.uint8)
    if r_d:
        m = np.asarray(cv2.dilate(m, _disk(r_d)))
    if fill:
        m = np.asarray(ndimage.binary_fill_holes(m > 0), dtype=np.uint8)
    if r_e:
        m = np.asarray(cv2.erode(m, _disk(r_e)))
    return m > 0


def _fit_plane(x: np.ndarray, y: np.ndarray, d: np.ndarray, iterations: int) -> np.ndarray:
    A = np.column_stack([x, y, np.ones_like(x)])
    keep = np.ones(len(d), dtype=bool)
    coef = np.zeros(3)
    for _ in range(iterations):
        if keep.sum() < 3:
            break
        coef = np.linalg.lstsq(A[keep], d[keep], rcond=None)[0]
        r = d - A @ coef
        mad = float(np.median(np.abs(r[keep] - np.median(r[keep]))))
        new = np.abs(r) <= max(3.0 * 1.4826 * mad, 1e-9)
        if np.array_equal(new, keep):
            break
        keep = new
    return coef


def _otsu(values: np.ndarray) -> float:
    hist, edges = np.histogram(values, bins=256)
    centres = 0.5 * (edges[:-1] + edges[1:])
    w0 = np.cumsum(hist)
    w1 = w0[-1] - w0
    m0 = np.cumsum(hist * centres)
    with np.errstate(invalid="ignore", divide="ignore"):
        between = (m0 / w0 - (m0[-1] - m0) / w1) ** 2 * w0 * w1
    between[~np.isfinite(between)] = -1.0
    return float(centres[int(np.argmax(between))])


def disparity_mask(
    disparity: Any,
    *,
    valid: Any = None,
    background: str = "plane",
    threshold: float = 1.0,
    open_radius: int = 2,
    iterations: int = 10,
) -> np.ndarray:
    """Depth-based foreground: what stands out of the background towards the cameras.

    Args:
        disparity: (h, w) float left-view disparities, px; invalid pixels NaN or +inf.
        valid: optional (h, w) bool of pixels to use (e.g. reliable disparities).
        background: ``plane``: a robust affine fit ``d = a x + b y + c`` (a ground plane, a
            wall, a table, seen at any angle), foreground where ``d`` exceeds it by more than
            ``threshold`` px; ``far``: foreground where ``d`` exceeds Otsu's threshold of the
            valid disparities (an object before a distant background; ``threshold`` unused).
        threshold: ``plane``: disparity margin above the plane, px (> 0).
        open_radius: radius of the morphological closing (bridging pin-holes of invalid
            pixels) and opening (removing specks), px.
        iterations: plane-fit re-weighting rounds.

    Returns:
        (h, w) bool mask: the largest connected foreground region, holes filled.

    Raises:
        ValidationError: bad shapes or options.
        DegenerateGeometryError: fewer than 3 valid disparities, or no foreground found.
    """
    d = check_disparity(disparity)
    if background not in BACKGROUNDS:
        raise ValidationError(
            f"`background` must be one of {', '.join(BACKGROUNDS)}, got {background!r}"
        )
    t = float(threshold)
    if not np.isfinite(t) or t <= 0:
        raise ValidationError(f"`threshold` must be a finite number > 0 (px), got {threshold!r}")
    r_o = _check_radius(open_radius, "open_radius")
    ok = np.isfinite(d)
    if valid is not None:
        ok &= check_mask(valid, d.shape, "valid")
    if ok.sum() < 3:
        raise DegenerateGeometryError(
            f"only {int(ok.sum())} valid disparities: a background needs at least 3"
        )
    rows, cols = np.nonzero(ok)
    values = d[ok]
    if background == "plane":
        coef = _fit_plane(cols.astype(np.float64), rows.astype(np.float64), values, iterations)
        fg_values = values - (coef[0] * cols + coef[1] * rows + coef[2]) > t
    else:
        fg_values = values > _otsu(values)
    fg = np.zeros(d.shape, dtype=bool)
    fg[rows[fg_values], cols[fg_values]] = True
    if r_o:
        # closing first bridges pin-holes of invalid pixels, the opening then removes specks
        u8 = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_CLOSE, _disk(r_o))
        fg = np.asarray(cv2.morphologyEx(u8, cv2.MORPH_OPEN, _disk(r_o))) > 0
    out = largest_component(fg)
    if not out.any():
        raise DegenerateGeometryError(
            "no foreground stands out of the background: nothing is nearer than the fitted "
            f"background by {t} px (lower `threshold` or try background='far')"
        )
    return out


def grabcut_mask(
    image: Any,
    seed: Any,
    *,
    inner: int = 10,
    outer: int = 20,
    iterations: int = 5,
) -> np.ndarray:
    """Refine a seed mask by GrabCut (colour models and a graph cut, OpenCV).

    Pixels of the seed eroded by ``inner`` px are definite foreground, pixels farther than
    ``outer`` px outside the seed definite background; GrabCut decides the band between.

    Args:
        image: (h, w, 3) RGB or (h, w) grey uint8.
        seed: (h, w) bool initial foreground (e.g. :func:`disparity_mask`).
        inner, outer: band half-widths inside / outside the seed's outline, px.
        iterations: GrabCut iterations.

    Returns:
        (h, w) bool mask: the largest connected foreground region, holes filled.

    Raises:
        ValidationError: bad shapes, an empty seed, or a seed covering the whole image.
    """
    img = check_image(image, "image")
    m = check_mask(seed, img.shape, "seed")
    if not m.any():
        raise ValidationError("`seed` is empty (no True pixel): GrabCut needs a foreground seed")
    r_in, r_out = _check_radius(inner, "inner"), _check_radius(outer, "outer")
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ValidationError(f"`iterations` must be an integer >= 1, got {iterations!r}")
    seed_u8 = m.astype(np.uint8)
    sure_fg = (np.asarray(cv2.erode(seed_u8, _disk(r_in))) > 0) if r_in else m
    maybe = (np.asarray(cv2.dilate(seed_u8, _disk(r_out))) > 0) if r_out else m
    if maybe.all():
        raise ValidationError(
            "`seed` (dilated by `outer`) covers the whole image: GrabCut needs some background"
        )
    gc = np.full(m.shape, cv2.GC_BGD, dtype=np.uint8)
    gc[maybe] = cv2.GC_PR_BGD
    gc[m] = cv2.GC_PR_FGD
    gc[sure_fg] = cv2.GC_FGD
    rgb = img if img.ndim == 3 else np.repeat(img[:, :, None], 3, axis=2)
    bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
    # the rectangle is unused with GC_INIT_WITH_MASK; OpenCV wants BGR
    result, _, _ = cv2.grabCut(
        np.ascontiguousarray(rgb[:, :, ::-1]),
        gc,
        (0, 0, 1, 1),
        bgd,
        fgd,
        iterations,
        cv2.GC_INIT_WITH_MASK,
    )
    labels = np.asarray(result)
    fg = (labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)
    return largest_component(fg)


def apply_mask(image: Any, mask: Any) -> np.ndarray:
    """The image with its background set to 0 in every channel (the seed's ``BG_img``).

    Args:
        image: (h, w) or (h, w, 3) uint8.
        mask: (h, w) bool foreground.
    """
    img = check_image(image, "image")
    m = check_mask(mask, img.shape)
    out = img.copy()
    out[~m] = 0
    return out


@dataclass(frozen=True)
class MaskScores:
    """A mask against the ground truth.

    Attributes:
        iou: |A and B| / |A or B|.
        precision: |A and B| / |A| (1 for an empty mask).
        recall: |A and B| / |B|.
    """

    iou: float
    precision: float
    recall: float

    def as_dict(self) -> dict[str, float]:
        return {"iou": self.iou, "precision": self.precision, "recall": self.recall}


def mask_scores(mask: Any, truth: Any) -> MaskScores:
    """IoU, precision and recall of an (h, w) bool mask against an (h, w) bool truth.

    Raises:
        ValidationError: shapes differ, not boolean, or an empty truth.
    """
    t = np.asarray(truth)
    m = check_mask(mask, t.shape)
    t = check_mask(t, t.shape, "truth")
    if not t.any():
        raise ValidationError("`truth` is empty: there is no foreground to score against")
    inter = float(np.count_nonzero(m & t))
    union = float(np.count_nonzero(m | t))
    n_m = float(np.count_nonzero(m))
    return MaskScores(
        inter / union, inter / n_m if n_m else 1.0, inter / float(np.count_nonzero(t))
    )
