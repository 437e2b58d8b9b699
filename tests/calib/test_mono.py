"""Single-camera calibration: real boards against OpenCV and published calibrations, synthetic
boards against ground truth, view rejection, flags, and bad input."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from meshwright.calib.board import CalibrationBoard, PatternDetection, detect_patterns
from meshwright.calib.mono import (
    CALIBRATION_FLAGS,
    INTRINSIC_NAMES,
    CalibrationResult,
    calibrate_camera,
    calibrate_detections,
    coverage_grid,
    flags_value,
    parse_calibration_flags,
)
from meshwright.calib.selection import majority_image_size
from meshwright.core import progress
from meshwright.core.camera import Camera
from meshwright.core.errors import (
    FormatError,
    TooFewPointsError,
    ValidationError,
)
from meshwright.report.metrics import read_metrics, write_metrics
from meshwright.synth import chessboard_views
from tests.calib.opencv_boards import OPENCV_SET, BOARD_9x6, opencv_detections


@pytest.fixture(scope="module")
def opencv_left(data_dir: Path) -> tuple[PatternDetection, ...]:
    """Detections in OpenCV's 13 left images (0.1 s), shared by the tests of this module."""
    return opencv_detections(data_dir, "left")


@pytest.fixture(scope="module")
def opencv_left_window11(data_dir: Path) -> tuple[PatternDetection, ...]:
    """The same with OpenCV's sample settings: a fixed 11 px cornerSubPix half-window."""
    return opencv_detections(data_dir, "left", subpix_window=11)


@pytest.fixture(scope="module")
def left_intrinsics(data_dir: Path) -> dict[str, np.ndarray]:
    fs = cv2.FileStorage(str(data_dir / OPENCV_SET / "left_intrinsics.yml"), cv2.FILE_STORAGE_READ)
    try:
        return {
            "K": fs.getNode("camera_matrix").mat(),
            "dist": fs.getNode("distortion_coefficients").mat().ravel(),
            "rms": np.array(fs.getNode("avg_reprojection_error").real()),
            "per_view": fs.getNode("per_view_reprojection_errors").mat().ravel(),
            "flags": np.array(fs.getNode("flags").real()),
        }
    finally:
        fs.release()


