"""Laser stripe images: stripe centres at the projected ground truth, exact GT geometry."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.core.transform import RigidTransform
from meshwright.synth import (
    LaserPlane,
    StageMotion,
    laser_scan,
    laser_sensor,
    sphere_scene,
    visible_in_camera,
)

R = 0.01805


@pytest.fixture(scope="module")
def scan():
    sensor = laser_sensor(width=480, height=360, fx=1050.0)
    return laser_scan(sphere_scene(), sensor, n_images=5, noise=2.0, seed=0)


def _stripe_centres(image: np.ndarray, min_peak: float = 80.0) -> dict[int, float]:
    """Per image row: intensity centroid of the stripe (background subtracted)."""
    out = {}
    img = image.astype(np.float64)
    for v, row in enumerate(img):
        j = int(np.argmax(row))
        if row[j] < min_peak:
            continue
        lo, hi = max(j - 6, 0), min(j + 7, len(row))
        w = np.clip(row[lo:hi] - np.median(row) - 0.2 * (row[j] - np.median(row)), 0, None)
        out[v] = float((np.arange(lo, hi) * w).sum() / w.sum())
    return out


def _truth_at_rows(pixels: np.ndarray) -> dict[int, float]:
    """Ground-truth stripe column at each integer row (linear along the dense fan)."""
    order = np.argsort(pixels[:, 1])
    p = pixels[order]
    out = {}
    for v in range(int(np.ceil(p[0, 1])), int(np.floor(p[-1, 1])) + 1):
        i = int(np.searchsorted(p[:, 1], v))
        if 0 < i < len(p) and p[i, 1] - p[i - 1, 1] < 1.0:
            a, b = p[i - 1], p[i]
            out[v] = float(a[0] + (b[0] - a[0]) * (v - a[1]) / (b[1] - a[1]))
    return out


def test_stripe_centres_agree_with_the_projected_ground_truth(scan):
    errors = []
    for k in (1, 2, 3):
        found, truth = _stripe_centres(scan.images[k]), _truth_at_rows(scan.pixels[k])
        rows = sorted(set(found) & set(truth))
        assert len(rows) > 60
        errors.extend(found[v] - truth[v] for v in rows)
    err = np.abs(errors)
    assert err.max() < 0.5
    assert np.median(err) < 0.1


def test_ground_truth_points_are_on_the_sphere_the_plane_and_visible(scan):
    plane = scan.sensor.planes[0]
    cam = scan.sensor.camera
    for pose, pts, pix in zip(scan.poses, scan.points, scan.pixels, strict=True):
        if not len(pts):
            continue
        assert np.abs(plane.signed_distance(pts)).max() < 1e-12
        obj = pose.inverse().apply(pts)
        assert np.abs(np.linalg.norm(obj, axis=1) - R).max() < 1e-12
        assert np.allclose(cam.project(pts), pix)
        seen, _ = visible_in_camera(sphere_scene(), cam.replace(R=pose.R, t=pose.t), obj)
        assert seen.all()
    cloud = scan.cloud()
    assert len(cloud) == sum(len(p) for p in scan.points)
    assert np.abs(np.linalg.norm(cloud.points, axis=1) - R).max() < 1e-12
    assert set(np.unique(cloud.attributes["frame"])) <= set(range(len(scan.images)))


def test_images_are_dark_away_from_the_stripe(scan):
    img = scan.images[2].astype(float)
    truth = _truth_at_rows(scan.pixels[2])
    far = np.ones_like(img, dtype=bool)
    for v, u in truth.items():
        far[v, max(int(u) - 8, 0) : int(u) + 9] = False
    assert img[far].max() < 12 + 5 * 2 + 1  # ambient + 5 sigma of noise
    assert img[~far].max() > 150


def test_stage_motion_and_turntable_poses():
    start = RigidTransform(t=[0.0, 0.0, 0.3])
    lin = StageMotion(start, "linear", 2e-3, (1.0, 0.0, 0.0))
    assert np.allclose(lin.pose(5).t - lin.pose(0).t, [0.01, 0.0, 0.0])
    turn = StageMotion(start, "turntable", np.radians(10), axis=(0, 1, 0), axis_point=(0, 0, 0.3))
    assert np.allclose(turn.pose(9).apply([[0.0, 0.0, 0.0]]), [[0.0, 0.0, 0.3]])
    assert turn.pose(9).rotation_angle() == pytest.approx(np.radians(90))
    sensor = laser_sensor(width=240, height=180, fx=525.0)
    motion = StageMotion(
        RigidTransform(np.diag([1.0, -1, -1]), [0.0, 0.0, 0.3]),
        "turntable",
        np.radians(30),
        axis=(0, 1, 0),
        axis_point=(0, 0, 0.3),
    )
    scan = laser_scan(sphere_scene(), sensor, motion, n_images=3, seed=1)
    cloud = scan.cloud()
    assert len(cloud) > 50
    assert np.abs(np.linalg.norm(cloud.points, axis=1) - R).max() < 1e-12
    # Different images light different meridians of the ball.
    first = cloud.points[cloud.attributes["frame"] == 0]
    last = cloud.points[cloud.attributes["frame"] == 2]
    assert np.abs(first.mean(axis=0) - last.mean(axis=0)).max() > 5e-3


def test_two_planes_and_determinism():
    sensor = laser_sensor(width=240, height=180, fx=525.0, n_planes=2, baseline=0.08)
    a = laser_scan(sphere_scene(), sensor, n_images=3, seed=4)
    b = laser_scan(sphere_scene(), sensor, n_images=3, seed=4)
    c = laser_scan(sphere_scene(), sensor, n_images=3, seed=5)
    assert np.array_equal(a.images, b.images) and not np.array_equal(a.images, c.images)
    assert set(np.concatenate(a.plane_index).tolist()) == {0, 1}
    for p in sensor.planes:
        coef = p.coefficients
        assert coef[:3] @ np.asarray(p.origin) + coef[3] == pytest.approx(0.0, abs=1e-15)
        assert coef[:3] @ [0.0, 0.0, 0.3] + coef[3] == pytest.approx(0.0, abs=1e-15)


def test_bad_laser_inputs_raise():
    with pytest.raises(ValidationError, match="normal"):
        LaserPlane((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValidationError, match="n_planes"):
        laser_sensor(n_planes=3)
    with pytest.raises(ValidationError, match="kind"):
        StageMotion(RigidTransform(), "spiral")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="n_images"):
        laser_scan(sphere_scene(), n_images=0)
