"""Stereo calibration: OpenCV's sample pairs, a synthetic rig with known baseline, the
precision of R and T, point renumbering, and bad input."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from meshwright.calib.board import PatternDetection
from meshwright.calib.stereo import (
    StereoCalibrationResult,
    calibrate_stereo,
    calibrate_stereo_detections,
    stereo_jacobian,
)
from meshwright.core import progress
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.io.cameras import read_cameras_and_unit, write_cameras
from meshwright.report.metrics import read_metrics, write_metrics
from meshwright.synth import (
    Chessboard,
    chessboard_poses,
    default_stereo_rig,
    stereo_chessboard_views,
)
from tests.calib.opencv_boards import OPENCV_SET, opencv_detections
from tests.calib.opencv_boards import BOARD_9x6 as BOARD


@pytest.fixture(scope="module")
def opencv_pairs(data_dir: Path) -> tuple[tuple[PatternDetection, ...], ...]:
    """Detections in OpenCV's 13 stereo pairs (0.2 s), shared by this module."""
    return opencv_detections(data_dir, "left"), opencv_detections(data_dir, "right")


@pytest.fixture(scope="module")
def opencv_rig(opencv_pairs) -> StereoCalibrationResult:
    return calibrate_stereo_detections(*opencv_pairs, BOARD)


# -- OpenCV's sample pairs --------------------------------------------------------------------


def test_opencv_pairs_rms_and_baseline(opencv_rig: StereoCalibrationResult) -> None:
    """Measured: RMS 0.197 px over all 13 pairs, baseline 0.08319 m = 3.328 squares,
    sigma 0.03 mm, the right camera 83 mm along the left camera's +x axis, 0.5 deg apart."""
    rig = opencv_rig
    assert rig.rms <= 0.5
    assert len(rig.pairs) == 13 and not rig.rejected
    assert 3.0 < rig.baseline_squares < 3.6
    assert rig.baseline == pytest.approx(rig.baseline_squares * 0.025)
    assert 0 < rig.baseline_std < 1e-3
    assert rig.right_camera.center[0] == pytest.approx(rig.baseline, rel=1e-3)
    assert abs(rig.T[0]) > 0.99 * rig.baseline and rig.T[0] < 0
    assert rig.rotation_angle < 2.0
    assert np.all(rig.translation_std > 0) and np.all(rig.rotation_std > 0)
    assert rig.per_pair_rms.max() < 3 * np.median(rig.per_pair_rms)


def test_opencv_pairs_match_opencvs_stereo_calibrate(opencv_rig: StereoCalibrationResult) -> None:
    """The same corners, intrinsics and CALIB_FIX_INTRINSIC straight into OpenCV."""
    rig = opencv_rig
    obj = [np.asarray(BOARD.object_points(), np.float32)] * len(rig.pairs)
    left_pts = [np.asarray(v.image_points, np.float32) for v in rig.left.views]
    right_by_name = {v.name: v for v in rig.right.views}
    assert [p.left_name for p in rig.pairs] == list(rig.left.used)
    # the pair that was renumbered needs the renumbered points: rebuild from the residuals
    right_pts = []
    for pair in rig.pairs:
        cam = rig.right_camera.replace(R=rig.R @ pair.pose.R, t=rig.R @ pair.pose.t + rig.T)
        right_pts.append(
            np.asarray(cam.project(BOARD.object_points()) - pair.residuals_right, np.float32)
        )
        if pair.right_name not in rig.renumbered:
            np.testing.assert_allclose(
                right_pts[-1], right_by_name[pair.right_name].image_points, atol=1e-3
            )
    rms, *_ = cv2.stereoCalibrate(
        obj,
        left_pts,
        right_pts,
        np.array(rig.left_camera.K),
        np.array(rig.left_camera.dist),
        np.array(rig.right_camera.K),
        np.array(rig.right_camera.dist),
        (640, 480),
        flags=cv2.CALIB_FIX_INTRINSIC,
    )
    assert abs(rig.rms - rms) / rms < 0.02


