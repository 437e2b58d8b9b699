"""Semi-global matching (seed 003 f, eq. 7) with OpenCV's StereoSGBM, parameters derived.

The seed runs SGM with a fixed disparity range and fixed penalties. Here the parameters come
from the pair itself (:func:`derive_sgm_params`):

- the disparity range from sparse ORB matches that lie on the same row (rectified pairs) and
  a coarse dense SGBM of a ~256 px wide copy (ORB misses smooth near surfaces: on aloe its
  98th percentile is 115 px for a true maximum of 211), low/high percentiles widened by a
  margin, ``num_disparities`` rounded up to a multiple of 16;
- the block size from the image size and texture (odd, 3 for small well-textured images,
  larger for big or weakly textured ones);
- the penalties of eq. 7 as ``P1 = 8 c b^2`` and ``P2 = 32 c b^2`` (``c`` channels, ``b`` block).

:func:`seed_sgm_params` gives the plain fixed setting (block 5, uniqueness 10, speckle 100/2,
the reference of LIBRARIES.md). :func:`compute_disparity` runs the left matcher and, for the
left-right check, the right matcher (``cv2.ximgproc.createRightMatcher``) and returns float32
disparities with NaN where invalid, in pixels: left ``d = u_left - u_right``, right view
``d_R = u_left - u_right`` at the right pixel (both positive). The images are padded so that
the left border band, which OpenCV leaves empty, is matched as far as the disparities allow.

Resource guard: :func:`sgbm_memory` estimates the matcher's peak memory from the image size,
the disparity range, the mode and the border padding, and :func:`check_sgbm_resources` refuses
(:func:`meshwright.core.resources.check_memory`) a setting beyond the memory budget before
OpenCV allocates anything; a maximum disparity of the image width or more is refused as
meaningless. Measured on tsukuba (384 x 288, padded, 2 threads): 3way and sgbm ~23 B per padded
column and disparity (a few rows of costs per thread), hh and hh4 ~2.4 B per pixel, padded
column and disparity (the whole cost volume: ``H * W * D`` 16-bit costs and sums).

Hand-written: only the parameter rules, the row-constrained range estimate and the memory
estimate; the matching is OpenCV's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from meshwright.core.checks import frozen
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.resources import check_memory, memory_budget

SgmMode = Literal["3way", "hh", "sgbm", "hh4"]

_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}
MODES: tuple[str, ...] = tuple(_MODES)


@dataclass(frozen=True)
class DisparityRange:
    """A disparity search range estimated from sparse matches.

    Attributes:
        min_disparity: smallest disparity searched, px (int, may be negative).
        num_disparities: number of disparities searched, a positive multiple of 16.
        n_matches: row-consistent feature matches the estimate used (0 when given by hand).
    """

    min_disparity: int
    num_disparities: int
    n_matches: int = 0

    @property
    def max_disparity(self) -> int:
        """Largest disparity searched, px."""
        return self.min_disparity + self.num_disparities - 1


@dataclass(frozen=True)
class SgmParams:
    """StereoSGBM settings (all lengths in pixels).

    Attributes:
        min_disparity, num_disparities: the search range (num a multiple of 16).
        block_size: odd matching window side.
        p1, p2: eq. 7 penalties for disparity changes of 1 and of more than 1.
        uniqueness: percent margin by which the best cost must beat the second best.
        speckle_window, speckle_range: OpenCV's built-in speckle filter (0 = off; meshwright's
            own speckle step is in :mod:`meshwright.stereo.reliability`).
        pre_filter_cap: clip of the x-derivative prefilter (0 = OpenCV's default, 15 inside;
            31 measured best on tsukuba/venus with the refinement).
        mode: "3way", "hh" (full 8-path), "sgbm" (5-path) or "hh4".
    """

    min_disparity: int
    num_disparities: int
    block_size: int
    p1: int
    p2: int
    uniqueness: int = 10
    speckle_window: int = 0
    speckle_range: int = 0
    pre_filter_cap: int = 31
    mode: SgmMode = "3way"

    def __post_init__(self) -> None:
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ValidationError(
                f"`num_disparities` must be a positive multiple of 16, got {self.num_disparities}"
            )
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ValidationError(f"`block_size` must be odd and >= 1, got {self.block_size}")
        if not 0 <= self.p1 < self.p2:
            raise ValidationError(f"need 0 <= p1 < p2, got p1={self.p1}, p2={self.p2}")
        if self.mode not in _MODES:
            raise ValidationError(f"`mode` must be one of {sorted(_MODES)}, got {self.mode!r}")


@dataclass(frozen=True, eq=False)
class SgmResult:
    """Disparities of one rectified pair.

    Attributes:
        left: (h, w) float32 left-view disparity, px; NaN where the matcher found none.
        right: (h, w) float32 right-view disparity (positive), px; NaN where none; None when
            the right matcher was not run.
        params: the settings used.
        padded: True when the images were padded so the border bands could be matched.
    """

    left: np.ndarray
    right: np.ndarray | None
    params: SgmParams
    padded: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "left", frozen(np.asarray(self.left)))
        if self.right is not None:
            object.__setattr__(self, "right", frozen(np.asarray(self.right)))


#: Bytes per padded column and disparity of the row-wise modes (3way: per thread), and per
#: pixel, padded column and disparity of the full-volume modes (hh, hh4); measured values
#: (module docstring) rounded up.
_ROW_BYTES = {"3way": 16.0, "sgbm": 32.0}
_VOLUME_BYTES = {"hh": 3.0, "hh4": 3.0}
#: Bytes per pixel of the float maps, masks and refinement around the matcher.
_PIXEL_BYTES = 96.0


def sgbm_memory(
    shape: tuple[int, ...],
    num_disparities: int,
    *,
    min_disparity: int = 0,
    mode: str = "3way",
    pad_borders: bool = True,
    threads: int | None = None,
) -> int:
    """Estimated peak memory of one SGBM run (left or right matcher) plus the maps around it.

    Args:
        shape: the image shape (h, w[, c]).
        num_disparities: disparities searched (count).
        min_disparity: smallest disparity, px.
        mode: SGBM mode ("3way", "sgbm", "hh", "hh4").
        pad_borders: the images are padded by the largest |disparity| on both sides
            (:func:`compute_disparity`).
        threads: OpenCV's threads (3way keeps buffers per thread); default
            ``cv2.getNumThreads()``.

    Returns:
        bytes: ``W' D b_row`` (3way: times the threads) or ``H W' D b_volume`` (hh, hh4) plus
        ``H W b_pixel``, with ``W'`` the padded width and ``D`` the number of disparities.
    """
    h, w = int(shape[0]), int(shape[1])
    d = int(num_disparities)
    pad = max(abs(min_disparity), abs(min_disparity + d - 1)) if pad_borders else 0
    width = w + 2 * pad
    extra = _PIXEL_BYTES * h * w
    if mode in _VOLUME_BYTES:
        return int(_VOLUME_BYTES[mode] * h * width * d + extra)
    n_threads = max(1, cv2.getNumThreads() if threads is None else int(threads))
    per_row = _ROW_BYTES.get(mode, 32.0) * (n_threads if mode == "3way" else 1)
    return int(per_row * width * d + extra)


def check_disparity_limit(width: int, max_disparity: int, *, option: str = "max_disparity") -> None:
    """Refuse a maximum disparity of the image width or more (it matches nothing).

    Raises:
        ValidationError: naming ``option``, the width and a sane range.
    """
    if int(max_disparity) >= int(width):
        raise ValidationError(
            f"{option} {int(max_disparity)} px is not below the image width {int(width)} px: "
            f"no pixel can be matched that far; use at most {int(width) - 1} px (scenes "
            f"rarely exceed a third of the width, about {max(1, int(width) // 3)} px), or leave "
            "it out to estimate the range from the images"
        )


def check_sgbm_resources(
    shape: tuple[int, ...],
    params: SgmParams,
    *,
    pad_borders: bool = True,
    option: str | None = None,
) -> int:
    """Refuse SGBM settings whose estimated memory (:func:`sgbm_memory`) exceeds the budget.

    Args:
        shape: the image shape (h, w[, c]).
        params: the settings to run.
        pad_borders: as in :func:`compute_disparity`.
        option: the option named in the message (default: the disparity range).

    Returns:
        the estimate in bytes.

    Raises:
        ValidationError: the largest disparity searched is not below the image width.
        ResourceError: the estimate exceeds the memory budget; the message names the largest
            maximum disparity that fits (and the row-wise mode for hh / hh4).
    """
    h, w = int(shape[0]), int(shape[1])
    top = params.min_disparity + params.num_disparities - 1
    shown = option or (
        f"disparities {params.min_disparity}..{top} px ({params.num_disparities} searched)"
    )
    check_disparity_limit(w, params.min_disparity + params.num_disparities - 16, option=shown)

    def need(num: int) -> int:
        return sgbm_memory(
            shape,
            num,
            min_disparity=params.min_disparity,
            mode=params.mode,
            pad_borders=pad_borders,
        )

    estimate = need(params.num_disparities)
    if estimate > memory_budget():
        fits = 0
        while fits + 16 < w and need(fits + 16) <= memory_budget():
            fits += 16
        if fits:
            advice = f"search at most about {fits - 1} px (--max-disparity)"
            if params.mode in _VOLUME_BYTES:
                advice += " or use --mode 3way (row by row, no full cost volume)"
        else:
            advice = "even 16 disparities do not fit: give more --memory or use smaller images"
        check_memory(
            estimate,
            option=shown,
            what=f"SGBM ({params.mode}) on {w}x{h} px images",
            advice=advice,
        )
    return estimate


def check_pair(left: object, right: object) -> tuple[np.ndarray, np.ndarray]:
    """Validate a rectified pair: same shape, (h, w) or (h, w, 3) uint8 (RGB).

    Returns:
        the two images as read-only uint8 arrays.

    Raises:
        ValidationError: wrong dtype or rank, different sizes, or images too small to match.
    """
    arrays = []
    for name, img in (("left", left), ("right", right)):
        arr = np.asarray(img)
        if arr.dtype != np.uint8:
            raise ValidationError(f"`{name}` image must be uint8, got {arr.dtype}")
        if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3):
            raise ValidationError(
                f"`{name}` image must have shape (h, w) or (h, w, 3), got {arr.shape}"
            )
        if min(arr.shape[:2]) < 16:
            raise ValidationError(
                f"`{name}` image is {arr.shape[:2]}: at least 16x16 pixels needed"
            )
        arrays.append(frozen(arr))
    if arrays[0].shape != arrays[1].shape:
        raise ValidationError(
            f"the stereo pair differs in size: left {arrays[0].shape}, right {arrays[1].shape}; "
            "rectify both images to the same size first"
        )
    return arrays[0], arrays[1]


def to_opencv(image: np.ndarray) -> np.ndarray:
    """(h, w[, 3]) uint8 RGB to OpenCV's order (BGR for colour; grey unchanged)."""
    return (
        cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else np.ascontiguousarray(image)
    )


