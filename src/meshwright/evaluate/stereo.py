"""Disparity accuracy against ground truth, Middlebury style.

``bad-t`` is the share of evaluated pixels whose estimate is missing or off by more than ``t``
px (holes count as bad, so a sparse map cannot look good by leaving hard pixels out);
``density`` the share with an estimate; ``rms`` the root mean square error over the pixels
with an estimate. Evaluated pixels: every pixel with ground truth (``gt > 0`` after scaling:
Middlebury's 0 = unknown), and, with a mask, the non-occluded ones among them.

Ground truth files: 8/16-bit PGM or PNG holding ``disparity * gt_scale`` (Middlebury 2001
tsukuba 16, venus 8; the 2006 aloe 1), or PFM (``inf`` = unknown). Masks: PNG/PGM with 255 =
non-occluded (Middlebury's ``nonocc.png`` / ``mask0nocc.png``), or a bool array.

:func:`infer_gt_scale` derives the scale from the file type where the data sets agree: PFM 1
(float disparities, Middlebury 2014), 16-bit PNG 256 (KITTI), 8-bit PNG 1 (Middlebury
2005/2006 such as ``aloeGT.png``). PGM files of Middlebury 2001 differ per scene (tsukuba 16,
venus 8), so for them the scale must be given.

A score that cannot be measured (the RMS of a map without any estimate on the evaluated
pixels) is None in :meth:`DisparityScores.to_dict`, with a ``rms_note`` saying why: JSON has
no NaN.

Hand-written: the scores are a few numpy reductions; images are read with Pillow.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from meshwright.core.checks import check_positive
from meshwright.core.errors import FormatError, ValidationError

THRESHOLDS: tuple[float, ...] = (1.0, 2.0, 4.0)

NO_ESTIMATE_NOTE = "no valid disparity to score (every evaluated pixel is a hole)"
"""Why ``rms`` is None: the map has no finite, non-negative disparity on these pixels."""

KNOWN_SCALES = (
    "PFM: 1 (float disparities, Middlebury 2014)",
    "16-bit PNG: 256 (KITTI)",
    "8-bit PNG: 1 (Middlebury 2005/2006, e.g. aloeGT.png)",
    "PGM (Middlebury 2001): tsukuba 16, venus 8",
)
"""The ground-truth scale conventions :func:`infer_gt_scale` knows (and the PGM ones it
cannot tell apart)."""


@dataclass(frozen=True)
class DisparityScores:
    """Scores over one pixel set.

    Attributes:
        n_pixels: evaluated pixels (with ground truth, and in the mask if any).
        bad: {threshold px: share of evaluated pixels missing or off by more than it}, 0..1.
        density: share of evaluated pixels with an estimate, 0..1.
        rms: px, over evaluated pixels with an estimate (NaN when there are none).
    """

    n_pixels: int
    bad: dict[float, float]
    density: float
    rms: float

    def to_dict(self) -> dict[str, float | int | str | None]:
        """``{"n_pixels", "bad-1", "bad-2", "bad-4", "density", "rms"}`` (shares 0..1, px).

        Without any estimate ``rms`` is None and ``rms_note`` says why (valid JSON).
        """
        out: dict[str, float | int | str | None] = {"n_pixels": self.n_pixels}
        for t, v in self.bad.items():
            out[f"bad-{t:g}"] = v
        out["density"] = self.density
        if math.isfinite(self.rms):
            out["rms"] = self.rms
        else:
            out["rms"] = None
            out["rms_note"] = NO_ESTIMATE_NOTE
        return out


@dataclass(frozen=True)
class StereoEvaluation:
    """Scores over all pixels with ground truth and, given a mask, the non-occluded ones.

    Attributes:
        all: scores over every pixel with ground truth.
        nonocc: scores over the non-occluded ones (with a mask), else None.
        n_negative: pixels of the map holding a negative disparity (scored as holes).
    """

    all: DisparityScores
    nonocc: DisparityScores | None = None
    n_negative: int = 0

    def to_dict(self) -> dict[str, dict[str, float | int | str | None]]:
        """JSON-ready ``{"all": {...}, "nonocc": {...}}`` (nonocc only with a mask)."""
        out = {"all": self.all.to_dict()}
        if self.nonocc is not None:
            out["nonocc"] = self.nonocc.to_dict()
        return out


def _scores(
    err: np.ndarray, has: np.ndarray, sel: np.ndarray, thresholds: tuple[float, ...]
) -> DisparityScores:
    n = int(np.count_nonzero(sel))
    if n == 0:
        raise ValidationError("no pixel to evaluate: the ground truth (and mask) select none")
    est = sel & has
    e = err[est]
    bad = {float(t): float(n - np.count_nonzero(e <= t)) / n for t in thresholds}
    rms = float(np.sqrt(np.mean(e**2))) if e.size else float("nan")
    return DisparityScores(n, bad, float(np.count_nonzero(est)) / n, rms)


def evaluate_disparity(
    disparity: np.ndarray,
    gt: np.ndarray,
    *,
    gt_scale: float = 1.0,
    mask: np.ndarray | None = None,
    thresholds: tuple[float, ...] = THRESHOLDS,
) -> StereoEvaluation:
    """Score a disparity map against ground truth.

    Args:
        disparity: (h, w) float estimate, px; NaN or inf (or negative) = no estimate
            (negative ones are counted in ``n_negative``).
        gt: (h, w) ground truth as stored: ``gt / gt_scale`` is px; 0, negative, NaN or inf
            = unknown (not evaluated).
        gt_scale: the divisor of the stored values (tsukuba 16, venus 8, aloe 1).
        mask: optional (h, w) bool, True = non-occluded (adds the ``nonocc`` scores).
        thresholds: px, the ``bad-t`` thresholds.

    Returns:
        StereoEvaluation.

    Raises:
        ValidationError: shapes differ, non-numeric arrays, bad scale, or no ground truth.

    Example:
        >>> import numpy as np
        >>> ev = evaluate_disparity(np.array([[1.0, np.nan]]), np.array([[16, 32]]), gt_scale=16)
        >>> ev.all.bad[2.0], ev.all.density
        (0.5, 0.5)
    """
    d = np.asarray(disparity)
    g = np.asarray(gt)
    for name, a in (("disparity", d), ("gt", g)):
        if a.ndim != 2 or a.size == 0 or not np.issubdtype(a.dtype, np.number):
            raise ValidationError(f"`{name}` must be a non-empty numeric (h, w) map, got {a.shape}")
    if d.shape != g.shape:
        raise ValidationError(
            f"the disparity map is {d.shape[1]}x{d.shape[0]} but the ground truth is "
            f"{g.shape[1]}x{g.shape[0]} (width x height): they must match"
        )
    scale = check_positive(gt_scale, "gt_scale")
    truth = g.astype(np.float64) / scale
    with np.errstate(invalid="ignore"):
        known = np.isfinite(truth) & (truth > 0)
        est = d.astype(np.float64)
        finite = np.isfinite(est)
        has = finite & (est >= 0)
        n_negative = int(np.count_nonzero(finite & (est < 0)))
    err = np.where(has & known, np.abs(np.where(has, est, 0.0) - np.where(known, truth, 0.0)), 0.0)
    result_all = _scores(err, has, known, tuple(thresholds))
    if mask is None:
        return StereoEvaluation(result_all, n_negative=n_negative)
    m = np.asarray(mask)
    if m.shape != d.shape:
        raise ValidationError(f"`mask` must have shape {d.shape}, got {m.shape}")
    return StereoEvaluation(
        result_all,
        _scores(err, has, known & m.astype(bool), tuple(thresholds)),
        n_negative=n_negative,
    )


def _read_image(path: str | os.PathLike[str], what: str) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            img.load()
            arr = np.asarray(img)
    except FileNotFoundError:
        raise FormatError(f"{what} file not found", path=path) from None
    except (OSError, UnidentifiedImageError, ValueError, SyntaxError, EOFError) as exc:
        raise FormatError(f"cannot read the {what} image: {exc}", path=path) from None
    if arr.ndim == 3:
        if (
            arr.shape[2] >= 3
            and np.array_equal(arr[..., 0], arr[..., 1])
            and np.array_equal(arr[..., 0], arr[..., 2])
        ):
            arr = arr[..., 0]
        else:
            raise FormatError(
                f"the {what} image must be one-channel (grey), got {arr.shape}", path=path
            )
    if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.number):
        raise FormatError(f"the {what} image has unusable shape {arr.shape}", path=path)
    return arr


def read_ground_truth(path: str | os.PathLike[str], *, gt_scale: float = 1.0) -> np.ndarray:
    """Read a ground-truth disparity file into px.

    Args:
        path: PGM/PNG (values ``disparity * gt_scale``) or PFM (px, inf = unknown; the values
            are divided by ``gt_scale`` too, so leave it 1).
        gt_scale: the divisor of the stored values.

    Returns:
        (h, w) float64 px; NaN where unknown (stored 0 or inf).

    Raises:
        FormatError: unreadable or not a grey image; ValidationError: bad ``gt_scale``.
    """
    scale = check_positive(gt_scale, "gt_scale")
    if Path(path).suffix.lower() == ".pfm":
        from meshwright.io.pfm import read_disparity_pfm

        raw = read_disparity_pfm(path).astype(np.float64)
    else:
        raw = _read_image(path, "ground truth").astype(np.float64)
    out = raw / scale
    with np.errstate(invalid="ignore"):
        out[~(np.isfinite(out) & (out > 0))] = np.nan
    return out


def infer_gt_scale(path: str | os.PathLike[str]) -> tuple[float, str]:
    """The divisor of a ground-truth file's values, from its type, and why.

    Returns:
        (scale, reason): PFM 1 (float disparities), 16-bit PNG 256 (KITTI: disparity x 256),
        8-bit PNG 1 (Middlebury 2005/2006: the value is the disparity in px).

    Raises:
        ValidationError: a PGM (Middlebury 2001 scenes differ: tsukuba 16, venus 8) or
            another type whose convention is not known; the message lists the known ones.
        FormatError: the file is missing or not an image.
    """
    source = Path(path)
    known = "; ".join(KNOWN_SCALES)
    if source.suffix.lower() == ".pfm":
        return 1.0, "PFM holds float disparities in px"
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(source) as img:
            fmt, mode = img.format, img.mode
    except FileNotFoundError:
        raise FormatError("ground truth file not found", path=source) from None
    except (OSError, UnidentifiedImageError, ValueError, SyntaxError) as exc:
        raise FormatError(f"cannot read the ground truth image: {exc}", path=source) from None
    if fmt == "PNG" and mode.startswith("I"):
        return 256.0, "16-bit PNG: KITTI convention, value = disparity x 256"
    if fmt == "PNG" and mode in ("L", "P", "LA", "RGB", "RGBA"):
        return 1.0, "8-bit PNG: Middlebury 2005/2006 convention, value = disparity in px"
    if fmt == "PPM":
        raise ValidationError(
            f"{source.name}: the scale of PGM ground truth differs between data sets "
            f"(Middlebury 2001: tsukuba 16, venus 8); give it with --gt-scale. Known "
            f"conventions: {known}"
        )
    raise ValidationError(
        f"{source.name}: no known ground-truth scale for {fmt or 'this'} files; give it with "
        f"--gt-scale. Known conventions: {known}"
    )


def read_nonocc_mask(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a non-occlusion mask image: (h, w) bool, True where the pixel is 255.

    Raises:
        FormatError: unreadable, not grey, or with no 255 pixel.
    """
    arr = _read_image(path, "mask")
    m = arr == 255
    if not m.any():
        raise FormatError("the mask has no pixel of value 255 (= non-occluded)", path=path)
    return m