def test_a_board_turned_90_degrees_is_renumbered(opencv_pairs, opencv_rig) -> None:
    """In left02/right02 the board stands on its short side: the two detections number it
    from different corners. Without the renumbering that pair is a 62 px outlier."""
    assert opencv_rig.renumbered == ("right02.jpg",)
    pair = next(p for p in opencv_rig.pairs if p.left_name == "left02.jpg")
    assert pair.rms < 0.3


def test_essential_and_fundamental_matrices(opencv_rig: StereoCalibrationResult) -> None:
    rig = opencv_rig
    tx = np.array([[0, -rig.T[2], rig.T[1]], [rig.T[2], 0, -rig.T[0]], [-rig.T[1], rig.T[0], 0]])
    E = tx @ rig.R
    np.testing.assert_allclose(rig.E / np.linalg.norm(rig.E), E / np.linalg.norm(E), atol=1e-3)
    # undistorted corner pairs satisfy x_r^T F x_l = 0: distance to the epipolar line < 0.5 px
    pair = rig.pairs[0]
    cam_r = rig.right_camera.replace(R=rig.R @ pair.pose.R, t=rig.R @ pair.pose.t + rig.T)
    obs_r = cam_r.project(BOARD.object_points()) - pair.residuals_right
    obs_l = rig.left.views[0].image_points
    ul = rig.left_camera.undistort_points(obs_l)
    ur = rig.right_camera.undistort_points(obs_r)
    hl = np.column_stack([ul, np.ones(len(ul))])
    hr = np.column_stack([ur, np.ones(len(ur))])
    lines = hl @ rig.F.T
    dist = np.abs(np.sum(lines * hr, axis=1)) / np.linalg.norm(lines[:, :2], axis=1)
    assert dist.max() < 0.5


def test_cameras_file_holds_left_as_world_and_right_posed(
    opencv_rig: StereoCalibrationResult, tmp_path: Path
) -> None:
    path = tmp_path / "rig.json"
    write_cameras(list(opencv_rig.cameras), path, unit="m")
    cams, unit = read_cameras_and_unit(path)
    assert unit == "m" and [c.name for c in cams] == ["left", "right"]
    left, right = cams
    np.testing.assert_array_equal(left.R, np.eye(3))
    np.testing.assert_array_equal(left.t, np.zeros(3))
    np.testing.assert_array_equal(right.R, opencv_rig.R)
    np.testing.assert_array_equal(right.t, opencv_rig.T)
    assert np.linalg.norm(right.center - left.center) == pytest.approx(opencv_rig.baseline)


def test_stereo_metrics(opencv_rig: StereoCalibrationResult, tmp_path: Path) -> None:
    back = read_metrics(write_metrics({"calibration": opencv_rig.metrics()}, tmp_path / "m.json"))
    stereo = back["calibration"]["stereo"]
    assert stereo["baseline"] == {"value": opencv_rig.baseline, "unit": "m"}
    assert stereo["baseline_squares"] == opencv_rig.baseline_squares
    assert stereo["rms"]["unit"] == "px" and len(stereo["pairs"]) == 13
    assert stereo["renumbered"] == ["right02.jpg"]
    assert back["calibration"]["left"]["intrinsics"]["fx"]["value"] == opencv_rig.left_camera.fx
    assert "squares" in opencv_rig.summary()


def test_refining_the_intrinsics(opencv_pairs, opencv_rig) -> None:
    refined = calibrate_stereo_detections(*opencv_pairs, BOARD, refine_intrinsics=True)
    assert refined.refine_intrinsics and refined.rms <= opencv_rig.rms + 1e-6
    assert refined.baseline == pytest.approx(opencv_rig.baseline, rel=0.005)
    assert refined.left_camera.fx != refined.left.camera.fx  # moved from the mono value
    same = calibrate_stereo_detections(
        *opencv_pairs, BOARD, refine_intrinsics=True, flags="same-focal-length"
    )
    assert same.left_camera.fx == pytest.approx(same.right_camera.fx)


# -- synthetic rig ----------------------------------------------------------------------------


