"""Laser triangulation (meshwright.laser.triangulate): points on the true plane, per-point
covariance against the actual errors (normalised errors ~1), dropped rays, PLY covariance."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.camera import Camera
from meshwright.io.ply import read_ply, write_ply
from meshwright.laser.plane import LaserPlaneFit, calibrate_laser_plane
from meshwright.laser.triangulate import triangulate_stripes
from tests.laser.synthetic import BOARD, Stripe, board_poses, sensor, stripe_on_board

SIGMA = 0.3


def _exact_plane(n: np.ndarray, d: float) -> LaserPlaneFit:
    return LaserPlaneFit(n, d, np.zeros((4, 4)), 0.0, 0.0, 0, 0, unit="m")


def _scan(cam: Camera, n: np.ndarray, d: float, seed: int) -> tuple[Stripe, np.ndarray, Stripe]:
    """A stripe (one per row) on a board pose not used for calibration: noisy and exact."""
    pose = board_poses(1, seed=50 + seed)[0]
    rng = np.random.default_rng(seed)
    noisy, X = stripe_on_board(cam, n, d, pose, sigma=SIGMA, rng=rng)
    exact, _ = stripe_on_board(cam, n, d, pose)
    return noisy, X, exact


def test_exact_plane_and_pixels_give_the_true_points() -> None:
    cam, n, d = sensor()
    _, X, exact = _scan(cam, n, d, 0)
    pc = triangulate_stripes(exact, cam, _exact_plane(n, d))
    assert len(pc) == len(X) and pc.unit == "m"
    np.testing.assert_allclose(pc.points, X, rtol=0, atol=1e-9)
    assert pc.meta["dropped_parallel"] == 0 and pc.meta["dropped_behind"] == 0


def test_errors_within_predicted_precision_stripe_noise_only() -> None:
    cam, n, d = sensor()
    z = []
    for seed in range(20):
        noisy, X, _ = _scan(cam, n, d, seed)
        pc = triangulate_stripes(noisy, cam, _exact_plane(n, d))
        C = pc.attributes["covariance"]
        e = pc.points - X
        # rank 1 (error along u only): the error lies along the covariance's main axis
        w, V = np.linalg.eigh(C)
        axis = V[:, :, 2]
        along = np.einsum("ki,ki->k", e, axis)
        assert np.all(
            np.linalg.norm(e - along[:, None] * axis, axis=1) < 1e-3 * np.abs(along) + 1e-12
        )
        z.append(along / np.sqrt(w[:, 2]))
        np.testing.assert_allclose(pc.attributes["sigma"], np.sqrt(w[:, 2] / 3), rtol=1e-9)
    zz = np.concatenate(z)
    assert np.std(zz) == pytest.approx(1.0, abs=0.05)
    assert abs(np.mean(zz)) < 0.05


def test_errors_within_predicted_precision_with_calibrated_plane() -> None:
    """Plane from noisy calibration views, then noisy scan points: chi² of the 3D errors with
    the full covariance (stripe along u: rank 1, plane: along the ray, rank 1) averages 2 over
    repeated runs."""
    cam, n, d = sensor()
    poses = board_poses(8)
    chi2 = []
    for seed in range(40):
        rng = np.random.default_rng(1000 + seed)
        stripes = [stripe_on_board(cam, n, d, p, sigma=SIGMA, rng=rng)[0] for p in poses]
        plane = calibrate_laser_plane(None, cam, BOARD, poses=poses, stripes=stripes)
        noisy, X, _ = _scan(cam, n, d, seed)
        pc = triangulate_stripes(noisy, cam, plane)
        e = (pc.points - X)[::25]
        C = pc.attributes["covariance"][::25]
        Ci = np.linalg.pinv(C, rcond=1e-9, hermitian=True)
        chi2.append(np.einsum("ki,kij,kj->k", e, Ci, e))
    full = float(np.mean(np.concatenate(chi2)))
    # chi² with 2 dof; the points of one run share the plane error: a wide band
    assert 1.4 < full < 2.8


def test_parallel_and_behind_rays_dropped_and_counted() -> None:
    cam, _, _ = sensor()
    plane = _exact_plane(np.array([0.0, 1.0, 0.0]), -0.05)  # y = 0.05 m: below the centre row
    uv = np.array([[319.5, 239.5], [319.5, 400.0], [319.5, 100.0], [np.nan, 3.0]])
    pts = Stripe(uv, np.full(4, 0.3), np.array([1.0, 0.9, 0.8, 0.7]), np.zeros(4, np.int64))
    pc = triangulate_stripes(pts, cam, plane)
    # centre ray: parallel; the upper row looks away from the plane (behind); NaN: invalid
    assert len(pc) == 1 and pc.attributes["index"].tolist() == [1]
    assert pc.meta["dropped_parallel"] == 1
    assert pc.meta["dropped_behind"] == 1
    assert pc.meta["dropped_invalid"] == 1
    assert np.all(np.isfinite(pc.points)) and pc.points[0, 1] == pytest.approx(0.05)
    assert pc.attributes["confidence"].tolist() == [0.9]


def test_covariance_written_as_ply_cov_attributes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    cam, n, d = sensor()
    noisy, _, _ = _scan(cam, n, d, 1)
    pc = triangulate_stripes(noisy, cam, _exact_plane(n, d))
    path = tmp_path / "scan.ply"
    write_ply(pc, path, binary=False)
    header = path.read_text().split("end_header")[0]
    for name in ("cov_xx", "cov_xy", "cov_xz", "cov_yy", "cov_yz", "cov_zz", "sigma", "confidence"):
        assert f"property double {name}" in header or f"property float {name}" in header, name
    back = read_ply(path)
    np.testing.assert_allclose(
        back.attributes["covariance"], pc.attributes["covariance"], rtol=1e-12
    )


def test_world_frame_follows_the_camera_pose() -> None:
    cam, n, d = sensor()
    noisy, _, _ = _scan(cam, n, d, 2)
    posed = cam.replace(R=np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]), t=np.array([0.1, 0, 0]))
    pc_c = triangulate_stripes(noisy, cam, _exact_plane(n, d))
    pc_w = triangulate_stripes(noisy, posed, _exact_plane(n, d), frame="world")
    np.testing.assert_allclose(posed.world_to_camera(pc_w.points), pc_c.points, atol=1e-12)
    R = posed.R
    np.testing.assert_allclose(
        np.einsum("ij,kjl,ml->kim", R, pc_w.attributes["covariance"], R),
        pc_c.attributes["covariance"],
        atol=1e-18,
    )
