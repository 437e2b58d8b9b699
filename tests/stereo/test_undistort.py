"""Distortion compensation: exact points, images to interpolation error, straight real lines."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from meshwright.calib.board import CalibrationBoard, detect_pattern, read_gray_image
from meshwright.calib.mono import calibrate_camera
from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError
from meshwright.stereo.undistort import (
    distort_pixels,
    undistort_image,
    undistort_pixels,
    undistorted_camera,
)
from meshwright.synth.viewpoints import intrinsics

OPENCV_SET = "calibration/opencv_stereo_chessboard_9x6"
IDS = (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14)
DIST = (-0.28, 0.09, 1e-3, -5e-4, -0.01)  # about OpenCV's sample camera


def _camera(dist: tuple[float, ...] = DIST) -> Camera:
    return intrinsics(320, 240, fx=270.0, fy=268.0, cx=162.3, cy=118.9, dist=dist)


def _grid(cam: Camera, step: int = 7) -> np.ndarray:
    v, u = np.mgrid[0 : cam.height : step, 0 : cam.width : step]
    return np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)


def test_undistorted_pixels_are_the_ideal_projection() -> None:
    cam = _camera()
    rng = np.random.default_rng(0)
    X = cam.backproject(_grid(cam, 13), rng.uniform(0.5, 3.0, len(_grid(cam, 13))))
    ideal = cam.replace(dist=np.zeros(5)).project(X)
    np.testing.assert_allclose(undistort_pixels(cam.project(X), cam), ideal, atol=1e-9)
    # OpenCV's undistortPoints (5 fixed-point steps) agrees near the centre only
    central = np.linalg.norm(cam.pixels_to_normalized(ideal, undistort=False), axis=1) < 0.4
    cv = cv2.undistortPoints(cam.project(X).reshape(-1, 1, 2), cam.K, cam.dist, P=cam.K)
    np.testing.assert_allclose(cv.reshape(-1, 2)[central], ideal[central], atol=0.05)


@given(
    st.floats(-0.3, 0.3),
    st.floats(-0.1, 0.1),
    st.floats(-2e-3, 2e-3),
    st.floats(-2e-3, 2e-3),
)
def test_distort_undistort_round_trip(k1: float, k2: float, p1: float, p2: float) -> None:
    cam = _camera((k1, k2, p1, p2, 0.0))
    ideal = _grid(cam, 23)
    observed = distort_pixels(ideal, cam)
    back = undistort_pixels(observed, cam)
    ok = np.isfinite(back).all(axis=1)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(back[ok], ideal[ok], atol=1e-8)


def _pattern(uv: np.ndarray) -> np.ndarray:
    """A smooth test pattern (grey levels 30..225) at pixel positions (n, 2)."""
    return 127.5 + 60.0 * np.sin(uv[:, 0] / 9.0) + 37.5 * np.cos(uv[:, 1] / 7.0)


def test_undistort_image_matches_the_ideal_image() -> None:
    cam = _camera()
    pix = _grid(cam, 1)
    # the distorted image shows at each pixel what the ideal camera sees at its undistorted
    # position
    distorted = np.round(_pattern(undistort_pixels(pix, cam))).reshape(240, 320)
    ideal = np.round(_pattern(pix)).reshape(240, 320)
    out = undistort_image(distorted.astype(np.uint8), cam)
    # compare where the source position lies well inside the distorted image
    src = distort_pixels(pix, cam)
    inside = ((src[:, 0] > 1) & (src[:, 0] < 318) & (src[:, 1] > 1) & (src[:, 1] < 238)).reshape(
        240, 320
    )
    err = np.abs(out.astype(float) - ideal)[inside]
    assert inside.mean() > 0.8
    assert err.mean() < 0.6 and np.percentile(err, 99) < 2.5  # linear interpolation of ~1 px
    colour = undistort_image(np.dstack([distorted.astype(np.uint8)] * 3), cam)
    assert colour.shape == (240, 320, 3)
    np.testing.assert_array_equal(colour[:, :, 1], out)


def test_optimal_new_camera_alpha() -> None:
    cam = _camera()
    full = undistorted_camera(cam, new_k="optimal", alpha=1.0)
    tight = undistorted_camera(cam, new_k="optimal", alpha=0.0)
    assert not np.any(full.dist) and full.fx < tight.fx
    # alpha = 1: every source pixel lands inside the new image
    border = np.array([[0.0, 0.0], [319.0, 0.0], [0.0, 239.0], [319.0, 239.0], [160.0, 0.0]])
    assert full.in_image(undistort_pixels(border, cam, new_camera=full)).all()
    # alpha = 0: every new pixel has a source pixel (no black border)
    img = np.full((240, 320), 200, np.uint8)
    out = undistort_image(img, cam, new_camera=tight)
    assert (out[2:-2, 2:-2] > 0).all()
    same = undistorted_camera(cam)
    np.testing.assert_array_equal(same.K, cam.K)


def test_errors() -> None:
    cam = _camera()
    with pytest.raises(ValidationError, match=r"160x120 px but the camera .* 320x240"):
        undistort_image(np.zeros((120, 160), np.uint8), cam)
    with pytest.raises(ValidationError, match="uint8"):
        undistort_image(np.zeros((240, 320)), cam)
    with pytest.raises(ValidationError, match="Camera"):
        undistort_image(np.zeros((240, 320), np.uint8), "cam")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="no distortion"):
        undistort_image(np.zeros((240, 320), np.uint8), cam, new_camera=cam)
    with pytest.raises(ValidationError, match="new_k"):
        undistorted_camera(cam, new_k="best")
    with pytest.raises(ValidationError, match="alpha"):
        undistorted_camera(cam, new_k="optimal", alpha=1.5)
    with pytest.raises(ValidationError, match="non-finite"):
        undistort_pixels([[np.nan, 1.0]], cam)
    with pytest.raises(ValidationError, match="interpolation"):
        undistort_image(np.zeros((240, 320), np.uint8), cam, interpolation="spline")


def _line_residual(points: np.ndarray) -> float:
    """RMS distance of (n, 2) points from their total-least-squares line, px."""
    c = points - points.mean(axis=0)
    return float(np.linalg.svd(c, compute_uv=False)[-1] / np.sqrt(len(points)))


@pytest.mark.slow
def test_real_board_rows_become_straight(data_dir: Path) -> None:
    folder = data_dir / OPENCV_SET
    cam = calibrate_camera([folder / f"left{i:02d}.jpg" for i in IDS]).camera
    board = CalibrationBoard((9, 6), 0.025)
    before, after, again = [], [], []
    for i in IDS:
        image = read_gray_image(folder / f"left{i:02d}.jpg")
        raw = np.asarray(detect_pattern(image, board).points).reshape(6, 9, 2)
        before.append(np.mean([_line_residual(row) for row in raw]))
        fixed = undistort_pixels(raw.reshape(-1, 2), cam).reshape(6, 9, 2)
        after.append(np.mean([_line_residual(row) for row in fixed]))
        found = detect_pattern(undistort_image(image, cam), board).points
        assert found is not None
        again.append(np.mean([_line_residual(r) for r in np.asarray(found).reshape(6, 9, 2)]))
    # measured over the 13 images: 0.69 px before; 0.083 px after (corners mapped), 0.083 px
    # (corners re-detected in the undistorted images): the calibration's own noise level
    assert np.mean(before) > 0.5
    assert np.mean(after) < 0.11 and np.mean(again) < 0.11
