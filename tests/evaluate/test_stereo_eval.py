"""Disparity scores on hand-made maps, ground-truth and mask readers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from meshwright.core.errors import FormatError, ValidationError
from meshwright.evaluate.stereo import (
    NO_ESTIMATE_NOTE,
    evaluate_disparity,
    infer_gt_scale,
    read_ground_truth,
    read_nonocc_mask,
)
from meshwright.io.pfm import write_disparity_pfm
from meshwright.report.metrics import write_metrics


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


def _strict_json(text: str) -> dict:
    def refuse(name: str) -> None:
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=refuse)


def test_no_estimates_write_null_rms_with_a_note(tmp_path: Path) -> None:
    ev = evaluate_disparity(np.full((2, 2), np.inf), np.ones((2, 2)))
    d = ev.to_dict()["all"]
    assert d["rms"] is None and d["rms_note"] == NO_ESTIMATE_NOTE and d["density"] == 0.0
    text = (write_metrics(ev.to_dict(), tmp_path / "e.json")).read_text()
    assert _strict_json(text)["all"]["rms"] is None
    assert "NaN" not in json.dumps(ev.to_dict(), allow_nan=False)  # refuses NaN: none left


def test_negative_disparities_are_holes_and_counted() -> None:
    gt = np.array([[16, 32, 48, 64]], dtype=np.uint8)  # 1, 2, 3, 4 px
    est = np.array([[1.0, -2.0, -0.5, 4.5]])
    ev = evaluate_disparity(est, gt, gt_scale=16)
    assert ev.n_negative == 2
    assert ev.all.density == 0.5 and ev.all.bad[1.0] == 0.5
    assert ev.all.rms == pytest.approx(np.sqrt(0.25 / 2))
    neg = evaluate_disparity(np.full((1, 4), -3.0), gt, gt_scale=16)
    assert neg.n_negative == 4 and neg.to_dict()["all"]["rms"] is None


def test_gt_scale_is_inferred_from_the_file_type(tmp_path: Path) -> None:
    Image.fromarray(np.array([[0, 1000]], np.uint16)).save(tmp_path / "kitti.png")
    assert infer_gt_scale(tmp_path / "kitti.png")[0] == 256.0
    assert "KITTI" in infer_gt_scale(tmp_path / "kitti.png")[1]
    Image.fromarray(np.array([[0, 100]], np.uint8)).save(tmp_path / "mb.png")
    scale, why = infer_gt_scale(tmp_path / "mb.png")
    assert scale == 1.0 and "Middlebury 2005/2006" in why
    write_disparity_pfm(tmp_path / "gt.pfm", np.array([[np.inf, 2.5]], np.float32))
    assert infer_gt_scale(tmp_path / "gt.pfm") == (1.0, "PFM holds float disparities in px")
    Image.fromarray(np.array([[0, 16]], np.uint8)).save(tmp_path / "gt.pgm")
    with pytest.raises(ValidationError, match=r"gt.pgm.*tsukuba 16, venus 8.*--gt-scale"):
        infer_gt_scale(tmp_path / "gt.pgm")
    Image.fromarray(np.array([[0, 16]], np.uint8)).save(tmp_path / "gt.bmp")
    with pytest.raises(ValidationError, match=r"no known ground-truth scale for BMP"):
        infer_gt_scale(tmp_path / "gt.bmp")
    with pytest.raises(FormatError, match="not found"):
        infer_gt_scale(tmp_path / "none.png")


def test_real_ground_truth_scales(data_dir: Path) -> None:
    aloe = data_dir / "stereo/aloe/aloeGT.png"
    assert infer_gt_scale(aloe)[0] == 1.0
    gt = read_ground_truth(aloe)
    assert gt.shape == (1110, 1282) and np.nanmax(gt) == 211.0
    for name in ("tsukuba/disp3.pgm", "venus/disp2.pgm"):
        with pytest.raises(ValidationError, match="--gt-scale"):
            infer_gt_scale(data_dir / "stereo/middlebury" / name)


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
