"""Scanner motion: turntable transforms and calibration, linear motion, assembly."""

from __future__ import annotations

import math
import re

import cv2
import numpy as np
import pytest

from meshwright.core.camera import Camera
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.transform import RigidTransform
from meshwright.laser.motion import (
    assemble,
    calibrate_turntable,
    fit_turntable,
    linear_transforms,
    marker_poses,
    table_poses,
    table_scale,
    turntable_transforms,
)

AXIS_POINT = np.array([10.0, 60.0, 500.0])
AXIS_DIR = np.array([0.05, -0.93, -0.36]) / np.linalg.norm([0.05, -0.93, -0.36])


def _rot(axis: np.ndarray, deg: float) -> np.ndarray:
    r, _ = cv2.Rodrigues(axis * math.radians(deg))
    return np.asarray(r)


def _table_poses(steps, per_step, noise_deg=0.0, noise_t=0.0, seed=0):
    """Marker poses of 4 markers on a table turning about AXIS."""
    rng = np.random.default_rng(seed)
    # table frame: z along the axis, markers at radius 100 on it
    z = AXIS_DIR
    x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    base = np.stack([x, np.cross(z, x), z], axis=1)
    frames = []
    for s in steps:
        R_t = _rot(AXIS_DIR, s * per_step)
        frame = {}
        for j, phi in enumerate((0.0, 90.0, 180.0, 270.0)):
            R0 = base @ _rot(np.array([0.0, 0.0, 1.0]), phi)
            c0 = AXIS_POINT + R0 @ np.array([100.0, 0.0, 0.0])
            R = R_t @ R0 @ _rot(rng.normal(size=3) / math.sqrt(3), noise_deg * rng.normal())
            c = AXIS_POINT + R_t @ (c0 - AXIS_POINT) + noise_t * rng.normal(size=3)
            frame[10 + j] = RigidTransform(R, c)
        frames.append(frame)
    return frames


def test_turntable_transforms_undo_the_rotation() -> None:
    rng = np.random.default_rng(1)
    obj = rng.normal(size=(50, 3)) * 20 + AXIS_POINT
    angles = np.arange(0, 360, 7.5)
    lines = [(obj - AXIS_POINT) @ _rot(AXIS_DIR, a).T + AXIS_POINT for a in angles]
    pts, idx = assemble(lines, turntable_transforms(AXIS_POINT, AXIS_DIR, angles))
    assert pts.shape == (50 * angles.size, 3)
    np.testing.assert_allclose(pts, np.tile(obj, (angles.size, 1)), atol=1e-9)
    np.testing.assert_array_equal(idx, np.repeat(np.arange(angles.size), 50))


def test_linear_motion_is_exact() -> None:
    rng = np.random.default_rng(2)
    obj = rng.normal(size=(30, 3))
    d = np.array([1.0, 2.0, 2.0]) / 3.0
    lines = [obj + k * 0.5 * d for k in range(6)]
    T = linear_transforms([1.0, 2.0, 2.0], 0.5, 6)
    pts, idx = assemble(lines, T)
    np.testing.assert_allclose(pts, np.tile(obj, (6, 1)), atol=1e-12)
    assert idx.max() == 5


def test_fit_recovers_a_known_axis_and_angle() -> None:
    steps = np.arange(0, 320, 2)
    fit = fit_turntable(_table_poses(steps, 1.125, noise_deg=0.3, noise_t=0.3), steps)
    ang = math.degrees(math.acos(min(1.0, float(fit.axis_dir @ AXIS_DIR))))
    assert ang < 0.2
    off = fit.axis_point - AXIS_POINT
    off -= (off @ AXIS_DIR) * AXIS_DIR
    assert np.linalg.norm(off) < 0.2
    assert abs(fit.angle_per_step_deg - 1.125) < 0.002
    assert fit.tilt_deg < 0.5
    assert all(abs(r - 100.0) < 0.5 for r in fit.radii.values())
    circ = fit_turntable(_table_poses(steps, 1.125, 0.3, 0.3), steps, method="circles")
    assert math.degrees(math.acos(min(1.0, float(circ.axis_dir @ AXIS_DIR)))) < 0.2
    assert fit.closure_rms < 1.0
    # the other estimate agrees; a reversed step order flips the axis, not the angle sign
    rot = fit_turntable(_table_poses(steps, 1.125), steps, method="rotations")
    assert math.degrees(math.acos(min(1.0, float(rot.axis_dir @ AXIS_DIR)))) < 0.01
    rev = fit_turntable(_table_poses(steps, -1.125), steps)
    assert rev.angle_per_step_deg == pytest.approx(1.125, abs=1e-6)
    assert float(rev.axis_dir @ AXIS_DIR) == pytest.approx(-1.0, abs=1e-6)


