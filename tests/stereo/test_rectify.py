"""Rectification: rows align exactly on a synthetic rig, and on OpenCV's real chessboard rig."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from meshwright.calib.board import read_gray_image
from meshwright.calib.stereo import calibrate_stereo
from meshwright.core.camera import Camera
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.transform import RigidTransform
from meshwright.stereo.rectify import (
    RectifiedRig,
    StereoGeometry,
    board_rectification_check,
    epipolar_lines_image,
    rectify_pair,
    rectify_points,
    rectify_rig,
    vertical_disparity,
)
from meshwright.synth.chessboard import default_stereo_rig
from meshwright.synth.viewpoints import intrinsics, stereo_rig

OPENCV_SET = "calibration/opencv_stereo_chessboard_9x6"
IDS = (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14)


@pytest.fixture(scope="module")
def synth_rig() -> tuple[Camera, Camera]:
    """Toe-in 3 deg, different intrinsics and distortion, left camera moved off the origin."""
    rig = default_stereo_rig(320, 240)
    pose = RigidTransform.from_euler("xyz", [10, -20, 5], [0.1, -0.2, 0.5], degrees=True)
    moved = rig.moved(rig.left.replace(R=pose.R, t=pose.t))
    return moved.left, moved.right


@pytest.fixture(scope="module")
def rectified(synth_rig: tuple[Camera, Camera]) -> RectifiedRig:
    return rectify_rig(*synth_rig, alpha=0.0)


def _scene_points(left: Camera, n: int = 200, seed: int = 0) -> np.ndarray:
    """World points 0.6..1.5 m in front of the left camera, inside its view."""
    rng = np.random.default_rng(seed)
    pix = np.column_stack([rng.uniform(40, 280, n), rng.uniform(30, 210, n)])
    return left.backproject(pix, rng.uniform(0.6, 1.5, n))


def test_rectified_rows_agree_and_disparity_is_f_b_over_z(
    synth_rig: tuple[Camera, Camera], rectified: RectifiedRig
) -> None:
    left, right = synth_rig
    X = _scene_points(left)
    lp = rectify_points(rectified, left.project(X), side="left")
    rp = rectify_points(rectified, right.project(X), side="right")
    np.testing.assert_allclose(lp[:, 1], rp[:, 1], atol=1e-8)
    # the rectified cameras project the world points to the same pixels
    np.testing.assert_allclose(rectified.left_rectified.project(X), lp, atol=1e-8)
    np.testing.assert_allclose(rectified.right_rectified.project(X), rp, atol=1e-8)
    z = rectified.left_rectified.world_to_camera(X)[:, 2]
    d = lp[:, 0] - rp[:, 0]
    np.testing.assert_allclose(d + rectified.doffs, rectified.focal * rectified.baseline / z)
    assert rectified.baseline == pytest.approx(0.12, rel=1e-12)
    assert rectified.doffs == 0.0
    assert vertical_disparity(lp, rp).max < 1e-8


def test_rig_parts_are_consistent(rectified: RectifiedRig) -> None:
    # the seed's K2' = K1 (up to doffs) and the Q matrix of the geometry is OpenCV's
    np.testing.assert_allclose(rectified.P1[:, :3], rectified.P2[:, :3], atol=1e-9)
    geo = rectified.geometry(unit="m")
    np.testing.assert_allclose(geo.Q, rectified.Q, atol=1e-9)
    assert geo.unit == "m" and np.allclose(geo.R1, rectified.R1)
    assert rectified.map_left.shape == (240, 320, 2)
    assert rectified.map_left.dtype == np.float32
    assert not rectified.map_left.flags.writeable


def test_zero_disparity_off_gives_middlebury_doffs(synth_rig: tuple[Camera, Camera]) -> None:
    rig = rectify_rig(*synth_rig, zero_disparity=False)
    assert rig.doffs == pytest.approx(rig.P2[0, 2] - rig.P1[0, 2])
    assert abs(rig.doffs) > 1.0  # the toed-in rig's principal points stay apart
    X = _scene_points(synth_rig[0], 50)
    lp = rectify_points(rig, synth_rig[0].project(X))
    rp = rectify_points(rig, synth_rig[1].project(X), side="right")
    z = rig.left_rectified.world_to_camera(X)[:, 2]
    np.testing.assert_allclose(lp[:, 0] - rp[:, 0] + rig.doffs, rig.focal * rig.baseline / z)


def test_maps_invert_rectify_points(rectified: RectifiedRig) -> None:
    # map: rectified pixel -> source pixel; rectify_points: source pixel -> rectified pixel
    rows, cols = np.mgrid[20:220:23, 20:300:31]
    src = rectified.map_left[rows.ravel(), cols.ravel()].astype(np.float64)
    back = rectify_points(rectified, src, side="left")
    np.testing.assert_allclose(back, np.column_stack([cols.ravel(), rows.ravel()]), atol=2e-3)


def test_rectify_pair_matches_the_maps(rectified: RectifiedRig) -> None:
    # an image whose value is its column: after remapping, each pixel holds its source column
    cols = np.broadcast_to(np.arange(320, dtype=np.float64) * 200 / 320, (240, 320))
    img = np.round(cols).astype(np.uint8)
    lr, rr = rectify_pair(rectified, img, np.dstack([img] * 3), interpolation="nearest")
    assert lr.shape == (240, 320) and rr.shape == (240, 320, 3)
    src = rectified.map_left[120, 160, 0]
    assert abs(float(lr[120, 160]) - src * 200 / 320) <= 1.0


def test_epipolar_picture() -> None:
    a = np.full((40, 30), 7, np.uint8)
    pic = epipolar_lines_image(a, a, spacing=10)
    assert pic.shape == (40, 60, 3)
    assert (pic[5] == [0, 255, 0]).all() and (pic[6] == 7).all()
    with pytest.raises(ValidationError, match="differ in size"):
        epipolar_lines_image(a, a[:-1])
    with pytest.raises(ValidationError, match="spacing"):
        epipolar_lines_image(a, a, spacing=1)


def test_image_size_errors(rectified: RectifiedRig, synth_rig: tuple[Camera, Camera]) -> None:
    small = np.zeros((120, 160), np.uint8)
    ok = np.zeros((240, 320), np.uint8)
    with pytest.raises(ValidationError, match=r"left image is 160x120 px but the rig .* 320x240"):
        rectify_pair(rectified, small, ok)
    with pytest.raises(ValidationError, match="right image"):
        rectify_pair(rectified, ok, small)
    with pytest.raises(ValidationError, match="uint8"):
        rectify_pair(rectified, ok.astype(np.float32), ok)
    with pytest.raises(ValidationError, match="interpolation"):
        rectify_pair(rectified, ok, ok, interpolation="bogus")
    with pytest.raises(ValidationError, match="does not match the cameras"):
        rectify_rig(*synth_rig, (640, 480))
    left, right = synth_rig
    with pytest.raises(ValidationError, match="different image sizes"):
        rectify_rig(left, right.scaled(0.5))
    with pytest.raises(ValidationError, match="alpha"):
        rectify_rig(left, right, alpha=2.0)


def test_degenerate_rigs() -> None:
    cam = intrinsics(320, 240, hfov_deg=50)
    with pytest.raises(DegenerateGeometryError, match="baseline 0"):
        rectify_rig(cam, cam)
    rig = stereo_rig(cam, baseline=0.1)
    with pytest.raises(DegenerateGeometryError, match="swap"):
        rectify_rig(rig.right, rig.left)
    up = cam.replace(t=np.array([0.0, -0.1, 0.0]))
    with pytest.raises(DegenerateGeometryError, match="not horizontal"):
        rectify_rig(cam, up)


def test_stereo_geometry_checks() -> None:
    cam = intrinsics(64, 48, hfov_deg=50)
    with pytest.raises(ValidationError, match="baseline"):
        StereoGeometry(cam, 0.0)
    with pytest.raises(ValidationError, match="no distortion"):
        StereoGeometry(cam.replace(dist=np.array([0.1, 0, 0, 0, 0])), 0.1)
    with pytest.raises(ValidationError, match="doffs"):
        StereoGeometry(cam, 0.1, float("nan"))


@given(
    st.floats(-8.0, 8.0),
    st.floats(-4.0, 4.0),
    st.floats(0.05, 0.5),
)
def test_any_toe_in_and_tilt_rectifies(toe: float, tilt: float, baseline: float) -> None:
    left = intrinsics(96, 72, hfov_deg=55, dist=(-0.05, 0.01, 0, 0, 0))
    rig = stereo_rig(left, baseline=baseline, toe_in_deg=toe)
    R_tilt = RigidTransform.from_euler("x", [tilt], degrees=True).R
    right = rig.right.replace(R=R_tilt @ rig.right.R, t=R_tilt @ rig.right.t)
    rect = rectify_rig(left, right)
    pix = np.array([[24.0, 18.0], [48.0, 36.0], [72.0, 54.0]])
    X = left.backproject(pix, np.array([2.0, 3.0, 4.0]) * baseline * 10)
    rp_raw = right.project(X)
    if not right.in_image(rp_raw).all():
        return
    lp = rectify_points(rect, left.project(X))
    rp = rectify_points(rect, rp_raw, side="right")
    np.testing.assert_allclose(lp[:, 1], rp[:, 1], atol=1e-6)
    assert rect.baseline == pytest.approx(baseline, rel=1e-9)


@pytest.mark.slow
def test_real_rig_pair_01_vertical_disparity(data_dir: Path) -> None:
    folder = data_dir / OPENCV_SET
    cal = calibrate_stereo(
        [folder / f"left{i:02d}.jpg" for i in IDS], [folder / f"right{i:02d}.jpg" for i in IDS]
    )
    rig = rectify_rig(*cal.cameras)
    left = read_gray_image(folder / "left01.jpg")
    right = read_gray_image(folder / "right01.jpg")
    lr, rr = rectify_pair(rig, left, right)
    check = board_rectification_check(rig, left, right, lr, rr, pattern="9x6")
    assert check.detected is not None and check.mapped is not None
    assert check.detected.n == 54 and check.mapped.n == 54
    # measured: detected mean 0.12 px, max 0.27 px; mapped mean 0.12 px, max 0.33 px
    assert check.detected.mean < 0.25 and check.detected.max < 0.6
    assert check.mapped.mean < 0.25 and check.mapped.max < 0.6
    # the same mapping as OpenCV's undistortPoints(R1, P1), which iterates less precisely
    from meshwright.calib.board import CalibrationBoard, detect_pattern

    pts = np.asarray(detect_pattern(left, CalibrationBoard((9, 6), 0.025)).points)
    ours = rectify_points(rig, pts)
    cam = cal.left_camera
    cv = cv2.undistortPoints(pts.reshape(-1, 1, 2), cam.K, cam.dist, R=rig.R1, P=rig.P1)
    np.testing.assert_allclose(ours, cv.reshape(-1, 2), atol=1e-2)
    assert rig.baseline == pytest.approx(cal.baseline, rel=1e-9)
