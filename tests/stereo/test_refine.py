"""Refinement: hole filling, the seed's eq. 8 and the edge-preserving filters, on ground truth."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.evaluate.stereo import evaluate_disparity
from meshwright.stereo.refine import METHODS, fill_holes, refine_disparity, stereo_disparity
from meshwright.stereo.sgm import compute_disparity, seed_sgm_params
from tests.stereo.test_sgm import planes_pair


def test_fill_holes_favours_the_background() -> None:
    d = np.array(
        [[5.0, np.nan, np.nan, 9.0], [np.nan, 3.0, np.nan, np.nan], [np.nan] * 4],
        dtype=np.float32,
    )
    out = fill_holes(d)
    assert out.tolist() == [[5, 5, 5, 9], [3, 3, 3, 3], [3, 3, 3, 3]]
    assert np.isnan(d[0, 1])  # input untouched
    with pytest.raises(DegenerateGeometryError, match="no disparity"):
        fill_holes(np.full((2, 2), np.nan, np.float32))


def test_seed_smoothing_averages_valid_neighbours_only() -> None:
    img = np.full((20, 20), 100, np.uint8)
    d = np.full((20, 20), 7.0, np.float32)
    d[5, 5] = np.nan
    d[:, 15:] = np.nan
    res = refine_disparity(d, img, method="joint-bilateral")
    assert res.disparity[5, 5] == pytest.approx(7.0, abs=1e-4)
    assert np.isnan(res.disparity[10, 19])  # beyond the window: stays a hole
    assert res.filled[5, 5] and not res.filled[0, 0]
    assert res.density < 1.0


@pytest.mark.parametrize("method", [m for m in METHODS if m != "joint-bilateral"])
def test_every_dense_method_fills_and_stays_accurate(method: str) -> None:
    left, right, gt, occluded = planes_pair()
    result = stereo_disparity(left, right, max_disparity=30, refine=method)  # type: ignore[arg-type]
    assert result.refined is not None and result.refined.density == 1.0
    band = result.raw.params.num_disparities
    ev = evaluate_disparity(result.disparity[:, band:], gt[:, band:], mask=~occluded[:, band:])
    assert ev.all.density == 1.0
    assert ev.all.bad[2.0] < 0.02  # occluded strip filled with the background's disparity
    assert ev.nonocc is not None and ev.nonocc.bad[1.0] < 0.02


def test_max_change_limits_the_smoothers() -> None:
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (40, 40), dtype=np.uint8)
    d = np.where(np.arange(40)[None, :] < 20, 5.0, 40.0).astype(np.float32) * np.ones((40, 1))
    d[10:30, 15:25] = np.nan  # a hole across the jump
    filled = fill_holes(d)
    for method in ("wls", "fgs", "bilateral"):
        out = refine_disparity(d, img, method=method, max_change=0.5).disparity
        assert np.abs(out - filled).max() <= 0.5 + 1e-5
    free = refine_disparity(d, img, method="wls", max_change=None).disparity
    assert np.abs(free - filled).max() > 0.5
    with pytest.raises(ValidationError, match="max_change"):
        refine_disparity(d, img, method="wls", max_change=-1.0)


def test_unrelated_or_swapped_images_have_no_disparity() -> None:
    left, right, _, _ = planes_pair()
    other, _, _, _ = planes_pair(seed=5)
    with pytest.raises(DegenerateGeometryError, match="no disparity found"):
        stereo_disparity(left, other, max_disparity=30)
    with pytest.raises(DegenerateGeometryError, match="left image first"):
        stereo_disparity(right, left, max_disparity=30)


def test_no_refine_leaves_holes() -> None:
    left, right, _, occluded = planes_pair()
    result = stereo_disparity(left, right, max_disparity=30, refine=None)
    assert result.refined is None
    assert np.isnan(result.disparity[occluded]).mean() > 0.9


def test_bad_input_raises() -> None:
    img = np.zeros((10, 10), np.uint8)
    with pytest.raises(ValidationError, match="method"):
        refine_disparity(np.zeros((10, 10), np.float32), img, method="gauss")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="size"):
        refine_disparity(np.zeros((10, 11), np.float32), img)
    with pytest.raises(ValidationError, match="inf"):
        refine_disparity(np.full((10, 10), np.inf, np.float32), img)
    with pytest.raises(DegenerateGeometryError):
        refine_disparity(np.full((10, 10), np.nan, np.float32), img)


@pytest.mark.slow
def test_synthetic_face_pair_is_accurate() -> None:
    from meshwright.synth.scene import face_scene
    from meshwright.synth.stereo import default_stereo_view, rectified_stereo_pair

    scene = face_scene()
    pair = rectified_stereo_pair(scene, default_stereo_view(scene, width=320, height=240))
    assert pair.disparity is not None
    gt = np.where(pair.left.mask, pair.disparity, 0.0)
    result = stereo_disparity(pair.left.image, pair.right.image)
    ev = evaluate_disparity(result.disparity, gt, mask=pair.visible_in_right)
    assert ev.all.density == 1.0
    assert ev.all.bad[2.0] < 0.01  # measured 0.0
    assert ev.all.rms < 0.3  # measured 0.13 px
    occluded = pair.left.mask & ~pair.visible_in_right
    assert (~result.masks.reliable)[occluded].mean() > 0.95  # measured 0.9996
    assert result.masks.left_right[pair.visible_in_right].mean() < 0.08  # measured 0.04


_PAIRS = {
    # name: left, right, gt, scale, our bad-2 bound (measured 3.4 %, 1.3 %, 7.4 %, + margin)
    "tsukuba": ("middlebury/tsukuba/im3.png", "middlebury/tsukuba/im4.png", "disp3.pgm", 16, 0.045),
    "venus": ("middlebury/venus/im2.png", "middlebury/venus/im6.png", "disp2.pgm", 8, 0.02),
    "aloe": ("aloe/aloeL.jpg", "aloe/aloeR.jpg", "aloeGT.png", 1, 0.10),
}


def _read(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, path
    return np.ascontiguousarray(img[..., ::-1])


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(_PAIRS))
def test_real_pairs_beat_plain_sgbm(data_dir: Path, name: str) -> None:
    lname, rname, gname, scale, bound = _PAIRS[name]
    folder = data_dir / "stereo"
    left, right = _read(folder / lname), _read(folder / rname)
    gt = cv2.imread(str((folder / lname).parent / gname), cv2.IMREAD_UNCHANGED)
    assert gt is not None
    ours = stereo_disparity(left, right)
    ev = evaluate_disparity(ours.disparity, gt, gt_scale=scale)
    assert ev.all.density == 1.0
    assert ev.all.bad[2.0] < bound
    plain_params = seed_sgm_params(ours.raw.params.num_disparities)
    plain = compute_disparity(left, right, plain_params, pad_borders=False)
    ref = evaluate_disparity(plain.left, gt, gt_scale=scale)
    assert ev.all.bad[2.0] < 0.5 * ref.all.bad[2.0]  # the goal: half SGBM's bad-2