def test_fit_then_assemble_round_trip() -> None:
    steps = np.arange(0, 40, 4)
    fit = fit_turntable(_table_poses(steps, 1.125), steps)
    rng = np.random.default_rng(3)
    obj = rng.normal(size=(20, 3)) * 30 + AXIS_POINT
    lines = [(obj - AXIS_POINT) @ _rot(AXIS_DIR, s * 1.125).T + AXIS_POINT for s in steps]
    pts, _ = assemble(lines, fit.transforms())
    np.testing.assert_allclose(pts, np.tile(obj, (steps.size, 1)), atol=1e-6)


def test_table_scale_from_points_on_the_table() -> None:
    steps = np.arange(0, 100, 5)
    true = fit_turntable(_table_poses(steps, 1.125), steps)
    wrong = fit_turntable(
        [
            {k: RigidTransform(p.R, p.t * 0.8) for k, p in f.items()}
            for f in _table_poses(steps, 1.125)
        ],
        steps,
    )
    u = np.cross(AXIS_DIR, [1.0, 0.0, 0.0])
    v = np.cross(AXIS_DIR, u)
    rng = np.random.default_rng(4)
    on_table = AXIS_POINT + rng.uniform(-90, 90, (200, 1)) * u + rng.uniform(-90, 90, (200, 1)) * v
    above = AXIS_POINT + 150 * AXIS_DIR + rng.normal(size=(100, 3))
    factor = table_scale(wrong, np.vstack([on_table, above]))
    assert factor == pytest.approx(1.25, rel=1e-6)
    fixed = wrong.scaled(factor)
    np.testing.assert_allclose(fixed.axis_point, true.axis_point, atol=1e-6)
    with pytest.raises(DegenerateGeometryError, match="near one plane parallel to the table"):
        table_scale(wrong, above[:2])


def test_bad_input() -> None:
    with pytest.raises(ValidationError, match="at least 3 marker poses, got 2"):
        fit_turntable([{10: RigidTransform.identity()}, {10: RigidTransform.identity()}])
    with pytest.raises(DegenerateGeometryError, match="all poses are the same"):
        fit_turntable(_table_poses([0, 0, 0], 1.125))
    with pytest.raises(ValidationError, match="3 frames of poses but 2 step numbers"):
        fit_turntable(_table_poses([0, 1, 2], 1.125), [0, 1])
    with pytest.raises(ValidationError, match="3 scan lines but 2 transforms"):
        assemble([np.zeros((1, 3))] * 3, linear_transforms([0, 0, 1], 1.0, 2))
    with pytest.raises(ValidationError, match="`axis_dir` must not be the zero vector"):
        turntable_transforms([0, 0, 0], [0, 0, 0], [1.0])
    with pytest.raises(ValidationError, match="`method` must be"):
        fit_turntable(_table_poses([0, 1, 2], 1.125), method="mean")