def _grey(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else np.asarray(image)


def round_up_16(n: float) -> int:
    """Smallest positive multiple of 16 that is >= ``n``."""
    return max(16, int(np.ceil(n / 16.0)) * 16)


def textured_fraction(image: np.ndarray, *, window: int = 5, min_gradient: float = 1.0) -> float:
    """Share of pixels whose ``window``-px neighbourhood has a mean |dI/dx| of at least
    ``min_gradient`` grey levels per px (matching needs texture), 0..1."""
    g = _grey(np.asarray(image)).astype(np.float32)
    grad = np.abs(cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)) / 4.0
    return float((cv2.blur(grad, (window, window)) >= min_gradient).mean())


def _require_texture(image: np.ndarray) -> None:
    share = textured_fraction(image)
    if share < 0.01:
        raise DegenerateGeometryError(
            f"no disparity found: only {share:.1%} of the left image has texture (flat, "
            "overexposed or blank image?); stereo matching needs texture"
        )


def _orb_disparities(left: np.ndarray, right: np.ndarray, max_row_error: float) -> np.ndarray:
    orb = cv2.ORB.create(nfeatures=2000)
    kl, dl = orb.detectAndCompute(_grey(left), None)
    kr, dr = orb.detectAndCompute(_grey(right), None)
    disp: list[float] = []
    if dl is not None and dr is not None and len(kl) and len(kr):
        for m in cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(dl, dr):
            (xl, yl), (xr, yr) = kl[m.queryIdx].pt, kr[m.trainIdx].pt
            if abs(yl - yr) <= max_row_error:
                disp.append(xl - xr)
    return np.asarray(disp, dtype=np.float64)


