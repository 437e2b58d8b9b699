"""Seed 002's DLT pieces: normalisation, the linear system, decomposition, centre, eq. 2.16.

Ground truth: synthetic cameras (tests/geometry/dlt_scenes.py) and the real Middlebury temple
cameras.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from meshwright.core.camera import Camera
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.geometry.dlt import (
    apply_projective_3d,
    decompose_projection_matrix,
    dlt_projection_matrix,
    dlt_triangulate,
    fit_projective_3d,
    normalize_points_2d,
    normalize_points_3d,
    projection_center,
)
from meshwright.io.middlebury import read_middlebury_par
from tests.geometry.dlt_scenes import rotation_error_deg, scene_cameras, scene_points


def _same_up_to_scale(A: np.ndarray, B: np.ndarray) -> float:
    a = A / np.linalg.norm(A)
    b = B / np.linalg.norm(B)
    return float(min(np.abs(a - b).max(), np.abs(a + b).max()))


# -- normalisation -----------------------------------------------------------------------------
def test_normalisation_follows_eq_2_1_to_2_4() -> None:
    rng = np.random.default_rng(3)
    uv = rng.uniform(0, 640, (25, 2))
    X = rng.uniform(-2, 5, (25, 3))
    uvn, N2 = normalize_points_2d(uv)
    Xn, N3 = normalize_points_3d(X)
    o2, o3 = -uv.mean(axis=0), -X.mean(axis=0)
    s2 = math.sqrt(2) * 25 / np.linalg.norm(uv + o2, axis=1).sum()
    s3 = math.sqrt(3) * 25 / np.linalg.norm(X + o3, axis=1).sum()
    np.testing.assert_allclose(N2, [[s2, 0, s2 * o2[0]], [0, s2, s2 * o2[1]], [0, 0, 1]])
    np.testing.assert_allclose(
        N3,
        [[s3, 0, 0, s3 * o3[0]], [0, s3, 0, s3 * o3[1]], [0, 0, s3, s3 * o3[2]], [0, 0, 0, 1]],
    )
    np.testing.assert_allclose((np.column_stack([uv, np.ones(25)]) @ N2.T)[:, :2], uvn)
    np.testing.assert_allclose((np.column_stack([X, np.ones(25)]) @ N3.T)[:, :3], Xn)
    np.testing.assert_allclose(np.linalg.norm(uvn, axis=1).mean(), math.sqrt(2))
    np.testing.assert_allclose(np.linalg.norm(Xn, axis=1).mean(), math.sqrt(3))


@given(
    arrays(
        np.float64,
        st.tuples(st.integers(2, 30), st.just(2)),
        elements=st.floats(-1e4, 1e4, allow_nan=False),
    )
)
def test_normalisation_properties(uv: np.ndarray) -> None:
    assume(np.linalg.norm(uv - uv.mean(axis=0), axis=1).sum() > 1e-3)
    uvn, N = normalize_points_2d(uv)
    scale = max(1.0, float(np.abs(uv).max()))
    assert np.abs(uvn.mean(axis=0)).max() < 1e-9 * scale / np.abs(N[0, 0] ** -1)
    assert abs(np.linalg.norm(uvn, axis=1).mean() - math.sqrt(2)) < 1e-9
    back = np.column_stack([uvn, np.ones(len(uv))]) @ np.linalg.inv(N).T
    np.testing.assert_allclose(back[:, :2], uv, atol=1e-9 * scale)


def test_normalisation_rejects_bad_input() -> None:
    with pytest.raises(DegenerateGeometryError, match="coincide"):
        normalize_points_3d(np.ones((5, 3)))
    with pytest.raises(TooFewPointsError, match="empty"):
        normalize_points_2d(np.zeros((0, 2)))
    with pytest.raises(ValidationError, match="non-finite"):
        normalize_points_2d([[0.0, 1.0], [np.nan, 2.0]])
    with pytest.raises(ValidationError, match=r"shape \(\*, 3\)"):
        normalize_points_3d(np.zeros((4, 2)))


# -- the linear system, exact data -------------------------------------------------------------
@pytest.mark.parametrize("solver", ["svd", "normal_equations"])
def test_exact_recovery_of_K_R_t(solver: str) -> None:
    X = scene_points()
    for cam in scene_cameras():
        P = dlt_projection_matrix(X, cam.project(X), solver=solver)  # type: ignore[arg-type]
        assert _same_up_to_scale(P, cam.P) < 1e-10
        got = decompose_projection_matrix(P, 640, 480, name=cam.name)
        np.testing.assert_allclose(got.K, cam.K, atol=1e-8)
        np.testing.assert_allclose(got.R, cam.R, atol=1e-10)
        np.testing.assert_allclose(got.t, cam.t, atol=1e-10)
        np.testing.assert_allclose(projection_center(P), cam.center, atol=1e-10)
        assert np.linalg.det(got.R) == pytest.approx(1.0, abs=1e-12)
        # |P[2, :3]| = 1: the third row gives depths in metres
        depth = X @ P[2, :3] + P[2, 3]
        np.testing.assert_allclose(depth, cam.world_to_camera(X)[:, 2], atol=1e-10)


@pytest.mark.parametrize("solver", ["svd", "normal_equations"])
def test_minimal_six_points(solver: str) -> None:
    X = scene_points(6, seed=5)
    cam = scene_cameras()[4]
    P = dlt_projection_matrix(X, cam.project(X), solver=solver)  # type: ignore[arg-type]
    assert _same_up_to_scale(P, cam.P) < 1e-9


def test_svd_and_normal_equations_agree_and_differ_in_conditioning() -> None:
    X = scene_points()
    cam = scene_cameras()[1]
    uv = cam.project(X) + np.random.default_rng(5).normal(0, 0.5, (len(X), 2))
    P1 = dlt_projection_matrix(X, uv, solver="svd")
    P2 = dlt_projection_matrix(X, uv, solver="normal_equations")
    c1 = decompose_projection_matrix(P1, 640, 480)
    c2 = decompose_projection_matrix(P2, 640, 480)
    # different constraints (|p| = 1 vs p34 = 1) give slightly different estimates
    assert abs(c1.fx / c2.fx - 1) < 2e-3
    assert np.linalg.norm(c1.center - c2.center) < 2e-3
    with pytest.raises(ValidationError, match="solver"):
        dlt_projection_matrix(X, uv, solver="qr")  # type: ignore[arg-type]


def test_dlt_is_covariant_under_a_similarity_of_the_world() -> None:
    """The normalisation makes the estimate independent of the world frame, noise included."""
    X = scene_points()
    cam = scene_cameras()[2]
    uv = cam.project(X) + np.random.default_rng(2).normal(0, 0.5, (len(X), 2))
    rot = Rotation.from_rotvec([0.3, -1.1, 0.7]).as_matrix()
    s, shift = 3.7, np.array([120.0, -40.0, 8.0])
    P = dlt_projection_matrix(X, uv)
    P2 = dlt_projection_matrix(s * X @ rot.T + shift, uv)
    a = decompose_projection_matrix(P, 640, 480)
    b = decompose_projection_matrix(P2, 640, 480)
    np.testing.assert_allclose(b.K, a.K, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.R, a.R @ rot.T, atol=1e-10)
    np.testing.assert_allclose(b.center, s * rot @ a.center + shift, atol=1e-8)


def test_skew_is_recovered_and_reported() -> None:
    cam = scene_cameras()[0]
    K = cam.K.copy()
    K[0, 1] = 4.0
    skewed = cam.replace(K=K)
    X = scene_points()
    got = decompose_projection_matrix(dlt_projection_matrix(X, skewed.project(X)), 640, 480)
    assert got.K[0, 1] == pytest.approx(4.0, abs=1e-8)
    assert got.K[1, 0] == 0.0 and got.K[2].tolist() == [0.0, 0.0, 1.0]


def test_decompose_fixes_the_sign_and_scale_of_P() -> None:
    cam = scene_cameras()[3]
    for factor in (-2.5, 1e-6, 7.0):
        got = decompose_projection_matrix(factor * cam.P, 640, 480, name="x")
        np.testing.assert_allclose(got.K, cam.K, atol=1e-9)
        np.testing.assert_allclose(got.R, cam.R, atol=1e-12)
        np.testing.assert_allclose(got.t, cam.t, atol=1e-12)
        assert got.name == "x" and got.width == 640 and got.height == 480


def test_decompose_rejects_a_camera_at_infinity() -> None:
    P = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])
    with pytest.raises(DegenerateGeometryError, match="singular"):
        decompose_projection_matrix(P, 640, 480)
    with pytest.raises(DegenerateGeometryError, match="infinity"):
        projection_center(P)
    with pytest.raises(ValidationError, match="non-finite"):
        decompose_projection_matrix(np.full((3, 4), np.nan), 640, 480)


# -- bad input for the linear system -------------------------------------------------------------
def test_too_few_points() -> None:
    X = scene_points(5)
    cam = scene_cameras()[0]
    with pytest.raises(TooFewPointsError, match=r"at least 6 control points.*got 5"):
        dlt_projection_matrix(X, cam.project(X))


def test_coplanar_points_are_refused() -> None:
    X = scene_points(30)
    X[:, 2] = 0.05  # a plane z = 0.05
    cam = scene_cameras()[0]
    with pytest.raises(DegenerateGeometryError, match="coplanar"):
        dlt_projection_matrix(X, cam.project(X))
    tilted = X @ Rotation.from_rotvec([0.4, 0.2, 0.1]).as_matrix().T
    with pytest.raises(DegenerateGeometryError, match="coplanar"):
        dlt_projection_matrix(tilted, cam.project(tilted))
    line = np.outer(np.linspace(-0.1, 0.1, 8), [1.0, 0.5, 0.2])
    with pytest.raises(DegenerateGeometryError, match="coplanar"):
        dlt_projection_matrix(line, cam.project(line))


def test_coincident_pixels_are_refused() -> None:
    X = scene_points(10)
    with pytest.raises(DegenerateGeometryError, match="coincide"):
        dlt_projection_matrix(X, np.full((10, 2), 100.0))


def test_mismatched_shapes_are_refused() -> None:
    with pytest.raises(ValidationError, match="pixels"):
        dlt_projection_matrix(scene_points(10), np.zeros((9, 2)))


# -- eq. 2.16 and the projective datum ---------------------------------------------------------
def test_triangulation_recovers_points_exactly() -> None:
    X = scene_points(40)
    cams = scene_cameras()
    Ps = np.stack([c.P for c in cams])
    ci = np.repeat(np.arange(len(cams)), len(X))
    pi = np.tile(np.arange(len(X)), len(cams))
    uv = np.vstack([c.project(X) for c in cams])
    got = dlt_triangulate(Ps * 3.0, ci, pi, uv, n_points=42)
    np.testing.assert_allclose(got[:40], X, atol=1e-12)
    assert np.isnan(got[40:]).all()  # points 40, 41 are not observed
    # points seen in one image only are NaN: camera 0 sees all 40, camera 1 only point 0
    partial = dlt_triangulate(Ps, ci[:41], pi[:41], uv[:41])
    np.testing.assert_allclose(partial[0], X[0], atol=1e-12)
    assert np.isnan(partial[1:]).all()


def test_triangulation_refuses_parallel_rays() -> None:
    cam = scene_cameras()[0]
    X = scene_points(3)
    Ps = np.stack([cam.P, 2.0 * cam.P])  # the same camera twice: zero intersection angle
    uv = np.vstack([cam.project(X), cam.project(X)])
    with pytest.raises(DegenerateGeometryError, match="parallel"):
        dlt_triangulate(Ps, [0, 0, 0, 1, 1, 1], [0, 1, 2, 0, 1, 2], uv)


def test_triangulation_reweighting_reduces_the_reprojection_error() -> None:
    X = scene_points(200)
    cams = scene_cameras()
    rng = np.random.default_rng(4)
    Ps = np.stack([c.P for c in cams])
    ci = np.repeat(np.arange(len(cams)), len(X))
    pi = np.tile(np.arange(len(X)), len(cams))
    uv = np.vstack([c.project(X) for c in cams]) + rng.normal(0, 1.0, (len(ci), 2))

    def rms(points: np.ndarray) -> float:
        proj = np.vstack([c.project(points) for c in cams])
        return float(np.sqrt(np.mean(np.sum((proj - uv) ** 2, axis=1))))

    plain = dlt_triangulate(Ps, ci, pi, uv, reweight=False)
    weighted = dlt_triangulate(Ps, ci, pi, uv)
    assert rms(weighted) < rms(plain)


def test_projective_fit_recovers_a_known_transformation() -> None:
    X = scene_points(20)
    H = np.array(
        [[1.1, 0.1, 0.0, 0.2], [0.0, 0.9, 0.2, -0.1], [0.05, 0.0, 1.0, 0.3], [0.1, -0.2, 0.05, 1.0]]
    )
    Y = apply_projective_3d(H, X)
    np.testing.assert_allclose(fit_projective_3d(X, Y), H, atol=1e-10)
    with pytest.raises(TooFewPointsError):
        fit_projective_3d(X[:4], Y[:4])


# -- real cameras: the Middlebury temple ---------------------------------------------------------
@pytest.fixture(scope="module")
def temple_cameras(data_dir: Path) -> list[Camera]:
    return read_middlebury_par(data_dir / "multiview" / "temple_sparse_ring" / "templeSR_par.txt")


def test_middlebury_decompose_and_rebuild(temple_cameras: list[Camera]) -> None:
    assert len(temple_cameras) == 16
    for cam in temple_cameras:
        P = cam.K @ np.hstack([cam.R, cam.t[:, None]])
        got = decompose_projection_matrix(-0.37 * P, cam.width, cam.height, name=cam.name)
        assert _same_up_to_scale(got.P, P) < 1e-9
        np.testing.assert_allclose(got.K, cam.K, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(got.R, cam.R, atol=1e-9)
        np.testing.assert_allclose(got.t, cam.t, atol=1e-9)
        np.testing.assert_allclose(projection_center(P), cam.center, atol=1e-9)


def test_middlebury_dlt_from_control_points(temple_cameras: list[Camera]) -> None:
    """Control points in the temple's bounding box (its README), projected by the real cameras:
    the DLT gives back each real camera."""
    lo, hi = np.array([-0.073568, 0.021728, -0.012445]), np.array([0.028855, 0.181892, 0.062736])
    X = np.random.default_rng(0).uniform(lo, hi, (30, 3))
    for cam in temple_cameras:
        got = decompose_projection_matrix(dlt_projection_matrix(X, cam.project(X)), 640, 480)
        np.testing.assert_allclose(got.K, cam.K, rtol=1e-8, atol=1e-8)
        assert rotation_error_deg(got.R, cam.R) < 1e-8
        np.testing.assert_allclose(got.center, cam.center, atol=1e-9)
