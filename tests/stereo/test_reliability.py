"""Unreliable disparity detection: each test's mask against known occlusions and speckles."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.stereo.reliability import (
    apply_mask,
    detect_unreliable,
    left_right_mask,
    speckle_mask,
    uniqueness_mask,
)
from meshwright.stereo.sgm import compute_disparity, derive_sgm_params
from tests.stereo.test_sgm import planes_pair


def test_left_right_check_on_hand_made_maps() -> None:
    dl = np.array([[np.nan, 1.0, 2.0, 2.0, 0.0]], dtype=np.float32)
    dr = np.array([[1.0, 2.0, 2.0, np.nan, 0.0]], dtype=np.float32)
    # x=1: x-d=0 -> dr 1 ok; x=2: x-d=0 -> 1 vs 2 ok (|1| <= 1); x=3: x-d=1 -> 2 ok;
    # x=4: x-d=4 -> 0 ok
    assert left_right_mask(dl, dr).tolist() == [[False, False, False, False, False]]
    dl2 = np.array([[3.0, 0.0, 4.0, 1.0]], dtype=np.float32)
    dr2 = np.array([[np.nan, 5.0, 1.0, 1.0]], dtype=np.float32)
    # x=0: off image; x=1: 5 vs 0; x=2: x-d=-2 off; x=3: x-d=2 -> 1 ok
    assert left_right_mask(dl2, dr2).tolist() == [[True, True, True, False]]
    assert left_right_mask(dl2, dr2, max_diff=5.0).tolist() == [[True, False, True, False]]
    # a right pixel without disparity fails, except in the right matcher's border band
    dl3 = np.array([[0.0, 0.0, 0.0, 0.0]], dtype=np.float32)
    dr3 = np.full((1, 4), np.nan, dtype=np.float32)
    assert left_right_mask(dl3, dr3).tolist() == [[True] * 4]
    assert left_right_mask(dl3, dr3, right_border=2).tolist() == [[True, True, False, False]]


def test_left_right_check_flags_the_occlusions() -> None:
    left, right, gt, occluded = planes_pair()
    res = compute_disparity(left, right, derive_sgm_params(left, right, max_disparity=30))
    masks = detect_unreliable(res)
    band = res.params.num_disparities
    occ = occluded[:, band:]
    rejected = ~masks.reliable[:, band:]
    assert rejected[occ].mean() > 0.9  # occluded strip: (almost) all flagged
    assert rejected[~occ].mean() < 0.03  # visible pixels: (almost) all kept
    kept = apply_mask(res.left, ~masks.reliable)
    err = np.abs(kept - gt)[np.isfinite(kept)]
    assert np.mean(err > 1) < 0.006  # what survives is right (measured 0.0033)
    f = masks.fractions()
    assert f["reliable"] == pytest.approx(masks.reliable.mean())
    assert f["border"] == 0.0  # padded: the border band was matched too


def test_uniqueness_mask_separates_the_border_band() -> None:
    left, right, _, _ = planes_pair()
    params = derive_sgm_params(left, right, max_disparity=30)
    res = compute_disparity(left, right, params, pad_borders=False)
    unique, border = uniqueness_mask(res)
    assert border[:, :20].all()  # OpenCV's plain output: no disparity in the band
    assert not (unique & border).any()
    assert np.array_equal(unique | border, np.isnan(res.left))
    assert not border[:, res.params.num_disparities :].any()


def test_speckles_are_found_and_large_regions_kept() -> None:
    d = np.full((40, 40), 10.0, dtype=np.float32)
    d[5:8, 5:8] = 30.0  # 9 px speckle
    d[20:35, 20:35] = 25.0  # 225 px region
    d[0, 0] = np.nan
    m = speckle_mask(d, max_size=50)
    assert m.sum() == 9 and m[5:8, 5:8].all()
    assert not m[0, 0]
    assert speckle_mask(d, max_size=300)[20:35, 20:35].all()
    # a smooth ramp is one region however long
    ramp = np.tile(np.arange(40, dtype=np.float32) * 0.5, (40, 1))
    assert not speckle_mask(ramp, max_size=100).any()


def test_bad_input_raises() -> None:
    with pytest.raises(ValidationError, match="differ in shape"):
        left_right_mask(np.zeros((3, 4), np.float32), np.zeros((3, 5), np.float32))
    with pytest.raises(ValidationError, match="float"):
        speckle_mask(np.zeros((3, 4), np.int16))
    with pytest.raises(ValidationError, match="max_diff"):
        left_right_mask(np.zeros((3, 4), np.float32), np.zeros((3, 4), np.float32), max_diff=0)
    with pytest.raises(ValidationError, match="rejected"):
        apply_mask(np.zeros((3, 4), np.float32), np.zeros((4, 3), bool))
