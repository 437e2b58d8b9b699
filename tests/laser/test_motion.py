"""Scanner motion: turntable transforms and calibration, linear motion, assembly."""

from __future__ import annotations

import math
import re

import cv2
import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.transform import RigidTransform
from meshwright.laser.motion import (
    assemble,
    fit_turntable,
    linear_transforms,
    marker_poses,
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
    poses = marker_poses(frames, cam, 40.0, "auto")
    table = marker_poses(sorted((root / "table_pose").glob("*.jpg")), cam, 40.0, "DICT_4X4_50")
    return poses, steps, table


@pytest.mark.slow
def test_real_turntable(real) -> None:
    poses, steps, table = real
    fit = fit_turntable(poses, steps)
    # the per-step angle against the nominal 1.125 deg (320 steps = 360 deg)
    assert abs(fit.angle_per_step_deg - 1.125) < 0.02 * 1.125
    assert fit.residual_rms_deg < 1.5
    # the axis is about perpendicular to the table plane
    assert fit.tilt_deg < 5.0
    # stable across subsets of the frames (every other frame, each half of the turn)
    subsets = [slice(0, None, 2), slice(1, None, 2)]
    fits = [fit_turntable(poses[s], steps[s]) for s in subsets]
    for f in fits:
        assert math.degrees(math.acos(min(1.0, float(f.axis_dir @ fit.axis_dir)))) < 2.0
        off = f.axis_point - fit.axis_point
        off -= (off @ fit.axis_dir) * fit.axis_dir
        assert np.linalg.norm(off) < 5.0
        assert abs(f.angle_per_step_deg - fit.angle_per_step_deg) < 0.01
    # the two table pose frames show the same table angle: no axis from them
    with pytest.raises(DegenerateGeometryError, match="all poses are the same"):
        fit_turntable(table)
