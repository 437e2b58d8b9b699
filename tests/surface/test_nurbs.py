"""NURBS fitting (seed 004, eq. 9-15): recovery of known surfaces, LM, errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial import cKDTree

from meshwright.core.errors import (
    DegenerateGeometryError,
    TooFewPointsError,
    ValidationError,
)
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load
from meshwright.surface.bspline import NurbsSurface, basis_matrix, evaluate, sample_mesh
from meshwright.surface.nurbs import (
    fit_bspline,
    optimize_nurbs,
    parameterize_grid,
    parameterize_plane,
    project_points,
    surface_residuals,
)
from meshwright.surface.nurbs_fit import fit_nurbs


def known_surface(seed: int = 1, shape: tuple[int, int] = (6, 5)) -> NurbsSurface:
    """A bicubic height field over 74 x 54 (seed 004's plate size), heights 0..12."""
    rng = np.random.default_rng(seed)
    nu, nv = shape
    gx, gy = np.meshgrid(np.linspace(0, 74, nu), np.linspace(0, 54, nv), indexing="ij")
    return NurbsSurface.bspline(np.dstack([gx, gy, rng.uniform(0, 12, (nu, nv))]), unit="mm")


def test_known_bspline_is_recovered_within_the_noise() -> None:
    true = known_surface()
    rng = np.random.default_rng(2)
    uv = rng.uniform(0, 1, (1500, 2))
    sigma = 0.05
    noisy = evaluate(true, uv) + rng.normal(0, sigma, (1500, 3))
    fit = fit_nurbs(PointCloud(noisy, unit="mm"), n_control=(6, 5), uv=uv, optimize=False)
    assert fit.parameterization == "given" and fit.unit == "mm"
    # residual vectors of a linear LSQ: E|r|^2 = 3 sigma^2 (1 - n_control / n_points)
    expected = sigma * np.sqrt(3 * (1 - 30 / 1500))
    assert fit.rms == pytest.approx(expected, rel=0.05)
    # with the true knots the spline space is the true one: control points within the noise
    same = fit_bspline(noisy, uv, n_control=(6, 5), knots=(true.knots_u, true.knots_v))
    Bu = basis_matrix(true.knots_u, 3, uv[:, 0]).toarray()
    Bv = basis_matrix(true.knots_v, 3, uv[:, 1]).toarray()
    A = (Bu[:, :, None] * Bv[:, None, :]).reshape(len(uv), -1)
    std = sigma * np.sqrt(np.diag(np.linalg.inv(A.T @ A))).reshape(6, 5, 1)
    z = (same.control_points - true.control_points) / std  # standard normal if unbiased
    assert 0.6 < float(np.mean(z**2)) < 1.4 and np.abs(z).max() < 4.5
    grid = sample_mesh(same, 30, 30)
    dev = np.linalg.norm(grid.vertices - evaluate(true, grid.vertex_attributes["uv"]), axis=1)
    assert dev.mean() < 0.5 * sigma and dev.max() < 3 * sigma


def test_bilinear_data_is_fitted_exactly_by_a_bicubic() -> None:
    rng = np.random.default_rng(3)
    uv = rng.uniform(0, 1, (300, 2))
    u, v = uv[:, :1], uv[:, 1:]
    pts = np.hstack([10 * u, 8 * v, 1 + 2 * u - 3 * v + 4 * u * v])
    s = fit_bspline(pts, uv, degree=3, n_control=(5, 6))
    assert surface_residuals(s, pts, uv).max() < 1e-10


@pytest.mark.slow
def test_lm_lowers_the_rms_to_the_noise_on_a_plane_parameterised_cloud() -> None:
    true = known_surface(seed=4, shape=(5, 5))
    rng = np.random.default_rng(5)
    sigma = 0.02
    pts = evaluate(true, rng.uniform(0, 1, (400, 2))) + rng.normal(0, sigma, (400, 3))
    cloud = PointCloud(pts, unit="mm")
    fit = fit_nurbs(cloud, n_control=(5, 5), max_iterations=20)
    assert fit.parameterization == "plane" and fit.unit == "mm"
    assert fit.rms < 0.5 * fit.rms_linear
    # orthogonal residuals keep the normal component of the noise: about sigma
    assert fit.rms < 1.2 * sigma
    assert fit.history[-1] < fit.history[0] and fit.n_iterations >= 1
    assert np.all(np.diff(fit.surface.knots_u) >= 0) and np.all(np.diff(fit.surface.knots_v) >= 0)
    m = fit.metrics()
    assert m["rms"] == fit.rms and m["rms_before_lm"] == fit.rms_linear
    assert m["lm_cost_history"] == list(fit.history)


@pytest.mark.slow
def test_lm_on_a_subset_reaches_the_noise_on_every_point() -> None:
    true = known_surface(seed=4, shape=(5, 5))
    rng = np.random.default_rng(6)
    sigma = 0.02
    pts = evaluate(true, rng.uniform(0, 1, (1600, 2))) + rng.normal(0, sigma, (1600, 3))
    fit = fit_nurbs(PointCloud(pts, unit="mm"), n_control=(5, 5), max_iterations=20,
                    max_lm_points=400)  # fmt: skip
    # reported over all 1600 points, each at its foot point on the refined surface
    assert fit.residuals.shape == (1600,) and fit.uv.shape == (1600, 2)
    assert fit.rms < 0.5 * fit.rms_linear
    assert fit.rms < 1.2 * sigma
    with pytest.raises(ValidationError, match="max_lm_points"):
        fit_nurbs(PointCloud(pts), n_control=(5, 5), max_lm_points=10)


@pytest.mark.slow
def test_lm_recovers_the_rational_quarter_cylinder() -> None:
    """A parabola cannot be a circle; the LM over weights and parameters makes it one."""
    r = 10.0
    th, z = np.meshgrid(np.linspace(0, np.pi / 2, 25), np.linspace(0, 5, 6), indexing="ij")
    pts = np.column_stack([r * np.cos(th).ravel(), r * np.sin(th).ravel(), z.ravel()])
    uv = np.column_stack([(th / (np.pi / 2)).ravel(), (z / 5).ravel()])
    fit = fit_nurbs(pts, degree=(2, 1), n_control=(3, 2), uv=uv, optimize_knots=False)
    assert fit.rms_linear > 1e-2 * r
    assert fit.rms < 1e-6 * r
    w = fit.surface.weights[:, 0]
    # the conic shape factor of a 90-degree arc: w1^2 / (w0 w2) = cos^2(45 deg) = 1/2
    assert w[1] ** 2 / (w[0] * w[2]) == pytest.approx(0.5, rel=5e-3)
    mesh = sample_mesh(fit.surface, 40, 3)
    assert np.abs(np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1]) - r).max() < 1e-5 * r
    # the seed's penalty on the weights instead of the bound: slower (measured 1.5e-6 R after
    # the same budget, against 4e-8 R), weights still positive
    seed_way = fit_nurbs(
        pts, degree=(2, 1), n_control=(3, 2), uv=uv, optimize_knots=False,
        weight_constraint="penalty",
    )  # fmt: skip
    assert seed_way.rms < 1e-4 * r and seed_way.surface.weights.min() > 0
    with pytest.raises(ValidationError, match="weight_constraint"):
        fit_nurbs(pts, degree=(2, 1), n_control=(3, 2), weight_constraint="soft")


