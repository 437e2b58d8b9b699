"""Spatial resection (seed 000): pose from control points, with its covariance."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from meshwright.core.camera import Camera
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.geometry.resection import (
    JACOBIAN_COLUMNS,
    center_jacobian,
    project_with_jacobian,
    resect,
    rotation_to_rotvec,
)
from tests.geometry.dlt_scenes import DISTORTION, rotation_error_deg, scene_cameras, scene_points


def _camera(skew: float = 0.0) -> Camera:
    cam = scene_cameras(dist=DISTORTION)[1]
    K = cam.K.copy()
    K[0, 1] = skew
    return cam.replace(K=K)


def test_exact_pose_with_distortion_and_skew() -> None:
    cam = _camera(skew=2.5)
    X = scene_points(12)
    res = resect(cam.replace(R=np.eye(3), t=np.zeros(3)), X, cam.project(X))
    np.testing.assert_allclose(res.camera.R, cam.R, atol=1e-10)
    np.testing.assert_allclose(res.camera.t, cam.t, atol=1e-10)
    np.testing.assert_allclose(res.camera.center, cam.center, atol=1e-10)
    np.testing.assert_allclose(res.camera.K, cam.K)
    np.testing.assert_allclose(res.camera.dist, cam.dist)
    assert res.rms < 1e-9 and res.redundancy == 18 and res.inliers.all()
    np.testing.assert_allclose(res.depths, cam.world_to_camera(X)[:, 2], atol=1e-10)
    assert res.camera.name == cam.name


def test_planar_control_points_work() -> None:
    """Unlike the DLT, resection with known intrinsics needs no depth spread."""
    cam = _camera()
    X = scene_points(8)
    X[:, 2] = 0.0
    res = resect(cam, X, cam.project(X))
    assert np.linalg.norm(res.camera.center - cam.center) < 1e-9


@pytest.mark.parametrize("skew", [0.0, 3.0])
def test_projection_jacobian_matches_finite_differences(skew: float) -> None:
    cam = _camera(skew)
    X = scene_points(6)
    p0 = np.concatenate(
        [rotation_to_rotvec(cam.R), cam.t, [cam.fx, cam.fy, cam.cx, cam.cy], cam.dist]
    )

    def project(p: np.ndarray) -> np.ndarray:
        K = np.array([[p[6], skew, p[8]], [0.0, p[7], p[9]], [0.0, 0.0, 1.0]])
        return project_with_jacobian(X, p[:3], p[3:6], K, p[10:])[0].ravel()

    uv, J = project_with_jacobian(X, p0[:3], p0[3:6], cam.K, cam.dist)
    np.testing.assert_allclose(uv, cam.project(X), atol=1e-10)
    assert J.shape == (12, len(JACOBIAN_COLUMNS))
    for i, name in enumerate(JACOBIAN_COLUMNS):
        h = 1e-6 * max(1.0, abs(p0[i]))
        a, b = p0.copy(), p0.copy()
        a[i] += h
        b[i] -= h
        numeric = (project(a) - project(b)) / (2 * h)
        scale = max(1.0, np.abs(numeric).max())
        assert np.abs(J[:, i] - numeric).max() < 1e-5 * scale, name


def test_center_jacobian_matches_finite_differences() -> None:
    cam = _camera()
    p0 = np.concatenate([rotation_to_rotvec(cam.R), cam.t])

    def center(p: np.ndarray) -> np.ndarray:
        return -Rotation.from_rotvec(p[:3]).as_matrix().T @ p[3:]

    G = center_jacobian(p0[:3], p0[3:])
    for i in range(6):
        a, b = p0.copy(), p0.copy()
        a[i] += 1e-7
        b[i] -= 1e-7
        np.testing.assert_allclose(G[:, i], (center(a) - center(b)) / 2e-7, atol=1e-7)


def test_covariance_agrees_with_monte_carlo() -> None:
    """300 seeded noise draws (0.5 px, 12 points): the predicted standard deviations of the
    six pose parameters and of the projection centre match the spread within 15 %, and
    sigma0 matches the injected noise."""
    cam = _camera()
    X = scene_points(12)
    clean = cam.project(X)
    rng = np.random.default_rng(2024)
    est, centres, pred, pred_c, sig0 = [], [], [], [], []
    for _ in range(300):
        res = resect(cam, X, clean + rng.normal(0, 0.5, clean.shape))
        est.append(np.concatenate([res.rvec, res.t]))
        centres.append(res.camera.center)
        pred.append(np.diag(res.covariance))
        pred_c.append(np.diag(res.covariance_center))
        sig0.append(res.sigma0)
    ratio = np.std(est, axis=0, ddof=1) / np.sqrt(np.mean(pred, axis=0))
    ratio_c = np.std(centres, axis=0, ddof=1) / np.sqrt(np.mean(pred_c, axis=0))
    assert np.all(np.abs(ratio - 1) < 0.15), ratio
    assert np.all(np.abs(ratio_c - 1) < 0.15), ratio_c
    # mean of sigma0^2 is unbiased: the injected variance
    assert np.sqrt(np.mean(np.square(sig0))) == pytest.approx(0.5, rel=0.05)
    # no bias beyond the spread
    mean_err = np.mean(est, axis=0) - np.concatenate([rotation_to_rotvec(cam.R), cam.t])
    assert np.all(np.abs(mean_err) < 4 * np.std(est, axis=0) / np.sqrt(300))


def test_a_priori_sigma_scales_sigma0() -> None:
    cam = _camera()
    X = scene_points(20)
    uv = cam.project(X) + np.random.default_rng(3).normal(0, 0.5, (20, 2))
    a = resect(cam, X, uv)
    b = resect(cam, X, uv, sigma_px=0.5)
    assert b.sigma0 == pytest.approx(2 * a.sigma0)
    np.testing.assert_allclose(b.covariance, a.covariance, rtol=1e-6)  # a posteriori: same
    np.testing.assert_allclose(b.covariance_apriori, a.covariance_apriori / 4, rtol=1e-6)
    c = resect(cam, X, uv, sigma_px=np.full(20, 0.5))
    assert c.sigma0 == pytest.approx(b.sigma0)


def test_robust_resection_rejects_outliers() -> None:
    cam = _camera()
    X = scene_points(25)
    rng = np.random.default_rng(8)
    uv = cam.project(X) + rng.normal(0, 0.3, (25, 2))
    bad = [2, 9, 13, 21]
    uv[bad] += rng.choice([-1.0, 1.0], (4, 2)) * 40.0
    plain = resect(cam, X, uv)
    robust = resect(cam, X, uv, robust=True)
    assert np.flatnonzero(~robust.inliers).tolist() == bad
    assert robust.rms < 0.6 and plain.rms > 10
    assert np.linalg.norm(robust.camera.center - cam.center) < 0.003
    assert rotation_error_deg(robust.camera.R, cam.R) < 0.3
    assert np.abs(robust.residuals[bad]).max() > 20  # outliers keep their residuals
    assert robust.redundancy == 2 * 21 - 6


def test_seed_000_texture_image_from_face_landmarks() -> None:
    """Seed 000: an uncalibrated texture image oriented by a few model points (the face
    landmarks) with known intrinsics."""
    from meshwright.synth import default_photo_cameras, face_scene
    from meshwright.synth.face import FaceRelief

    scene = face_scene()
    face = scene.parts[scene.find("face")]
    assert isinstance(face, FaceRelief)
    X = np.array(list(face.landmarks().values()))[:10]
    cam = default_photo_cameras(scene, n_photos=3)[2]
    uv = cam.project(X) + np.random.default_rng(1).normal(0, 0.5, (len(X), 2))
    res = resect(cam.replace(R=np.eye(3), t=np.zeros(3)), X, uv)
    err = res.camera.center - cam.center
    assert np.all(np.abs(err) < 4 * res.center_std), (err, res.center_std)
    assert res.center_std.max() < 0.01  # better than 1 cm at 0.6 m with 10 landmarks


def test_bad_input() -> None:
    cam = _camera()
    X = scene_points(10)
    uv = cam.project(X)
    with pytest.raises(TooFewPointsError, match="at least 4 control points"):
        resect(cam, X[:3], uv[:3])
    with pytest.raises(ValidationError, match="pixels"):
        resect(cam, X, uv[:9])
    nan = uv.copy()
    nan[4, 1] = np.nan
    with pytest.raises(ValidationError, match="non-finite"):
        resect(cam, X, nan)
    line = np.outer(np.linspace(-0.1, 0.1, 6), [1.0, 0.2, 0.3])
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        resect(cam, line, cam.project(line))
    with pytest.raises(ValidationError, match="sigma_px"):
        resect(cam, X, uv, sigma_px=-1.0)
    with pytest.raises(ValidationError, match="Camera"):
        resect(cam.K, X, uv)  # type: ignore[arg-type]


def test_points_behind_the_camera_are_refused() -> None:
    """Observations that only a camera with points on both sides could make (a pinhole
    projects points behind it mirrored through the centre)."""
    cam = scene_cameras()[0]
    inside = cam.replace(t=-cam.R @ np.array([0.0, -0.02, 0.0]))
    X = scene_points(30)
    h = np.column_stack([X, np.ones(30)]) @ inside.P.T
    behind = int(np.count_nonzero(h[:, 2] < 0))
    with pytest.raises(DegenerateGeometryError, match=f"{behind} of 30 control points lie behind"):
        resect(inside, X, h[:, :2] / h[:, 2:])
