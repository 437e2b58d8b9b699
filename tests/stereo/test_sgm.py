"""SGBM with derived parameters: range estimate, parameter rules, disparities vs ground truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.evaluate.stereo import evaluate_disparity
from meshwright.stereo.sgm import (
    DisparityRange,
    SgmParams,
    compute_disparity,
    derive_block_size,
    derive_sgm_params,
    estimate_disparity_range,
    round_up_16,
    seed_sgm_params,
)


def planes_pair(
    *, d_back: int = 8, d_front: int = 20, size: tuple[int, int] = (160, 224), seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A rectified pair of two textured fronto-parallel planes with exact ground truth.

    A square at disparity ``d_front`` px floats in front of a background at ``d_back`` px.

    Returns:
        left, right: (h, w, 3) uint8 RGB; gt: (h, w) float64 left disparity, px;
        occluded: (h, w) bool, left pixels the right camera does not see.
    """
    h, w = size
    rng = np.random.default_rng(seed)
    pad = d_front + 2

    def texture() -> np.ndarray:
        noise = rng.integers(0, 256, (h, w + 2 * pad, 3)).astype(np.float32)
        return np.clip(cv2.GaussianBlur(noise, (0, 0), 1.0) * 1.5 - 64, 0, 255).astype(np.uint8)

    back, front = texture(), texture()
    x0, x1, y0, y1 = w // 3, 2 * w // 3, h // 4, 3 * h // 4
    xs = np.arange(w)
    left = back[:, pad : pad + w].copy()
    left[y0:y1, x0:x1] = front[y0:y1, pad + x0 : pad + x1]
    right = back[:, pad + d_back : pad + d_back + w].copy()
    xr0, xr1 = x0 - d_front, x1 - d_front
    right[y0:y1, xr0:xr1] = front[y0:y1, pad + x0 : pad + x1]
    gt = np.full((h, w), float(d_back))
    gt[y0:y1, x0:x1] = d_front
    occluded = np.zeros((h, w), dtype=bool)
    occluded[y0:y1] = (xs >= xr0 + d_back) & (xs < x0)
    occluded[:, :d_back] = True  # background seen left of the right image's border
    return left, right, gt, occluded


def test_planes_pair_is_consistent() -> None:
    left, right, gt, occluded = planes_pair()
    for y, x in [(10, 50), (80, 100), (80, 140), (150, 200)]:
        if not occluded[y, x]:
            assert np.array_equal(left[y, x], right[y, x - int(gt[y, x])])


def test_range_estimate_covers_the_ground_truth() -> None:
    left, right, _, _ = planes_pair()
    rng = estimate_disparity_range(left, right)
    assert rng.min_disparity == 0
    assert rng.num_disparities % 16 == 0
    assert rng.max_disparity >= 20 and rng.max_disparity <= 64
    assert rng.n_matches > 50


def test_derived_parameters_follow_the_rules() -> None:
    left, right, _, _ = planes_pair()
    p = derive_sgm_params(left, right, max_disparity=30)
    assert (p.min_disparity, p.num_disparities) == (0, 32)
    b = p.block_size
    assert b == derive_block_size(left) == 3
    assert (p.p1, p.p2) == (8 * 3 * b * b, 32 * 3 * b * b)
    grey = derive_sgm_params(left[..., 0], right[..., 0], max_disparity=30)
    assert (grey.p1, grey.p2) == (8 * b * b, 32 * b * b)
    flat = np.full((64, 64), 128, np.uint8)
    assert derive_block_size(flat) == 5
    assert round_up_16(16) == 16 and round_up_16(17) == 32 and round_up_16(0) == 16
    seed = seed_sgm_params(40)
    assert (seed.block_size, seed.p1, seed.p2, seed.num_disparities) == (5, 600, 2400, 48)


def test_disparities_match_the_planes() -> None:
    left, right, gt, occluded = planes_pair()
    res = compute_disparity(left, right)
    assert res.left.dtype == np.float32 and res.right is not None
    band = 8  # the padded border band is matched where the disparity allows it (x >= d)
    scores = evaluate_disparity(res.left[:, band:], gt[:, band:], mask=~occluded[:, band:]).nonocc
    assert scores is not None
    assert scores.bad[1.0] < 0.02  # holes count as bad
    assert scores.rms < 1.0  # a few hundred outliers at the square's edges
    inside = np.abs(res.left[60:100, 100:140] - 20)
    assert np.nanmedian(inside) < 0.1
    # the right view: d_R(x - d) = d on the visible front square
    assert np.nanmedian(res.right[60:100, 60:100]) == pytest.approx(20, abs=0.1)
    assert not res.left.flags.writeable


def test_bad_pairs_raise() -> None:
    left, right, _, _ = planes_pair()
    with pytest.raises(ValidationError, match="differs in size"):
        compute_disparity(left, right[:, :-1])
    with pytest.raises(ValidationError, match="uint8"):
        compute_disparity(left.astype(np.float32), right)
    with pytest.raises(ValidationError, match="shape"):
        compute_disparity(left[..., :2], right[..., :2])
    with pytest.raises(ValidationError, match="multiple of 16"):
        SgmParams(0, 20, 5, 10, 20)
    with pytest.raises(ValidationError, match="max_disparity"):
        derive_sgm_params(left, right, max_disparity=0)


def test_textureless_pair_has_no_disparity() -> None:
    flat = np.full((120, 160, 3), 90, np.uint8)
    with pytest.raises(DegenerateGeometryError, match="no disparity found"):
        estimate_disparity_range(flat, flat)
    with pytest.raises(DegenerateGeometryError, match="no disparity found"):
        compute_disparity(flat, flat, derive_sgm_params(flat, flat, max_disparity=20))


def test_given_range_is_used() -> None:
    left, right, _, _ = planes_pair()
    p = derive_sgm_params(left, right, disparity_range=DisparityRange(-16, 48))
    assert (p.min_disparity, p.num_disparities) == (-16, 48)
    res = compute_disparity(left, right, p, with_right=False)
    assert res.right is None
    assert np.nanmedian(res.left[60:100, 80:140]) == pytest.approx(20, abs=0.1)