def test_grid_input_uses_chord_length_parameters() -> None:
    x, y = np.meshgrid(np.linspace(0, 1, 12) ** 2, np.linspace(0, 2, 9), indexing="ij")
    grid = np.dstack([x, y, 0.1 * np.sin(3 * x) * y])
    u, v = parameterize_grid(grid)
    np.testing.assert_allclose(v, np.linspace(0, 1, 9), atol=1e-12)
    assert u[0] == 0 and u[-1] == 1 and np.all(np.diff(u) > 0)
    uu, _ = parameterize_grid(grid, method="uniform")
    np.testing.assert_allclose(uu, np.linspace(0, 1, 12))
    fit = fit_nurbs(grid, n_control=(6, 5), optimize=False)
    assert fit.parameterization == "grid" and fit.rms < 1e-3
    with pytest.raises(ValidationError, match="method"):
        parameterize_grid(grid, method="centripetal")
    with pytest.raises(DegenerateGeometryError, match="coincide"):
        parameterize_grid(np.zeros((3, 3, 3)))


def test_mesh_with_grid_index_is_parameterised_by_its_grid() -> None:
    true = known_surface(seed=6, shape=(4, 4))
    ii, jj = np.meshgrid(np.arange(15), np.arange(11), indexing="ij")
    uv = np.column_stack([ii.ravel() / 14, jj.ravel() / 10])
    pts = evaluate(true, uv)
    no_faces = np.zeros((0, 3), dtype=np.int64)
    pairs = Mesh(pts, no_faces, vertex_attributes={"grid_index": uv * [14, 10]}, unit="mm")
    fit = fit_nurbs(pairs, n_control=(4, 4), knots="uniform", optimize=False)
    assert fit.parameterization == "grid_index" and fit.unit == "mm" and fit.rms < 1e-9
    np.testing.assert_allclose(fit.surface.control_points, true.control_points, atol=1e-8)
    # surface.grid_mesh's layout: flat row * w + col and meta["grid_shape"]
    flat = np.arange(15 * 11)
    full = Mesh(
        pts, no_faces, vertex_attributes={"grid_index": flat}, meta={"grid_shape": (15, 11)}
    )
    assert fit_nurbs(full, n_control=(4, 4), optimize=False).parameterization == "grid"
    keep = flat != 40  # one missing cell: the (row, col) grid is used
    holed = Mesh(
        pts[keep],
        no_faces,
        vertex_attributes={"grid_index": flat[keep]},
        meta={"grid_shape": (15, 11)},
    )
    fit = fit_nurbs(holed, n_control=(4, 4), knots="uniform", optimize=False)
    assert fit.parameterization == "grid_index" and fit.rms < 1e-9
    # a mesh without grid attributes is a cloud
    assert fit_nurbs(Mesh(pts, no_faces), n_control=4, optimize=False).parameterization == "plane"