def _render_table(camera: Camera, axis: np.ndarray, centre: np.ndarray, deg: float) -> np.ndarray:
    """A white image with the 4 ArUco markers (DICT_4X4_50, 40 wide) of a table turned by deg."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    img = np.full((camera.height, camera.width), 255, np.uint8)
    x = np.cross(axis, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    base = _rot(axis, deg) @ np.stack([x, np.cross(axis, x), axis], axis=1)
    h = 20.0
    for mid, (mx, my) in zip((5, 18, 27, 42), ((80, 0), (0, 80), (-80, 0), (0, -80)), strict=True):
        corners = np.array([[mx - h, my + h, 0], [mx + h, my + h, 0], [mx + h, my - h, 0]])
        corners = np.vstack([corners, [mx - h, my - h, 0]])
        px = camera.project(corners @ base.T + centre).astype(np.float32)
        mk = cv2.aruco.generateImageMarker(d, mid, 120)
        src = np.array([[-0.5, -0.5], [119.5, -0.5], [119.5, 119.5], [-0.5, 119.5]], np.float32)
        H = cv2.getPerspectiveTransform(src, px)
        size = (camera.width, camera.height)
        warped = cv2.warpPerspective(mk, H, size, flags=cv2.INTER_AREA, borderValue=255)
        mask = cv2.warpPerspective(np.full_like(mk, 255), H, size, borderValue=0) > 127
        img[mask] = warped[mask]
    return cv2.GaussianBlur(img, (3, 3), 0.6)


def test_calibrate_turntable_from_rendered_markers() -> None:
    camera = Camera(640, 480, np.array([[620.0, 0, 320], [0, 620, 240], [0, 0, 1]]))
    axis = np.array([0.02, -0.8, -0.6]) / np.linalg.norm([0.02, -0.8, -0.6])
    centre = np.array([10.0, 40.0, 450.0])
    steps = np.arange(0, 320, 16)
    images = [_render_table(camera, axis, centre, s * 1.125) for s in steps]
    assert len(marker_poses(images[:1], camera, 40.0)[0]) == 4
    board = table_poses(images, camera, 40.0)
    assert sum(1 for f in board if f) == steps.size
    fit = calibrate_turntable(images, camera, marker_length=40.0, steps=steps)
    assert math.degrees(math.acos(min(1.0, float(fit.axis_dir @ axis)))) < 0.5
    # the point lies on the axis in the markers' plane, up to the scale of the marker
    # corners: ArUco's corners of these small rendered markers sit about 1 % inside, which
    # puts everything about 1 % farther (the axis point 4.6 mm at 450 mm)
    scale = np.linalg.norm(fit.axis_point) / np.linalg.norm(centre)
    assert 1.0 <= scale < 1.015
    off = fit.axis_point / scale - centre
    assert np.linalg.norm(off) < 0.5
    assert fit.radii[0] / scale == pytest.approx(80.0, abs=0.3)
    assert fit.angle_per_step_deg == pytest.approx(1.125, rel=0.002)


@pytest.fixture(scope="module")
def real(data_dir):
    from meshwright.calib.mono import calibrate_camera

    root = data_dir / "laser" / "turntable_scanner"
    cam = calibrate_camera(
        sorted((root / "camera_calib_8x6_40mm").glob("*.jpg")), pattern=(8, 6), square=40.0
    ).camera
    frames = sorted(
        (root / "scan_frames_every2nd").glob("*.jpg"),
        key=lambda p: int(re.findall(r"(\d+)", p.stem)[0]),
    )
    steps = np.array([int(re.findall(r"(\d+)", p.stem)[0]) for p in frames])
    single = marker_poses(frames, cam, 40.0, "auto")
    board = table_poses(frames, cam, 40.0, "DICT_4X4_50")
    table = marker_poses(sorted((root / "table_pose").glob("*.jpg")), cam, 40.0, "DICT_4X4_50")
    return single, board, steps, table


@pytest.mark.slow
@pytest.mark.parametrize("which", ["single", "board"])
def test_real_turntable(real, which) -> None:
    single, board, steps, table = real
    poses = single if which == "single" else board
    fit = fit_turntable(poses, steps)
    # the per-step angle against the nominal 1.125 deg (320 steps = 360 deg)
    assert abs(fit.angle_per_step_deg - 1.125) < 0.01 * 1.125
    assert fit.residual_rms_deg < 1.0
    # the axis is about perpendicular to the table plane (the markers' plane)
    assert fit.tilt_deg < 2.0
    # both axis estimates agree within a few degrees
    assert fit.axis_dir_circles is not None
    assert math.degrees(math.acos(float(fit.axis_dir_circles @ fit.axis_dir))) < 4.0
    # stable across subsets of the frames (every other frame)
    for s in (slice(0, None, 2), slice(1, None, 2)):
        f = fit_turntable(poses[s], steps[s])
        assert math.degrees(math.acos(min(1.0, float(f.axis_dir @ fit.axis_dir)))) < 1.0
        off = f.axis_point - fit.axis_point
        off -= (off @ fit.axis_dir) * fit.axis_dir
        assert np.linalg.norm(off) < 2.0
        assert abs(f.angle_per_step_deg - fit.angle_per_step_deg) < 0.005
    # the two table pose frames show the same table angle: no axis from them
    with pytest.raises(DegenerateGeometryError, match="all poses are the same"):
        fit_turntable(table)