@pytest.mark.slow
def test_synthetic_rig_recovers_baseline_and_intrinsics() -> None:
    """8 rendered pairs (3.5 s) of the default rig: baseline 0.12 m, toe-in 3 deg.
    Measured: baseline error 0.04 %, fx 0.03-0.06 %, within 2 sigma of the baseline."""
    views = stereo_chessboard_views(n_views=8, seed=5)
    truth = views.rig
    rig = calibrate_stereo(
        views.left.images, views.right.images, pattern=views.left.pattern, square=0.025
    )
    assert [p.left_name for p in rig.pairs] == [f"left{i}" for i in range(8)]
    assert abs(rig.baseline / truth.baseline - 1) < 0.005
    assert abs(rig.baseline - truth.baseline) < 5 * rig.baseline_std
    for est, true in ((rig.left_camera, truth.left), (rig.right_camera, truth.right)):
        assert abs(est.fx / true.fx - 1) < 0.005 and abs(est.fy / true.fy - 1) < 0.005
    angle = np.degrees(cv2.norm(cv2.Rodrigues(rig.R @ truth.R.T)[0]))
    assert angle < 0.1
    np.testing.assert_allclose(rig.T, truth.T, atol=0.002)
    assert rig.rms < 0.1


def test_stereo_jacobian_matches_finite_differences() -> None:
    rig = default_stereo_rig()
    left = rig.left.replace(R=np.eye(3), t=np.zeros(3))
    rig0 = rig.moved(left)
    board = Chessboard((4, 3), 0.03)
    poses = chessboard_poses(
        board, (left, rig0.right), n_views=2, relative=(rig0.left_to_right,), seed=2
    )
    obj = board.object_points()
    rvecs = np.array([p.as_rotvec() for p in poses])
    tvecs = np.array([p.t for p in poses])
    rvec_lr = rig0.left_to_right.as_rotvec()
    T = rig0.T
    proj, J = stereo_jacobian(obj, rvecs, tvecs, rvec_lr, T, left, rig0.right)
    # the projections are the cameras' own
    np.testing.assert_allclose(proj[0, 0], left.replace(R=poses[0].R, t=poses[0].t).project(obj))
    params = np.concatenate([rvec_lr, T, np.column_stack([rvecs, tvecs]).ravel()])

    def project(p: np.ndarray) -> np.ndarray:
        rv = p[6:].reshape(-1, 6)
        return stereo_jacobian(obj, rv[:, :3], rv[:, 3:], p[:3], p[3:6], left, rig0.right)[
            0
        ].ravel()

    h = 1e-7
    numeric = np.column_stack(
        [(project(params + h * e) - project(params - h * e)) / (2 * h) for e in np.eye(18)]
    )
    np.testing.assert_allclose(J, numeric, atol=1e-3 * np.abs(numeric).max())


# -- bad input --------------------------------------------------------------------------------


def test_lists_out_of_order_are_refused(opencv_pairs) -> None:
    left, right = opencv_pairs
    with pytest.raises(DegenerateGeometryError, match="same order"):
        calibrate_stereo_detections(left, right[1:] + right[:1], BOARD)


def test_mismatched_list_lengths(opencv_pairs, data_dir: Path) -> None:
    left, right = opencv_pairs
    with pytest.raises(ValidationError, match="13 left and 12 right"):
        calibrate_stereo_detections(left, right[:12], BOARD)
    folder = data_dir / OPENCV_SET
    with pytest.raises(ValidationError, match="2 left and 1 right"):
        calibrate_stereo([folder / "left01.jpg"] * 2, [folder / "right01.jpg"])


def test_board_missing_in_every_right_image(opencv_pairs) -> None:
    left, right = opencv_pairs
    missing = tuple(dataclasses.replace(d, points=None, reason="not found") for d in right)
    with pytest.raises(TooFewPointsError, match=r"right camera: .*not found in any of the 13"):
        calibrate_stereo_detections(left, missing, BOARD)