def test_project_points_finds_foot_points() -> None:
    true = known_surface(seed=7, shape=(4, 4))
    rng = np.random.default_rng(8)
    uv = rng.uniform(0.1, 0.9, (200, 2))
    pts = evaluate(true, uv)
    start = np.clip(uv + rng.normal(0, 0.03, uv.shape), 0, 1)
    found, dist = project_points(true, pts, start, iterations=20)
    assert dist.max() < 1e-8
    np.testing.assert_allclose(found, uv, atol=1e-8)


@pytest.mark.slow
def test_seed_004_weld_bead_plate_nodal_grid() -> None:
    """Seed 004: a 74 x 54 mm plate with a 12 mm weld bead, 2,350 nodes, 0.05 mm noise."""
    rng = np.random.default_rng(3)
    x, y = np.meshgrid(np.linspace(0, 74, 47), np.linspace(0, 54, 50), indexing="ij")
    z = 12 * np.exp(-(((y - 27) / 7) ** 2)) * (0.9 + 0.1 * np.sin(x / 74 * np.pi))
    sigma = 0.05
    grid = np.dstack([x, y, z]) + rng.normal(0, sigma, (47, 50, 3))
    fit = fit_nurbs(grid, n_control=(10, 12))
    assert len(fit.residuals) == 2350 and fit.parameterization == "grid"
    assert fit.rms_linear > 3 * sigma  # chord parameters slide along the bead
    assert fit.rms < 1.1 * sigma and fit.max_error < 5 * sigma


@pytest.mark.slow
def test_real_bunny_scan_patch_against_the_reconstruction(data_dir: Path) -> None:
    """A 10 mm patch of the Cyberware scan bun000 (bun.conf pose: identity), fitted 5 x 5."""
    from meshwright.evaluate.distances import point_to_mesh_distances

    folder = data_dir / "scans" / "stanford_bunny"
    scan = load(folder / "bun000.ply")
    zipper = load(folder / "reconstruction" / "bun_zipper.ply")
    assert isinstance(scan, PointCloud) and isinstance(zipper, Mesh)
    pts = scan.points
    centre = pts[cKDTree(pts).query(np.median(pts, axis=0))[1]]
    patch = pts[np.linalg.norm(pts - centre, axis=1) < 0.010]
    assert len(patch) > 500
    fit = fit_nurbs(patch, n_control=5, max_iterations=20)
    assert fit.rms < 0.5 * fit.rms_linear  # measured 0.33 mm -> 0.10 mm
    assert fit.rms < 0.15e-3
    # the fitted surface lies as close to the zippered reconstruction as the scan points do
    to_zipper = point_to_mesh_distances(evaluate(fit.surface, fit.uv), zipper)
    scan_to_zipper = point_to_mesh_distances(patch, zipper)
    assert np.sqrt(np.mean(to_zipper**2)) < 1.3 * np.sqrt(np.mean(scan_to_zipper**2))


def test_errors_name_the_problem() -> None:
    rng = np.random.default_rng(9)
    pts = rng.uniform(0, 1, (40, 3))
    with pytest.raises(TooFewPointsError, match="8 x 8 control net needs at least 64 points"):
        fit_nurbs(pts)
    with pytest.raises(TooFewPointsError, match="4 x 4 control net needs at least 16"):
        fit_bspline(pts[:10], rng.uniform(0, 1, (10, 2)), n_control=4)
    bad = pts.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValidationError, match="non-finite"):
        fit_nurbs(bad, n_control=4)
    for degree in (0, 10, 2.5):
        with pytest.raises(ValidationError, match="degree"):
            fit_nurbs(pts, n_control=4, degree=degree)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="at least 4 control points"):
        fit_nurbs(pts, n_control=3, degree=3)
    line = np.outer(np.linspace(0, 1, 50), [1.0, 2.0, 3.0])
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        parameterize_plane(line)
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        fit_nurbs(line, n_control=4, optimize=False)
    with pytest.raises(TooFewPointsError, match="3 points"):
        parameterize_plane(pts[:2])
    with pytest.raises(ValidationError, match="knots"):
        fit_nurbs(pts, n_control=4, knots="clever")
    with pytest.raises(ValidationError, match="n_control"):
        fit_nurbs(pts, n_control=(4, 4, 4))  # type: ignore[arg-type]


