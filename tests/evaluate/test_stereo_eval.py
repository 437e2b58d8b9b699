"""Disparity scores on hand-made maps, ground-truth and mask readers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from meshwright.core.errors import FormatError, ValidationError
from meshwright.evaluate.stereo import evaluate_disparity, read_ground_truth, read_nonocc_mask
from meshwright.io.pfm import write_disparity_pfm


def test_scores_on_a_hand_made_map() -> None:
    gt = np.array([[16, 32, 48, 64, 0]], dtype=np.uint8)  # / 16: 1, 2, 3, 4, unknown
    est = np.array([[1.0, 3.5, np.nan, 4.0, 9.0]])  # errors 0, 1.5, hole, 0; last not scored
    ev = evaluate_disparity(est, gt, gt_scale=16)
    s = ev.all
    assert s.n_pixels == 4
    assert s.bad == {1.0: 0.5, 2.0: 0.25, 4.0: 0.25}  # the hole is bad at every threshold
    assert s.density == 0.75
    assert s.rms == pytest.approx(np.sqrt(1.5**2 / 3))
    assert ev.nonocc is None
    mask = np.array([[True, False, False, True, True]])
    non = evaluate_disparity(est, gt, gt_scale=16, mask=mask).nonocc
    assert non is not None
    assert (non.n_pixels, non.bad[1.0], non.density, non.rms) == (2, 0.0, 1.0, 0.0)
    d = ev.to_dict()["all"]
    assert set(d) == {"n_pixels", "bad-1", "bad-2", "bad-4", "density", "rms"}


def test_no_estimates_gives_nan_rms_and_all_bad() -> None:
    s = evaluate_disparity(np.full((2, 2), np.inf), np.ones((2, 2))).all
    assert s.bad[2.0] == 1.0 and s.density == 0.0 and np.isnan(s.rms)


def test_bad_input_raises() -> None:
    with pytest.raises(ValidationError, match="must match"):
        evaluate_disparity(np.zeros((2, 3)), np.ones((3, 2)))
    with pytest.raises(ValidationError, match="no pixel"):
        evaluate_disparity(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValidationError, match="gt_scale"):
        evaluate_disparity(np.zeros((2, 2)), np.ones((2, 2)), gt_scale=0)
    with pytest.raises(ValidationError, match="mask"):
        evaluate_disparity(np.zeros((2, 2)), np.ones((2, 2)), mask=np.ones((1, 2), bool))


def test_readers(tmp_path: Path) -> None:
    Image.fromarray(np.array([[0, 16], [32, 255]], np.uint8)).save(tmp_path / "gt.pgm")
    gt = read_ground_truth(tmp_path / "gt.pgm", gt_scale=16)
    assert np.isnan(gt[0, 0]) and gt[0, 1] == 1.0 and gt[1, 1] == 255 / 16
    Image.fromarray(np.array([[0, 1000], [2000, 3]], np.uint16)).save(tmp_path / "gt16.png")
    assert read_ground_truth(tmp_path / "gt16.png", gt_scale=4)[0, 1] == 250.0
    write_disparity_pfm(tmp_path / "gt.pfm", np.array([[np.nan, 2.5]], np.float32))
    pfm = read_ground_truth(tmp_path / "gt.pfm")
    assert np.isnan(pfm[0, 0]) and pfm[0, 1] == 2.5
    Image.fromarray(np.array([[255, 128], [0, 255]], np.uint8)).save(tmp_path / "m.png")
    assert read_nonocc_mask(tmp_path / "m.png").tolist() == [[True, False], [False, True]]
    Image.fromarray(np.zeros((2, 2), np.uint8)).save(tmp_path / "zero.png")
    with pytest.raises(FormatError, match="255"):
        read_nonocc_mask(tmp_path / "zero.png")
    (tmp_path / "junk.png").write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    with pytest.raises(FormatError, match=r"junk\.png"):
        read_ground_truth(tmp_path / "junk.png")
    with pytest.raises(FormatError, match="not found"):
        read_ground_truth(tmp_path / "none.png")
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[0, 0] = (1, 2, 3)
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    with pytest.raises(FormatError, match="one-channel"):
        read_ground_truth(tmp_path / "rgb.png")


def test_tsukuba_ground_truth_scale(data_dir: Path) -> None:
    gt = read_ground_truth(data_dir / "stereo/middlebury/tsukuba/disp3.pgm", gt_scale=16)
    assert gt.shape == (288, 384)
    assert np.nanmin(gt) == 5.0 and np.nanmax(gt) == 14.0  # tsukuba's disparities 5..14 px