def _opencv_reference(
    result: CalibrationResult, flags: int
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """cv2.calibrateCamera on the very corners and views the result used."""
    obj = [np.asarray(result.board.object_points(), np.float32)] * len(result.views)
    img = [np.asarray(v.image_points, np.float32) for v in result.views]
    size = (result.camera.width, result.camera.height)
    rms, K, dist, _, _, _, _, per_view = cv2.calibrateCameraExtended(
        obj, img, size, None, None, flags=flags
    )
    return float(rms), K, dist.ravel(), per_view.ravel()


# -- real images: OpenCV's sample -------------------------------------------------------------


def test_opencv_set_matches_opencvs_own_calibrate_camera(opencv_left) -> None:
    result = calibrate_detections(opencv_left, BOARD_9x6, flags="fix-aspect-ratio")
    assert len(result.views) == 13 and not result.rejected
    rms, K, dist, per_view = _opencv_reference(result, cv2.CALIB_FIX_ASPECT_RATIO)
    # measured: identical to 1e-6 relative (same engine; our residuals via Camera.project)
    assert abs(result.rms - rms) / rms < 0.02
    np.testing.assert_allclose(result.camera.K, K, rtol=1e-4)
    np.testing.assert_allclose(result.camera.dist, dist, atol=1e-3)
    np.testing.assert_allclose(result.per_view_rms, per_view, rtol=1e-3)
    assert result.camera.fx == result.camera.fy  # fix-aspect-ratio with ratio 1
    assert result.rms < 0.25  # measured 0.178 px


def test_opencv_set_against_left_intrinsics_yml(opencv_left, left_intrinsics) -> None:
    """OpenCV's file was made with CALIB_FIX_ASPECT_RATIO (flags: 2) and an 11 px window.

    Measured with the adaptive window: fx 532.94 vs 535.92 (-0.56 %), cx 342.12 vs 342.28,
    cy 233.96 vs 235.57: the file's corners in left02.jpg are pulled by the too-large window
    (its own per-view error there is 1.18 px, ours 0.17 px).
    """
    assert int(left_intrinsics["flags"]) == cv2.CALIB_FIX_ASPECT_RATIO
    result = calibrate_detections(opencv_left, BOARD_9x6, flags="fix-aspect-ratio")
    K = left_intrinsics["K"]
    assert abs(result.camera.fx / K[0, 0] - 1) < 0.01
    assert abs(result.camera.cx - K[0, 2]) < 1.0
    assert abs(result.camera.cy - K[1, 2]) < 2.5
    assert abs(result.camera.dist[0] - left_intrinsics["dist"][0]) < 0.03  # k1 -0.284 vs -0.266
    views = dict(zip(result.used, result.per_view_rms, strict=True))
    assert views["left02.jpg"] < 0.3 and left_intrinsics["per_view"][1] > 1.0


def test_opencv_sample_settings_reproduce_left_intrinsics_yml(
    opencv_left_window11, left_intrinsics
) -> None:
    """With the sample's 11 px window and no rejection the file is reproduced: fx 536.11 vs
    535.92 (+0.04 %), cx +0.09 px, cy +0.02 px, RMS 0.409 vs 0.393 px."""
    result = calibrate_detections(
        opencv_left_window11, BOARD_9x6, flags="fix-aspect-ratio", reject_factor=None
    )
    K = left_intrinsics["K"]
    assert abs(result.camera.fx / K[0, 0] - 1) < 0.001
    assert abs(result.camera.cx - K[0, 2]) < 0.5 and abs(result.camera.cy - K[1, 2]) < 0.5
    assert abs(result.rms / float(left_intrinsics["rms"]) - 1) < 0.1
    np.testing.assert_allclose(result.per_view_rms, left_intrinsics["per_view"], atol=0.1)


def test_a_bad_view_is_rejected_with_its_reason_and_the_camera_recalibrated(
    opencv_left_window11,
) -> None:
    result = calibrate_detections(opencv_left_window11, BOARD_9x6, flags="fix-aspect-ratio")
    assert [r.name for r in result.rejected] == ["left02.jpg"]
    rejected = result.rejected[0]
    assert rejected.rms is not None and rejected.rms > 1.0  # measured 1.22 px
    assert "3 x median view RMS" in rejected.reason and "1.22" in rejected.reason
    assert "left02.jpg" not in result.used and len(result.views) == 12
    kept_all = calibrate_detections(
        opencv_left_window11, BOARD_9x6, flags="fix-aspect-ratio", reject_factor=None
    )
    assert result.rms < 0.7 * kept_all.rms  # measured 0.234 vs 0.409 px
    rms, _, _, _ = _opencv_reference(result, cv2.CALIB_FIX_ASPECT_RATIO)
    assert abs(result.rms - rms) / rms < 0.02


def test_max_rms_rejects_views_one_at_a_time(opencv_left) -> None:
    result = calibrate_detections(opencv_left, BOARD_9x6, max_rms=0.2, reject_factor=None)
    assert result.rejected and result.per_view_rms.max() <= 0.2
    assert all("max-rms 0.2 px" in r.reason for r in result.rejected)
    rms_at_rejection = [r.rms for r in result.rejected]
    assert all(v is not None and v > 0.2 for v in rms_at_rejection)
    assert len(result.views) + len(result.rejected) == 13


def test_a_max_rms_no_view_meets_is_a_clear_error(opencv_left) -> None:
    with pytest.raises(TooFewPointsError, match=r"only 2 usable view\(s\) of 13.*at least 3"):
        calibrate_detections(opencv_left, BOARD_9x6, max_rms=0.01)


def test_standard_deviations_and_fixed_parameters(opencv_left) -> None:
    result = calibrate_detections(opencv_left, BOARD_9x6, flags="fix-aspect-ratio,zero-tangent")
    assert tuple(result.std) == INTRINSIC_NAMES
    assert result.std["p1"] == result.std["p2"] == 0.0
    assert result.camera.dist[2] == result.camera.dist[3] == 0.0
    assert result.fixed == ("p1", "p2")
    # fx = fy with a fixed ratio: OpenCV reports sigma_fx = 0; we report the ratio x sigma_fy
    assert result.std["fx"] == pytest.approx(result.std["fy"]) and result.std["fy"] > 0
    for name in ("cx", "cy", "k1", "k2", "k3"):
        assert 0 < result.std[name] < 1.0, name
    # sigma0 is per coordinate: about RMS / sqrt(2), a little more for the lost freedom
    dof_factor = np.sqrt(2 * 13 * 54 / (2 * 13 * 54 - result.n_parameters))
    assert result.sigma0 == pytest.approx(result.rms / np.sqrt(2) * dof_factor, rel=1e-9)
    for view in result.views:
        assert np.all(view.rotation_std > 0) and np.all(view.translation_std > 0)
        assert np.all(view.rotation_std < 0.01) and np.all(view.translation_std < 0.005)


def test_residuals_and_poses_agree_with_opencvs_projection(opencv_left) -> None:
    result = calibrate_detections(opencv_left, BOARD_9x6)
    obj = np.asarray(BOARD_9x6.object_points())
    for view in result.views:
        rvec = cv2.Rodrigues(np.array(view.pose.R))[0]
        proj, _ = cv2.projectPoints(
            obj,
            rvec,
            np.array(view.pose.t),
            np.array(result.camera.K),
            np.array(result.camera.dist),
        )
        np.testing.assert_allclose(
            view.residuals, proj.reshape(-1, 2) - view.image_points, atol=1e-6
        )
        assert view.rms == pytest.approx(np.sqrt(np.mean(np.sum(view.residuals**2, axis=1))))
        assert 0.2 < view.pose.t[2] < 0.6  # the board 20-60 cm in front of the camera
    total = np.concatenate([v.residuals for v in result.views])
    assert result.rms == pytest.approx(np.sqrt(np.mean(np.sum(total**2, axis=1))))


def test_metrics_round_trip_through_metrics_json(opencv_left, tmp_path: Path) -> None:
    result = calibrate_detections(opencv_left, BOARD_9x6, max_rms=0.2, reject_factor=None)
    back = read_metrics(write_metrics({"calibration": result.metrics()}, tmp_path / "m.json"))
    cal = back["calibration"]
    assert cal["rms"] == {"value": result.rms, "unit": "px"}
    assert cal["intrinsics"]["fx"]["value"] == result.camera.fx
    assert cal["std"]["cx"]["unit"] == "px" and cal["std"]["k1"] == result.std["k1"]
    assert [v["name"] for v in cal["views"]] == list(result.used)
    assert [r["name"] for r in cal["rejected"]] == [r.name for r in result.rejected]
    assert cal["n_views"] == {
        "used": len(result.views),
        "rejected": len(result.rejected),
        "skipped": 0,
        "total": 13,
    }
    assert cal["skipped"] == [] and 0.5 < cal["coverage"]["share"] <= 1.0
    assert cal["board"] == {
        "kind": "chessboard",
        "pattern": "9x6",
        "square": {"value": 0.025, "unit": "m"},
    }
    assert "worst views" in result.summary() and "rejected" in result.summary()


def test_initial_guess_and_fixed_focal_length(opencv_left) -> None:
    first = calibrate_detections(opencv_left, BOARD_9x6)
    start = first.camera.replace(K=np.array(first.camera.K) * [[1.02], [1.02], [1]])
    fixed = calibrate_detections(opencv_left, BOARD_9x6, flags="fix-focal-length", initial=start)
    assert fixed.camera.fx == start.fx and fixed.camera.fy == start.fy
    assert "use-intrinsic-guess" in fixed.flags and fixed.std["fx"] == 0.0
    assert fixed.rms > first.rms
    refined = calibrate_detections(opencv_left, BOARD_9x6, initial=start)
    assert refined.camera.fx == pytest.approx(first.camera.fx, rel=1e-3)


# -- real images: the turntable scanner and the line-laser circle grid ------------------------


def test_turntable_board_is_8x6_inner_corners(data_dir: Path) -> None:
    """27 views of an 8 x 6 inner-corner board (9 x 7 squares) of 40 mm; 7x5 is never found.

    Measured: fx 620.8, fy 619.1 px, cx 323.0, cy 239.4 px, RMS 0.138 px, none rejected.
    No published calibration exists at this resolution: the checks are plausibility.
    """
    folder = data_dir / "laser/turntable_scanner/camera_calib_8x6_40mm"
    paths = sorted(folder.glob("*.jpg"))
    assert len(paths) == 27
    wrong = detect_patterns(paths[:3], CalibrationBoard((7, 5), 0.04))
    assert not any(d.found for d in wrong)
    result = calibrate_camera(paths, pattern="8x6", square=0.04)
    cam = result.camera
    assert len(result.views) == 27 and not result.rejected
    assert result.rms < 0.25
    assert abs(cam.fx / cam.fy - 1) < 0.01 and 500 < cam.fx < 800
    assert abs(cam.cx - 319.5) < 20 and abs(cam.cy - 239.5) < 20
    assert all(0.2 < np.linalg.norm(v.pose.t) < 1.5 for v in result.views)


@pytest.fixture(scope="module")
def circle_calibration(data_dir: Path) -> tuple[CalibrationResult, Camera]:
    folder = data_dir / "laser/line_laser_plane_calib"
    paths = sorted((folder / "calib_picture").glob("*.jpg"))
    result = calibrate_camera(paths, pattern="7x7", square=0.0375, board="circles")
    fs = cv2.FileStorage(str(folder / "Parameters.xml"), cv2.FILE_STORAGE_READ)
    try:
        theirs = Camera(
            1920, 1080, fs.getNode("cameraMatrix").mat(), fs.getNode("distCoeffs").mat().ravel()
        )
    finally:
        fs.release()
    return result, theirs


def test_circle_grid_matches_parameters_xml(circle_calibration) -> None:
    """Measured: fx 1144.50 vs 1144.44, fy 1142.51 vs 1142.49, cx 915.85 vs 916.06,
    cy 521.88 vs 522.05 px, k1 -0.0301 vs -0.0296, RMS 0.099 px, all 12 views used."""
    result, theirs = circle_calibration
    cam = result.camera
    assert (cam.width, cam.height) == (1920, 1080)
    assert len(result.views) == 12 and not result.rejected
    assert result.rms < 0.15
    assert abs(cam.fx / theirs.fx - 1) < 0.001 and abs(cam.fy / theirs.fy - 1) < 0.001
    assert abs(cam.cx - theirs.cx) < 1.0 and abs(cam.cy - theirs.cy) < 1.0
    assert abs(cam.dist[0] - theirs.dist[0]) < 0.002
    assert np.abs(cam.dist[2:4] - theirs.dist[2:4]).max() < 5e-4  # p1, p2


def test_circle_grid_distortion_agrees_where_the_board_was(circle_calibration) -> None:
    """k2 and k3 trade off against each other; the mapping they make is what matters:
    undistorting every detected centre with either camera agrees within 0.12 px (measured),
    where extrapolating to the image corners (never covered) differs by up to 16 px."""
    result, theirs = circle_calibration
    pts = np.concatenate([v.image_points for v in result.views])
    ours = result.camera.undistort_points(pts)
    ref = theirs.undistort_points(pts)
    assert np.linalg.norm(ours - ref, axis=1).max() < 0.25


# -- synthetic boards with known camera -------------------------------------------------------


@pytest.mark.slow
def test_synthetic_views_recover_the_camera() -> None:
    """10 rendered views (1.8 s) with sensor noise 1 DN. Measured: fx error 0.006 %, fy 0.015 %,
    principal point 0.6 px, pose rotations within 0.1 deg and translations within 1 mm."""
    views = chessboard_views(n_views=10, seed=4)
    true = views.camera
    result = calibrate_camera(views.images, pattern=views.pattern, square=views.square)
    cam = result.camera
    assert abs(cam.fx / true.fx - 1) < 0.005 and abs(cam.fy / true.fy - 1) < 0.005
    assert abs(cam.cx - true.cx) < 2.0 and abs(cam.cy - true.cy) < 2.0
    assert abs(cam.dist[0] - true.dist[0]) < 0.02
    assert abs(cam.fx - true.fx) < 5 * result.std["fx"]
    assert result.rms < 0.1  # measured 0.053 px
    for truth, est in zip(views.poses, result.poses, strict=True):
        assert np.degrees((truth.inverse() @ est).rotation_angle()) < 0.5
        assert np.linalg.norm(truth.t - est.t) < 0.003
    # the pixels of the true camera and the estimate agree over the whole image
    grid = np.stack(np.meshgrid(np.linspace(0, 639, 9), np.linspace(0, 479, 7)), -1)
    grid = grid.reshape(-1, 2)
    assert np.abs(cam.undistort_points(grid) - true.undistort_points(grid)).max() < 1.5


# -- flags ------------------------------------------------------------------------------------


def test_flag_names_are_normalised() -> None:
    assert parse_calibration_flags("FIX_ASPECT_RATIO, calib_zero_tangent") == (
        "fix-aspect-ratio",
        "zero-tangent",
    )
    assert parse_calibration_flags(["fix-k3", "fix-k3", "fix-k1"]) == ("fix-k3", "fix-k1")
    assert parse_calibration_flags("") == () and parse_calibration_flags(None) == ()
    assert flags_value(("fix-k1", "fix-k2")) == cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2
    assert set(CALIBRATION_FLAGS) >= {
        "fix-aspect-ratio",
        "fix-principal-point",
        "zero-tangent",
        "fix-k1",
        "fix-k2",
        "fix-k3",
        "use-intrinsic-guess",
    }


@pytest.mark.parametrize(
    "name", ["rational-model", "CALIB_RATIONAL_MODEL", "thin-prism-model", "tilted-model", "fix-k4"]
)
def test_models_beyond_five_coefficients_are_refused(name: str) -> None:
    with pytest.raises(ValidationError, match="5-coefficient Brown"):
        parse_calibration_flags(name)


def test_unknown_and_misplaced_flags() -> None:
    with pytest.raises(
        ValidationError, match=r"unknown calibration flag 'fix-everything'.*fix-aspect-ratio"
    ):
        parse_calibration_flags("fix-everything")
    with pytest.raises(ValidationError, match="stereo calibration only"):
        parse_calibration_flags("same-focal-length")
    with pytest.raises(ValidationError, match="strings"):
        parse_calibration_flags([3])


# -- bad input --------------------------------------------------------------------------------


def test_board_found_in_no_image_names_the_images(tmp_path: Path) -> None:
    paths = []
    for i in range(3):
        paths.append(tmp_path / f"wall{i}.png")
        assert cv2.imwrite(str(paths[-1]), np.full((90, 120), 100 + 40 * i, np.uint8))
    with pytest.raises(TooFewPointsError, match="not found in any of the 3 images") as info:
        calibrate_camera(paths, pattern="9x6")
    message = str(info.value)
    assert all(f"wall{i}.png" in message for i in range(3)) and "inner corners" in message


def test_fewer_than_three_usable_views_is_an_error(data_dir: Path) -> None:
    folder = data_dir / OPENCV_SET
    blank = np.full((480, 640), 128, np.uint8)
    images = [
        cv2.imread(str(folder / "left01.jpg"), cv2.IMREAD_GRAYSCALE),
        cv2.imread(str(folder / "left03.jpg"), cv2.IMREAD_GRAYSCALE),
        blank,
    ]
    with pytest.raises(TooFewPointsError, match=r"only 2 usable view\(s\) of 3") as info:
        calibrate_camera(images, names=["a", "b", "c"])
    assert "c: chessboard 9x6 (inner corners) not found" in str(info.value)


def test_unreadable_image_file_is_a_format_error(tmp_path: Path, data_dir: Path) -> None:
    bad = tmp_path / "left01.jpg"
    bad.write_bytes(b"\xff\xd8\xff\xe0 truncated")
    good = data_dir / OPENCV_SET / "left03.jpg"
    with pytest.raises(FormatError, match=r"left01\.jpg") as info:
        calibrate_camera([good, bad, good])
    assert info.value.path == bad
    with pytest.raises(FormatError, match="no such file"):
        calibrate_camera([tmp_path / "nope.png"])


def test_bad_pattern_and_options_are_clear_errors(data_dir: Path) -> None:
    paths = [data_dir / OPENCV_SET / "left01.jpg"]
    with pytest.raises(ValidationError, match=r"'9by6'.*COLSxROWS|COLSxROWS.*'9by6'"):
        calibrate_camera(paths, pattern="9by6")
    with pytest.raises(ValidationError, match="board"):
        calibrate_camera(paths, board="checkerboard")
    with pytest.raises(ValidationError, match="reject_factor"):
        calibrate_camera(paths, reject_factor=0.5)
    with pytest.raises(ValidationError, match="max_rms"):
        calibrate_camera(paths, max_rms=-1)
    with pytest.raises(ValidationError, match="min_views"):
        calibrate_camera(paths, min_views=2)
    with pytest.raises(ValidationError, match="initial"):
        calibrate_camera(paths, flags="use-intrinsic-guess")
    with pytest.raises(ValidationError, match="initial"):
        calibrate_camera(paths, flags="fix-focal-length")
    with pytest.raises(ValidationError, match="rational"):
        calibrate_camera(paths, flags="rational-model")


def test_an_image_of_another_size_is_skipped_with_a_warning(opencv_left) -> None:
    progress.reset_warnings()
    odd = PatternDetection("small.jpg", (320, 240), np.asarray(opencv_left[0].points) / 2)
    result = calibrate_detections([*opencv_left[:5], odd, *opencv_left[5:]], BOARD_9x6)
    plain = calibrate_detections(opencv_left, BOARD_9x6)
    assert result.rms == pytest.approx(plain.rms, rel=1e-9)
    np.testing.assert_allclose(result.camera.K, plain.camera.K, rtol=1e-9)
    assert [r.name for r in result.skipped] == ["small.jpg"]
    assert "320x240" in result.skipped[0].reason and "640x480" in result.skipped[0].reason
    assert "small.jpg" not in result.used and len(result.views) == 13
    (warning,) = progress.collected_warnings()
    assert "skipped 1 image(s)" in warning and "small.jpg 320x240" in warning
    m = result.metrics()
    assert m["n_views"] == {"used": 13, "rejected": 0, "skipped": 1, "total": 14}
    assert m["skipped"][0]["name"] == "small.jpg"
    assert "skipped small.jpg" in result.summary()


def test_strict_refuses_images_of_another_size(opencv_left) -> None:
    odd = PatternDetection("small.jpg", (320, 240), np.asarray(opencv_left[0].points) / 2)
    with pytest.raises(ValidationError, match=r"same size.*small.jpg 320x240.*--strict"):
        calibrate_detections([*opencv_left[:3], odd], BOARD_9x6, strict=True)
    with pytest.raises(ValidationError, match="initial"):
        small = Camera(320, 240, [[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])
        calibrate_detections(opencv_left, BOARD_9x6, initial=small)


def test_no_majority_size_is_an_error(opencv_left) -> None:
    a = PatternDetection("a.jpg", (320, 240), np.asarray(opencv_left[0].points) / 2)
    b = PatternDetection("b.jpg", (800, 600), None, reason="not found")
    c = PatternDetection("c.jpg", (800, 600), np.asarray(opencv_left[1].points))
    with pytest.raises(ValidationError, match=r"none is shared by most"):
        calibrate_detections([opencv_left[0], c], BOARD_9x6)
    with pytest.raises(ValidationError, match=r"3 sizes"):
        majority_image_size([opencv_left[0], a, c])
    # a tie in image count is broken by where the board was found
    assert majority_image_size([*opencv_left[:2], b, c]) == (640, 480)
    assert majority_image_size([opencv_left[0], b, c]) == (800, 600)


def test_real_set_with_a_stray_image_of_another_size(data_dir: Path) -> None:
    """OpenCV's folder holds left.jpg (612x459, a scene, no board) beside the 640x480 views."""
    paths = sorted((data_dir / OPENCV_SET).glob("left*.jpg"))
    assert paths[0].name == "left.jpg"
    result = calibrate_camera(paths, flags="fix-aspect-ratio")
    assert [r.name for r in result.skipped] == ["left.jpg"] and not result.rejected
    assert result.rms == pytest.approx(0.178, abs=0.0005)
    with pytest.raises(ValidationError, match=r"left.jpg 612x459"):
        calibrate_camera(paths, flags="fix-aspect-ratio", strict=True)


def test_coverage_grid_marks_the_cells_with_points() -> None:
    cells = coverage_grid([np.array([[0.0, 0.0], [639.0, 479.0]]), np.array([[320.0, 10.0]])],
                          (640, 480))  # fmt: skip
    assert cells.shape == (6, 8) and cells.sum() == 3
    assert cells[0, 0] and cells[5, 7] and cells[0, 4]
