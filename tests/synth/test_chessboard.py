"""Chessboard views: OpenCV finds the corners at the ground truth and calibrates the camera."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.synth import (
    Chessboard,
    chessboard_views,
    default_calibration_camera,
    default_stereo_rig,
    intrinsics,
    stereo_chessboard_views,
)

CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)


def _detect(image: np.ndarray, pattern: tuple[int, int], truth: np.ndarray) -> np.ndarray | None:
    """OpenCV corners refined by cornerSubPix, reordered like the ground truth."""
    found, c = cv2.findChessboardCorners(
        image, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    if not found:
        return None
    c = cv2.cornerSubPix(image, c, (3, 3), (-1, -1), CRITERIA).reshape(-1, 2)
    if np.linalg.norm(c[0] - truth[0]) > np.linalg.norm(c[0] - truth[-1]):
        c = c[::-1]  # OpenCV may start from the opposite corner
    return c


def test_opencv_finds_the_corners_within_0_3_px_of_the_truth():
    cam = intrinsics(320, 240, fx=330.0, cx=161.7, cy=118.2)
    views = chessboard_views(cam, n_views=6, noise=1.0, seed=2)
    errors = []
    for image, truth in zip(views.images, views.corners, strict=True):
        found = _detect(image, views.pattern, truth)
        assert found is not None
        errors.append(np.abs(found - truth).max())
    assert max(errors) < 0.3
    assert np.median(errors) < 0.15


def test_calibrate_camera_on_ten_views_recovers_k():
    cam = default_calibration_camera(320, 240)
    views = chessboard_views(cam, n_views=10, seed=1)
    obj, img = [], []
    for image, truth in zip(views.images, views.corners, strict=True):
        found = _detect(image, views.pattern, truth)
        assert found is not None
        obj.append(views.object_points().astype(np.float32))
        img.append(found.astype(np.float32))
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, (320, 240), None, None)
    assert rms < 0.15
    assert K[0, 0] == pytest.approx(cam.fx, rel=5e-3)
    assert K[1, 1] == pytest.approx(cam.fy, rel=5e-3)
    assert abs(K[0, 2] - cam.cx) < 2.0 and abs(K[1, 2] - cam.cy) < 2.0
    assert dist.ravel()[0] == pytest.approx(cam.dist[0], abs=0.03)


def test_ground_truth_corners_are_the_projected_board_corners():
    views = chessboard_views(n_views=3, seed=0)
    cam = views.camera
    assert views.images.shape == (3, cam.height, cam.width) and views.images.dtype == np.uint8
    for pose, corners in zip(views.poses, views.corners, strict=True):
        pts = pose.apply(views.object_points())
        assert np.all(pts[:, 2] > 0)
        assert np.allclose(cam.project(pts), corners)
        assert cam.in_image(corners).all()
    # The top-left square (board x, y in (-s, 0)) is black, the next one white.
    board = views.board
    s = board.square
    x = np.array([-0.5 * s, 0.5 * s])
    y = np.array([-0.5 * s, -0.5 * s])
    refl = board.reflectance(x, y, np.zeros(2), np.zeros(2), background=0.3)
    assert refl.tolist() == [board.black, board.white]


def test_views_are_deterministic_in_the_seed():
    a = chessboard_views(intrinsics(160, 120, fx=170.0), n_views=2, seed=7)
    b = chessboard_views(intrinsics(160, 120, fx=170.0), n_views=2, seed=7)
    c = chessboard_views(intrinsics(160, 120, fx=170.0), n_views=2, seed=8)
    assert np.array_equal(a.images, b.images) and np.array_equal(a.corners, b.corners)
    assert not np.array_equal(a.corners, c.corners)


def test_stereo_views_share_the_board_poses():
    rig = default_stereo_rig(320, 240)
    sv = stereo_chessboard_views(rig, n_views=3, seed=0)
    assert np.allclose(sv.rig.left.R, np.eye(3)) and np.allclose(sv.rig.left.t, 0)
    assert sv.rig.baseline == pytest.approx(0.12)
    for pl, pr in zip(sv.left.poses, sv.right.poses, strict=True):
        assert np.allclose((sv.rig.left_to_right @ pl).as_matrix(), pr.as_matrix())
    pts = sv.left.poses[0].apply(sv.left.object_points())
    assert np.allclose(sv.rig.right.project(pts), sv.right.corners[0])
    assert sv.left.camera.in_image(sv.left.corners.reshape(-1, 2)).all()
    assert sv.right.camera.in_image(sv.right.corners.reshape(-1, 2)).all()


@pytest.mark.slow
def test_stereo_calibrate_recovers_the_rig():
    rig = default_stereo_rig(640, 480)
    sv = stereo_chessboard_views(rig, n_views=10, seed=3)
    obj, left, right = [], [], []
    for il, ir, tl, tr in zip(
        sv.left.images, sv.right.images, sv.left.corners, sv.right.corners, strict=True
    ):
        cl, cr = _detect(il, sv.left.pattern, tl), _detect(ir, sv.right.pattern, tr)
        assert cl is not None and cr is not None
        obj.append(sv.left.object_points().astype(np.float32))
        left.append(cl.astype(np.float32))
        right.append(cr.astype(np.float32))
    size = (640, 480)
    _, K1, d1, _, _ = cv2.calibrateCamera(obj, left, size, None, None)
    _, K2, d2, _, _ = cv2.calibrateCamera(obj, right, size, None, None)
    rms, *_, R, T, _, _ = cv2.stereoCalibrate(
        obj, left, right, K1, d1, K2, d2, size, flags=cv2.CALIB_FIX_INTRINSIC
    )
    assert rms < 0.2
    assert np.linalg.norm(T) == pytest.approx(0.12, rel=5e-3)
    angle = np.degrees(np.arccos(np.clip((np.trace(R @ sv.rig.R.T) - 1) / 2, -1, 1)))
    assert angle < 0.1


def test_bad_boards_and_impossible_poses_raise():
    with pytest.raises(ValidationError, match="pattern"):
        Chessboard(pattern=(1, 5))
    with pytest.raises(ValidationError, match="square"):
        Chessboard(square=0.0)
    with pytest.raises(DegenerateGeometryError, match="could not place"):
        chessboard_views(intrinsics(160, 120, fx=170.0), n_views=1, distance=(0.05, 0.06))