def _coarse_disparities(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Dense consistent disparities of a ~256 px wide copy (0 .. w/3), in full-size px."""
    h, w = left.shape[:2]
    f = max(1, int(np.ceil(w / 256)))
    size = (max(16, w // f), max(16, h // f))
    ls = cv2.resize(to_opencv(left), size, interpolation=cv2.INTER_AREA)
    rs = cv2.resize(to_opencv(right), size, interpolation=cv2.INTER_AREA)
    c = 3 if left.ndim == 3 else 1
    matcher = cv2.StereoSGBM.create(
        minDisparity=0,
        numDisparities=round_up_16(size[0] / 3),
        blockSize=3,
        P1=8 * c * 9,
        P2=32 * c * 9,
        disp12MaxDiff=1,
        uniquenessRatio=15,
        speckleWindowSize=50,
        speckleRange=1,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    raw = matcher.compute(ls, rs)
    return raw[raw >= 0].astype(np.float64) / 16.0 * f


def estimate_disparity_range(
    left: np.ndarray,
    right: np.ndarray,
    *,
    margin: float = 0.15,
    max_row_error: float = 1.0,
    min_matches: int = 12,
) -> DisparityRange:
    """Estimate the disparity range of a rectified pair.

    Two sources, because each misses what the other sees: cross-checked ORB matches whose rows
    differ by at most ``max_row_error`` px (precise, but sparse on smooth near surfaces), and a
    left-right-checked SGBM of a ~256 px wide copy searching up to a third of its width (dense,
    coarse). The range spans the smaller low and the larger high percentile of the two (ORB:
    2nd and 98th, coarse: 1st and 99.5th), widened by ``margin`` of its upper end (at least
    4 px) on both sides. The lower end stays at 0 unless 5 % of the ORB matches are negative
    or the whole scene lies beyond 32 px.

    Args:
        left, right: (h, w) or (h, w, 3) uint8 RGB rectified images of one size.
        margin: relative widening of the range (unitless).
        max_row_error: px; matches off the row are not rectified correspondences.
        min_matches: fewer row-consistent ORB matches and fewer coarse disparities than this
            (times 20) is an error.

    Returns:
        DisparityRange with ``num_disparities`` a multiple of 16.

    Raises:
        ValidationError: a bad pair (see :func:`check_pair`).
        DegenerateGeometryError: no disparity found (no texture, or not a rectified pair):
            pass the range by hand (``max_disparity``).
    """
    left, right = check_pair(left, right)
    _require_texture(left)
    sparse = _orb_disparities(left, right, max_row_error)
    dense = _coarse_disparities(left, right)
    lows, highs = [], []
    if sparse.size >= min_matches:
        lo, hi = np.percentile(sparse, [2.0, 98.0])
        lows.append(lo)
        highs.append(hi)
    if dense.size >= 20 * min_matches:
        lo, hi = np.percentile(dense, [1.0, 99.5])
        lows.append(lo)
        highs.append(hi)
    if not highs:
        raise DegenerateGeometryError(
            f"no disparity found: only {sparse.size} feature matches lie on the same rows "
            f"and {dense.size} coarse pixels match; are the images a rectified stereo pair "
            "with texture? If so, give the maximum disparity by hand"
        )
    lo, hi = min(lows), max(highs)
    if lo < 0 and np.count_nonzero(sparse < 0) < 0.05 * sparse.size:
        lo = 0.0  # a few negative matches are mismatches (repetitive texture), not geometry
    pad = max(4.0, margin * max(abs(hi), abs(lo)))
    d_min = int(np.floor(lo - pad))
    if lo >= 0 and d_min < 32:  # no negative matches, small offset: search from 0
        d_min = 0
    d_max = int(np.ceil(hi + pad))
    return DisparityRange(d_min, round_up_16(d_max - d_min + 1), int(sparse.size))


def image_texture(image: np.ndarray) -> float:
    """Median absolute horizontal gradient of the grey image, grey levels per px."""
    g = _grey(np.asarray(image)).astype(np.float32)
    return float(np.median(np.abs(np.diff(g, axis=1))))


def derive_block_size(image: np.ndarray) -> int:
    """Odd SGBM block size from the image size and texture.

    3 px for images up to about one megapixel with texture (median |dI/dx| >= 2 grey levels);
    +2 above one megapixel, +2 for weak texture; at most 9.
    """
    h, w = image.shape[:2]
    b = 3
    if h * w > 1_000_000:
        b += 2
    if image_texture(image) < 2.0:
        b += 2
    return min(b, 9)


def derive_sgm_params(
    left: np.ndarray,
    right: np.ndarray,
    *,
    disparity_range: DisparityRange | None = None,
    max_disparity: int | None = None,
    mode: SgmMode = "3way",
    uniqueness: int = 10,
) -> SgmParams:
    """SGBM parameters derived from the pair (see the module docstring).

    Args:
        left, right: (h, w) or (h, w, 3) uint8 RGB rectified images of one size.
        disparity_range: the search range; None estimates it (:func:`estimate_disparity_range`)
            unless ``max_disparity`` is given.
        max_disparity: px; search ``[0, max_disparity]`` (rounded up to 16 disparities).
        mode: SGBM path mode.
        uniqueness: percent, see :class:`SgmParams`.

    Returns:
        SgmParams with ``p1 = 8 c b^2``, ``p2 = 32 c b^2``.

    Raises:
        ValidationError: a bad pair, or a ``max_disparity`` below 1 or not below the width.
        DegenerateGeometryError: the range cannot be estimated.
    """
    left, right = check_pair(left, right)
    if disparity_range is None:
        if max_disparity is not None:
            if int(max_disparity) < 1:
                raise ValidationError(f"`max_disparity` must be >= 1 px, got {max_disparity}")
            check_disparity_limit(left.shape[1], int(max_disparity), option="`max_disparity`")
            disparity_range = DisparityRange(0, round_up_16(int(max_disparity) + 1))
        else:
            disparity_range = estimate_disparity_range(left, right)
    b = derive_block_size(left)
    c = 3 if left.ndim == 3 else 1
    return SgmParams(
        min_disparity=disparity_range.min_disparity,
        num_disparities=disparity_range.num_disparities,
        block_size=b,
        p1=8 * c * b * b,
        p2=32 * c * b * b,
        uniqueness=uniqueness,
        mode=mode,
    )


def seed_sgm_params(num_disparities: int = 64, *, channels: int = 3) -> SgmParams:
    """The plain fixed setting: block 5, P1 = 8 c 25, P2 = 32 c 25, uniqueness 10,
    OpenCV speckle filter 100 px / 2 px, OpenCV's default prefilter cap, 3-way; search
    ``[0, num_disparities)`` (LIBRARIES.md's reference SGBM)."""
    return SgmParams(
        min_disparity=0,
        num_disparities=round_up_16(num_disparities),
        block_size=5,
        p1=8 * channels * 25,
        p2=32 * channels * 25,
        uniqueness=10,
        speckle_window=100,
        speckle_range=2,
        pre_filter_cap=0,
        mode="3way",
    )


def create_matcher(params: SgmParams) -> cv2.StereoSGBM:
    """An OpenCV StereoSGBM left matcher with ``params`` (left-right check off)."""
    return cv2.StereoSGBM.create(
        minDisparity=params.min_disparity,
        numDisparities=params.num_disparities,
        blockSize=params.block_size,
        P1=params.p1,
        P2=params.p2,
        disp12MaxDiff=-1,
        preFilterCap=params.pre_filter_cap,
        uniquenessRatio=params.uniqueness,
        speckleWindowSize=params.speckle_window,
        speckleRange=params.speckle_range,
        mode=_MODES[params.mode],
    )


def fixed_to_float(raw: np.ndarray, *, invalid_below: int) -> np.ndarray:
    """OpenCV 16x fixed-point disparities to float32 px, NaN where ``raw < invalid_below``."""
    out = raw.astype(np.float32) / 16.0
    out[raw < invalid_below] = np.nan
    return out


def compute_disparity(
    left: np.ndarray,
    right: np.ndarray,
    params: SgmParams | None = None,
    *,
    with_right: bool = True,
    pad_borders: bool = True,
) -> SgmResult:
    """Run SGBM on a rectified pair.

    OpenCV leaves the left band of ``min_disparity + num_disparities - 1`` columns without
    disparity (the search would leave the right image). With ``pad_borders`` both images are
    padded with black columns on both sides first, so a pixel there still finds its match
    when its disparity is small enough (on aloe: 19 % of the pixels, bad-2 31 % -> 7 %).

    Args:
        left, right: (h, w) or (h, w, 3) uint8 RGB rectified images of one size.
        params: settings; None derives them (:func:`derive_sgm_params`).
        with_right: also run the right matcher (needed by the left-right check).
        pad_borders: match the border bands too (see above); False is OpenCV's plain output.

    Returns:
        SgmResult: float32 disparities in px, NaN where invalid.

    Raises:
        ValidationError: a bad pair, or a disparity range reaching the image width.
        ResourceError: the estimated memory (:func:`sgbm_memory`) exceeds the budget.
        DegenerateGeometryError: no disparity found: the left image has no texture (under
            1 % of it, see :func:`textured_fraction`), the range cannot be estimated
            (``params`` None), or the matcher rejects every pixel.
    """
    left, right = check_pair(left, right)
    _require_texture(left)
    if params is None:
        params = derive_sgm_params(left, right)
    check_sgbm_resources(left.shape, params, pad_borders=pad_borders)
    matcher = create_matcher(params)
    lcv, rcv = to_opencv(left), to_opencv(right)
    w = lcv.shape[1]
    n = 0
    if pad_borders:
        n = max(abs(params.min_disparity), abs(params.min_disparity + params.num_disparities - 1))
        lcv = cv2.copyMakeBorder(lcv, 0, 0, n, n, cv2.BORDER_CONSTANT, value=0)
        rcv = cv2.copyMakeBorder(rcv, 0, 0, n, n, cv2.BORDER_CONSTANT, value=0)
    invalid = params.min_disparity * 16
    dl = fixed_to_float(matcher.compute(lcv, rcv)[:, n : n + w], invalid_below=invalid)
    if not np.isfinite(dl).any():
        raise DegenerateGeometryError(
            "no disparity found: the matcher rejected every pixel (no texture, or the images "
            "are not a rectified pair)"
        )
    dr = None
    if with_right:
        right_matcher = cv2.ximgproc.createRightMatcher(matcher)
        raw = right_matcher.compute(rcv, lcv)[:, n : n + w]
        # the right matcher searches [-(min + num - 1), -min]; it marks invalid pixels
        # with (-(min + num - 1) - 1) * 16
        dr = raw.astype(np.float32) / -16.0
        dr[raw <= -(params.min_disparity + params.num_disparities) * 16] = np.nan
    return SgmResult(dl, dr, params, padded=pad_borders)