def test_too_few_pairs_with_the_board_in_both(opencv_pairs) -> None:
    left, right = opencv_pairs
    holes = tuple(
        dataclasses.replace(d, points=None, reason="not found") if i % 2 else d
        for i, d in enumerate(right)
    )
    lefts = tuple(
        dataclasses.replace(d, points=None, reason="not found") if i % 2 == 0 else d
        for i, d in enumerate(left)
    )
    with pytest.raises(TooFewPointsError, match=r"usable stereo pair\(s\) of 13"):
        calibrate_stereo_detections(lefts, holes, BOARD)


def test_stereo_options_are_checked(opencv_pairs) -> None:
    with pytest.raises(ValidationError, match=r"same-focal-length.*refine"):
        calibrate_stereo_detections(*opencv_pairs, BOARD, flags="same-focal-length")
    with pytest.raises(ValidationError, match="5-coefficient"):
        calibrate_stereo_detections(*opencv_pairs, BOARD, flags="rational-model")
    with pytest.raises(ValidationError, match="COLSxROWS"):
        calibrate_stereo([], [], pattern="9by6")
    with pytest.raises(ValidationError, match="not available in stereo"):
        calibrate_stereo_detections(*opencv_pairs, BOARD, flags="use-intrinsic-guess")
    with pytest.raises(ValidationError, match="no stereo image pairs"):
        calibrate_stereo_detections([], [], BOARD)


def test_a_pair_with_an_image_of_another_size_is_skipped(opencv_pairs, opencv_rig) -> None:
    left, right = opencv_pairs
    progress.reset_warnings()
    stray_l = PatternDetection("left.jpg", (612, 459), None, reason="not found")
    odd_r = dataclasses.replace(right[3], name="right_small.jpg", image_size=(320, 240))
    rig = calibrate_stereo_detections([*left, stray_l, left[3]], [*right, right[0], odd_r], BOARD)
    assert [r.name for r in rig.skipped] == [
        "left.jpg | right01.jpg",
        "left04.jpg | right_small.jpg",
    ]
    assert "left.jpg is 612x459 px" in rig.skipped[0].reason
    assert "right_small.jpg is 320x240 px" in rig.skipped[1].reason
    assert rig.rms == pytest.approx(opencv_rig.rms, rel=1e-9)
    np.testing.assert_allclose(rig.T, opencv_rig.T, rtol=1e-9)
    (warning,) = progress.collected_warnings()
    assert "skipped 2 stereo pair(s)" in warning and "right_small.jpg 320x240" in warning
    stereo = rig.metrics()["stereo"]
    assert stereo["n_pairs"] == {"used": 13, "rejected": 0, "skipped": 2, "total": 15}
    assert [s["name"] for s in stereo["skipped"]] == [r.name for r in rig.skipped]
    assert "skipped left.jpg | right01.jpg" in rig.summary()
    with pytest.raises(ValidationError, match=r"same size.*left.jpg 612x459.*--strict"):
        calibrate_stereo_detections([*left, stray_l], [*right, right[0]], BOARD, strict=True)


def test_pairs_keep_their_detected_points(opencv_pairs, opencv_rig) -> None:
    left, right = opencv_pairs
    by_name = {d.name: d for d in (*left, *right)}
    for pair in opencv_rig.pairs:
        assert pair.points_left is not None and pair.points_right is not None
        np.testing.assert_array_equal(pair.points_left, by_name[pair.left_name].points)
        assert pair.points_right.shape == pair.residuals_right.shape
    # the renumbered right image holds the same points in another order
    turned = next(p for p in opencv_rig.pairs if p.right_name == "right02.jpg")
    assert not np.array_equal(turned.points_right, by_name["right02.jpg"].points)
    np.testing.assert_allclose(
        np.sort(turned.points_right, axis=0), np.sort(by_name["right02.jpg"].points, axis=0)
    )


def test_cameras_of_different_sizes_are_refused(opencv_pairs) -> None:
    left, right = opencv_pairs
    big = tuple(dataclasses.replace(d, image_size=(1280, 960)) for d in right)
    with pytest.raises(ValidationError, match="differ in size: 640x480 and 1280x960"):
        calibrate_stereo_detections(left, big, BOARD)
