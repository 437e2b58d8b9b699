"""Least-squares fits: planted primitives recovered within noise, predicted precision, invariance,
bad input."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.cloud.fitting import (
    fit_circle,
    fit_cylinder,
    fit_line,
    fit_plane,
    fit_shape,
    fit_sphere,
)
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform

SIGMA = 1e-3  # metres


def unit_rows(rng: np.random.Generator, n: int) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1)[:, None]


def sphere_points(rng, n=2000, c=(1.0, 2.0, 3.0), r=0.5, sigma=SIGMA):
    return np.asarray(c) + r * unit_rows(rng, n) + rng.normal(scale=sigma, size=(n, 3))


def plane_points(rng, n=2000, sigma=SIGMA):
    n_true = np.array([1.0, 2.0, 2.0]) / 3.0
    basis = np.linalg.svd(n_true[None])[2][1:]
    uv = rng.uniform(-1, 1, (n, 2))
    return 4.0 * n_true + uv @ basis + rng.normal(scale=sigma, size=(n, 1)) * n_true, n_true


def cylinder_points(rng, n=3000, r=0.2, sigma=SIGMA):
    axis = np.array([0.0, 0.6, 0.8])
    basis = np.linalg.svd(axis[None])[2][1:]
    a = rng.uniform(0, 2 * np.pi, n)
    t = rng.uniform(-1, 1, n)
    radial = np.cos(a)[:, None] * basis[0] + np.sin(a)[:, None] * basis[1]
    p0 = np.array([0.5, -0.2, 0.1])
    pts = p0 + t[:, None] * axis + (r + rng.normal(scale=sigma, size=n))[:, None] * radial
    return pts, axis, p0


def circle_points(rng, n=1000, r=0.3, sigma=SIGMA):
    normal = np.array([0.0, 0.0, 1.0])
    a = rng.uniform(0, 2 * np.pi, n)
    c = np.array([1.0, -1.0, 0.5])
    pts = c + np.c_[r * np.cos(a), r * np.sin(a), np.zeros(n)]
    return pts + rng.normal(scale=sigma, size=(n, 3)), c, normal


def test_sphere_recovered_within_predicted_std() -> None:
    rng = np.random.default_rng(1)
    fit = fit_sphere(sphere_points(rng))
    assert abs(fit.radius - 0.5) < 3 * fit.radius_std + 1e-12
    assert np.all(np.abs(fit.center - [1, 2, 3]) < 3 * fit.center_std)
    assert fit.rms == pytest.approx(SIGMA, rel=0.1)
    assert fit.sigma0 == pytest.approx(SIGMA, rel=0.1)
    assert fit.residuals.shape == (2000,)


def test_plane_recovered_within_predicted_std() -> None:
    rng = np.random.default_rng(2)
    pts, n_true = plane_points(rng)
    fit = fit_plane(PointCloud(pts))
    assert np.all(np.abs(fit.normal - n_true) < 3 * fit.normal_std + 1e-12)
    assert abs(fit.offset - 4.0) < 3 * fit.offset_std
    assert fit.rms == pytest.approx(SIGMA, rel=0.1)
    np.testing.assert_allclose(fit.residuals, pts @ fit.normal - fit.offset)


def test_line_recovered() -> None:
    rng = np.random.default_rng(3)
    d = np.array([2.0, -1.0, 2.0]) / 3.0
    t = rng.uniform(-1, 1, 1500)
    pts = np.array([0.1, 0.2, 0.3]) + t[:, None] * d + rng.normal(scale=SIGMA, size=(1500, 3))
    fit = fit_line(pts)
    assert np.all(np.abs(fit.direction - d) < 3 * fit.direction_std + 1e-12)
    # the fitted point lies on the true line within 3 std across it
    q = fit.point - [0.1, 0.2, 0.3]
    assert np.linalg.norm(q - (q @ d) * d) < 3 * np.linalg.norm(fit.point_std)
    # two perpendicular noise components: RMS distance = sqrt(2) sigma
    assert fit.rms == pytest.approx(np.sqrt(2) * SIGMA, rel=0.1)
    assert fit.sigma0 == pytest.approx(SIGMA, rel=0.1)


def test_circle_recovered() -> None:
    rng = np.random.default_rng(4)
    pts, c, normal = circle_points(rng)
    fit = fit_circle(pts)
    assert abs(fit.radius - 0.3) < 3 * fit.radius_std
    assert np.all(np.abs(fit.center - c) < 3 * fit.center_std + 1e-12)
    assert np.all(np.abs(fit.normal - normal) < 3 * fit.normal_std + 1e-9)
    assert fit.sigma0 == pytest.approx(SIGMA, rel=0.1)
    np.testing.assert_allclose(fit.distances, np.hypot(fit.heights, fit.residuals))


def test_cylinder_recovered() -> None:
    rng = np.random.default_rng(5)
    pts, axis, p0 = cylinder_points(rng)
    fit = fit_cylinder(pts)
    assert abs(fit.radius - 0.2) < 3 * fit.radius_std
    assert np.all(np.abs(fit.axis - axis) < 3 * fit.axis_std + 1e-12)
    q = fit.point - p0
    assert np.linalg.norm(q - (q @ axis) * axis) < 3 * np.linalg.norm(fit.point_std)
    assert fit.rms == pytest.approx(SIGMA, rel=0.1)


def test_predicted_std_matches_monte_carlo() -> None:
    """200 noisy trials: the spread of the radius and the normal agrees with the prediction."""
    rng = np.random.default_rng(6)
    radii, r_pred, normals, n_pred = [], [], [], []
    base = 0.5 * unit_rows(rng, 300)
    pbase, _ = plane_points(rng, n=300, sigma=0.0)
    n_true = np.array([1.0, 2.0, 2.0]) / 3.0
    for _ in range(200):
        s = fit_sphere(base + rng.normal(scale=SIGMA, size=base.shape))
        radii.append(s.radius)
        r_pred.append(s.radius_std)
        p = fit_plane(pbase + rng.normal(scale=SIGMA, size=(300, 1)) * n_true)
        normals.append(p.normal)
        n_pred.append(p.normal_std)
    assert np.std(radii, ddof=1) == pytest.approx(np.mean(r_pred), rel=0.2)
    mc = np.std(np.asarray(normals), axis=0, ddof=1)
    pred = np.mean(np.asarray(n_pred), axis=0)
    big = pred > 1e-6  # the component along the normal has second-order spread only
    assert big.sum() >= 2
    np.testing.assert_allclose(mc[big], pred[big], rtol=0.2)


@pytest.mark.parametrize("shape", ["plane", "sphere", "circle", "line", "cylinder"])
def test_rigid_motion_invariance(shape: str) -> None:
    rng = np.random.default_rng(7)
    if shape == "plane":
        pts, _ = plane_points(rng, 500)
    elif shape == "sphere":
        pts = sphere_points(rng, 500)
    elif shape == "circle":
        pts = circle_points(rng, 500)[0]
    elif shape == "line":
        pts = np.outer(rng.uniform(-1, 1, 500), [0.0, 0.6, 0.8]) + rng.normal(
            scale=SIGMA, size=(500, 3)
        )
    else:
        pts = cylinder_points(rng, 1500)[0]
    T = RigidTransform.from_rotvec(rng.normal(size=3), rng.normal(size=3) * 5)
    a, b = fit_shape(pts, shape), fit_shape(T.apply(pts), shape)
    np.testing.assert_allclose(np.abs(a.residuals), np.abs(b.residuals), atol=1e-8)
    assert b.rms == pytest.approx(a.rms, rel=1e-6)
    pa, pb = a.parameters(), b.parameters()
    for key in ("radius",):
        if key in pa:
            assert pb[key] == pytest.approx(pa[key], rel=1e-7)
    for key in ("center", "centroid"):
        if key in pa:
            np.testing.assert_allclose(pb[key], T.apply(np.asarray(pa[key])[None])[0], atol=1e-7)
    for key in ("normal", "direction", "axis"):
        if key in pa:
            moved = T.R @ np.asarray(pa[key])
            assert abs(abs(moved @ np.asarray(pb[key])) - 1) < 1e-9
            # precision is a property of the geometry: its total is invariant
            assert np.linalg.norm(pb["std"][key]) == pytest.approx(
                np.linalg.norm(pa["std"][key]), rel=1e-3
            )


def test_input_is_not_mutated_and_result_is_frozen() -> None:
    rng = np.random.default_rng(8)
    pts = sphere_points(rng, 100)
    before = pts.copy()
    fit = fit_sphere(pts)
    np.testing.assert_array_equal(pts, before)
    with pytest.raises(ValueError):
        fit.center[0] = 0.0
    with pytest.raises(AttributeError):
        fit.radius = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("fitter", "k"),
    [(fit_plane, 3), (fit_sphere, 5), (fit_circle, 4), (fit_line, 3), (fit_cylinder, 6)],
)
def test_too_few_and_identical_points(fitter, k) -> None:
    with pytest.raises(TooFewPointsError, match=f"at least {k} points"):
        fitter(np.random.default_rng(0).normal(size=(k - 1, 3)))
    with pytest.raises(DegenerateGeometryError, match="identical"):
        fitter(np.tile([1.0, 2.0, 3.0], (20, 1)))
    with pytest.raises(TooFewPointsError):
        fitter(np.empty((0, 3)))


def test_collinear_points_for_plane_and_coplanar_for_sphere() -> None:
    t = np.linspace(0, 1, 50)
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        fit_plane(np.outer(t, [1.0, 2.0, 3.0]) + np.ones(3))
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        fit_circle(np.outer(t, [1.0, 2.0, 3.0]))
    flat = np.c_[np.random.default_rng(0).uniform(size=(50, 2)), np.zeros(50)]
    with pytest.raises(DegenerateGeometryError, match="coplanar"):
        fit_sphere(flat)


def test_nan_and_bad_shape_rejected() -> None:
    pts = np.random.default_rng(0).normal(size=(10, 3))
    pts[3, 1] = np.nan
    with pytest.raises(ValidationError, match="non-finite"):
        fit_plane(pts)
    with pytest.raises(ValidationError, match=r"shape \(\*, 3\)"):
        fit_sphere(np.zeros((10, 2)))
    with pytest.raises(ValidationError, match="shape"):
        fit_shape(np.zeros((10, 3)), "cone")