def test_empty_knot_spans_are_singular_or_smoothed() -> None:
    rng = np.random.default_rng(10)
    uv = np.vstack([rng.uniform(0, 0.3, (150, 2)), [[1.0, 1.0]]])  # nothing in most spans
    pts = np.column_stack([uv, np.sin(uv[:, 0])])
    with pytest.raises(DegenerateGeometryError, match="singular"):
        fit_bspline(pts, uv, n_control=6, knots="uniform")
    # the thin-plate penalty where data is missing makes the system regular by itself
    fit = fit_nurbs(pts, n_control=6, uv=uv, knots="uniform", optimize=False)
    assert fit.smoothing == 0.0 and fit.support_smoothing == pytest.approx(0.01)
    assert fit.rms < 1e-3
    # trimmed: sampled only over the data (the corner cell with its single point aside)
    mesh = fit.sample(31, 31)
    suv = mesh.vertex_attributes["uv"]
    assert np.all(np.all(suv <= 0.3 + 1.5 / 30, axis=1) | np.all(suv >= 0.9, axis=1))
    # without it, the old fallback: a tiny global smoothing
    plain = fit_nurbs(pts, n_control=6, uv=uv, knots="uniform", optimize=False,
                      support_smoothing=0.0)  # fmt: skip
    assert plain.smoothing == pytest.approx(1e-6) and np.isfinite(plain.rms)
    with pytest.raises(ValidationError, match="smoothing"):
        fit_bspline(pts, uv, n_control=6, smoothing=-1.0)
    with pytest.raises(ValidationError, match="support_smoothing"):
        fit_nurbs(pts, n_control=6, support_smoothing=float("nan"))


def test_optimize_rejects_bad_options() -> None:
    true = known_surface(shape=(4, 4))
    uv = np.random.default_rng(11).uniform(0, 1, (50, 2))
    pts = evaluate(true, uv)
    with pytest.raises(ValidationError, match="domain"):
        optimize_nurbs(true, pts, uv + 2.0)
    with pytest.raises(ValidationError, match="max_iterations"):
        optimize_nurbs(true, pts, uv, max_iterations=0)
    with pytest.raises(ValidationError, match="min_weight"):
        optimize_nurbs(true, pts, uv, min_weight=-1.0)
    with pytest.raises(ValidationError, match="max_weight"):
        optimize_nurbs(true, pts, uv, max_weight=0.5)
    with pytest.raises(ValidationError, match="point_margin"):
        optimize_nurbs(true, pts, uv, point_margin=-1.0)
    exact = optimize_nurbs(true, pts, uv, max_iterations=3)
    assert exact.history[0] < 1e-20 and exact.n_iterations <= 3


def test_knot_optimisation_follows_a_step_and_the_penalty_keeps_knots_apart() -> None:
    """Seed 004 eq. 9-15: free knots move to the feature; alpha R(gap) keeps them ordered."""
    uu, vv = np.meshgrid(np.linspace(0, 1, 60), np.linspace(0, 1, 8), indexing="ij")
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    step = np.tanh((uv[:, 0] - 0.25) / 0.04)
    pts = np.column_stack([10 * uv[:, 0], 5 * uv[:, 1], step + 0.3 * uv[:, 1]])
    kw: dict[str, Any] = {
        "uv": uv,
        "knots": "uniform",
        "optimize_weights": False,
        "optimize_parameters": False,
    }
    fixed = fit_nurbs(pts, n_control=(5, 4), optimize_knots=False, **kw)
    free = fit_nurbs(pts, n_control=(5, 4), **kw)
    assert fixed.surface.knots_u[4] == 0.5
    assert free.rms < 0.8 * fixed.rms
    assert abs(free.surface.knots_u[4] - 0.25) < abs(fixed.surface.knots_u[4] - 0.25) - 0.15
    start = fit_bspline(pts, uv, n_control=(6, 4), knots="uniform")
    for gap in (1e-3, 0.15):
        out = optimize_nurbs(start, pts, uv, weights=False, parameters=False, min_knot_gap=gap)
        gaps = np.diff(out.surface.knots_u[3:-3])
        assert gaps.min() > 0.95 * gap
        assert out.history[-1] < out.history[0]
