"""RANSAC fits: planted primitives recovered among 30 % outliers; the real gym-ball scan."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.cloud.fitting import fit_shape
from meshwright.cloud.fitting_ransac import (
    RANSAC_FITTERS,
    ransac_plane,
    ransac_sphere,
)
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.transform import RigidTransform
from meshwright.io import load

from .test_fitting import SIGMA, circle_points, cylinder_points, plane_points, sphere_points


def planted(shape: str, rng: np.random.Generator) -> np.ndarray:
    if shape == "plane":
        return plane_points(rng, 1400)[0]
    if shape == "sphere":
        return sphere_points(rng, 1400)
    if shape == "circle":
        return circle_points(rng, 1400)[0]
    if shape == "line":
        t = rng.uniform(-1, 1, 1400)
        return np.outer(t, [0.0, 0.6, 0.8]) + rng.normal(scale=SIGMA, size=(1400, 3))
    return cylinder_points(rng, 1400)[0]


@pytest.mark.parametrize("shape", ["plane", "sphere", "circle", "line", "cylinder"])
def test_ransac_with_30_percent_outliers_matches_clean_fit(shape: str) -> None:
    rng = np.random.default_rng(11)
    good = planted(shape, rng)
    lo, hi = good.min(axis=0) - 0.5, good.max(axis=0) + 0.5
    bad = rng.uniform(lo, hi, size=(600, 3))  # 30 % of 2000
    pts = np.concatenate([good, bad])
    result = RANSAC_FITTERS[shape](pts, 4 * SIGMA, seed=3, iterations=3000)
    clean = fit_shape(good, shape)
    truth = np.r_[np.ones(len(good), bool), np.zeros(len(bad), bool)]
    inl = np.asarray(result.inliers)
    assert inl.shape == (2000,)
    # nearly all planted points found; the few outliers that fall within 4 mm stay in
    assert inl[truth].mean() > 0.99
    assert inl[~truth].sum() < 0.05 * len(bad)
    pr, pc = result.fit.parameters(), clean.parameters()
    for key in ("radius", "offset"):
        if key in pr:
            assert abs(pr[key] - pc[key]) < 3 * pc["std"][key] + 1e-9
    for key in ("center",):
        if key in pr:
            np.testing.assert_array_less(
                np.abs(np.subtract(pr[key], pc[key])), 3 * np.asarray(pc["std"][key]) + 1e-9
            )
    for key in ("normal", "direction", "axis"):
        if key in pr:
            cos = abs(float(np.dot(pr[key], pc[key])))
            assert np.degrees(np.arccos(min(cos, 1.0))) < 0.05
    assert result.fit.rms < 2 * SIGMA


def test_ransac_is_seeded_and_rigid_motion_invariant() -> None:
    rng = np.random.default_rng(12)
    pts = np.concatenate([sphere_points(rng, 700), rng.uniform(0, 4, size=(300, 3))])
    a = ransac_sphere(pts, 4e-3, seed=5)
    b = ransac_sphere(pts, 4e-3, seed=5)
    np.testing.assert_array_equal(a.inliers, b.inliers)
    T = RigidTransform.from_rotvec([0.3, -1.0, 0.5], [10.0, -3.0, 2.0])
    c = ransac_sphere(T.apply(pts), 4e-3, seed=5)
    assert c.fit.radius == pytest.approx(a.fit.radius, abs=1e-4)
    np.testing.assert_allclose(c.fit.center, T.apply(a.fit.center[None])[0], atol=1e-4)


def test_plain_inlier_refinement_also_recovers_the_sphere() -> None:
    rng = np.random.default_rng(13)
    pts = np.concatenate([sphere_points(rng, 700), rng.uniform(0, 4, size=(300, 3))])
    robust = ransac_sphere(pts, 4e-3, seed=1)
    plain = ransac_sphere(pts, 4e-3, seed=1, refine="inliers")
    assert plain.fit.radius == pytest.approx(0.5, abs=3 * plain.fit.radius_std + 1e-4)
    assert abs(plain.fit.radius - robust.fit.radius) < 3 * robust.fit.radius_std
    assert plain.n_inliers == pytest.approx(robust.n_inliers, abs=5)


def test_ransac_bad_input() -> None:
    with pytest.raises(TooFewPointsError, match="at least 5 points"):
        ransac_sphere(np.zeros((4, 3)) + np.arange(4)[:, None], 0.01)
    with pytest.raises(DegenerateGeometryError, match="identical"):
        ransac_plane(np.ones((50, 3)), 0.01)
    with pytest.raises(ValidationError, match="refine"):
        ransac_plane(np.random.default_rng(0).normal(size=(50, 3)), 0.1, refine="best")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="threshold"):
        ransac_plane(np.random.default_rng(0).normal(size=(50, 3)), -1.0)
    line = np.outer(np.linspace(0, 1, 50), [1.0, 2.0, 3.0])
    with pytest.raises(DegenerateGeometryError):
        ransac_plane(line, 0.01)
    with pytest.raises(DegenerateGeometryError, match="radius"):
        ransac_sphere(sphere_points(np.random.default_rng(0), 100), 0.01, radius_range=(2, 3))


@pytest.mark.slow
def test_gym_ball_sphere(data_dir) -> None:
    """Real ARKit scan of a gym ball on the floor (the file's truncated last line is skipped)."""
    cloud = load(data_dir / "scans/known_geometry/Gym_Ball_iPad_1.xyz")
    assert len(cloud) == 35935
    result = ransac_sphere(cloud, 0.01, seed=0, iterations=3000, radius_range=(0.05, 2.0))
    # an independent fit gives r ~ 0.349 m, RMS ~ 5.5 mm; this one (seeds 0-2 alike):
    # r 0.34425 m +- 0.18 mm, RMS 5.50 mm, 5505 inliers of 35935
    assert 0.335 < result.fit.radius < 0.36
    assert result.fit.rms < 8e-3
    assert result.n_inliers > 5000
    assert result.fit.radius_std < 1e-3
