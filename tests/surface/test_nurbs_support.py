"""NURBS fits where data does not cover the parameter rectangle: coverage, the thin-plate
penalty where data is missing, trimmed sampling and the fit's own checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core.pointcloud import PointCloud
from meshwright.surface import nurbs_fit
from meshwright.surface.bspline import (
    NurbsSurface,
    clamped_uniform_knots,
    evaluate,
    parameterize_plane,
)
from meshwright.surface.nurbs import (
    NurbsOptimization,
    net_coverage,
    regularization,
    thin_plate_operator,
)
from meshwright.surface.nurbs_fit import fit_memory, fit_nurbs, support_grid


def plate(seed: int = 1) -> NurbsSurface:
    """A bicubic height field over 74 x 54 mm, heights 0..12 mm."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.linspace(0, 74, 6), np.linspace(0, 54, 6), indexing="ij")
    return NurbsSurface.bspline(np.dstack([gx, gy, rng.uniform(0, 12, (6, 6))]), unit="mm")


def missing_quadrant(n: int = 6000, sigma: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Noisy points of ``plate()`` with no data where u > 0.55 and v > 0.55."""
    rng = np.random.default_rng(1)
    uv = rng.uniform(0, 1, (n, 2))
    uv = uv[~((uv[:, 0] > 0.55) & (uv[:, 1] > 0.55))]
    return evaluate(plate(), uv) + rng.normal(0, sigma, (len(uv), 3)), uv


def test_thin_plate_operator_vanishes_on_planes_only() -> None:
    L = thin_plate_operator(5, 4)
    assert L.shape == (3 * 4 + 4 * 3 + 5 * 2, 20)
    ii, jj = np.meshgrid(np.arange(5.0), np.arange(4.0), indexing="ij")
    plane = (2.0 + 0.5 * ii - 3.0 * jj).ravel()
    assert np.abs(L @ plane).max() < 1e-12
    twist = (ii * jj).ravel()  # bilinear: no second differences along u or v, but twisted
    assert np.abs(L @ twist).max() == pytest.approx(np.sqrt(2.0))


def test_net_coverage_is_one_over_data_and_zero_without() -> None:
    rng = np.random.default_rng(0)
    uv = rng.uniform(0, 1, (20000, 2))
    ku = kv = clamped_uniform_knots(8, 3)
    full = net_coverage((ku, 3, kv, 3), uv)
    assert full.shape == (8, 8) and full.min() > 0.97
    quarter = uv[(uv[:, 0] < 0.5) & (uv[:, 1] < 0.5)]
    part = net_coverage((ku, 3, kv, 3), quarter)
    assert part[:3, :3].min() > 0.97  # bases inside [0, 0.5]² (with the knots at 0.2, 0.4)
    assert part[5:, :].max() < 0.03 and part[:, 5:].max() < 0.03  # bases beyond 0.6
    # without a penalty weight there are no rows; with one, rows only where data is missing
    assert regularization((ku, 3, kv, 3), uv) is None
    R = regularization((ku, 3, kv, 3), uv, support_smoothing=1.0)
    assert R is not None and np.abs(R.toarray()).max() < 1e-3 * np.sqrt(len(uv))
    Rq = regularization((ku, 3, kv, 3), quarter, support_smoothing=1.0)
    assert Rq is not None and np.abs(Rq.toarray()).max() > 10 * np.abs(R.toarray()).max()


def test_support_smoothing_holds_the_net_where_data_is_missing_without_bias() -> None:
    pts, uv = missing_quadrant()
    true = plate()
    kw = {"uv": uv, "n_control": 10, "optimize": False}
    held = fit_nurbs(PointCloud(pts, unit="mm"), **kw)
    plain = fit_nurbs(PointCloud(pts, unit="mm"), support_smoothing=0.0, **kw)
    stiff = fit_nurbs(PointCloud(pts, unit="mm"), support_smoothing=1.0, **kw)
    assert plain.smoothing == pytest.approx(1e-6) and held.smoothing == 0.0  # singular w/o it
    # over the data: as accurate as plain least squares (measured 0.0242 mm both; a weight of
    # 1 biases: 0.0378 mm)
    err = {
        name: float(
            np.sqrt(np.mean(np.sum((evaluate(f.surface, uv) - evaluate(true, uv)) ** 2, 1)))
        )
        for name, f in (("held", held), ("plain", plain), ("stiff", stiff))
    }
    assert err["held"] < 1.02 * err["plain"] and err["held"] < 0.6 * 0.05
    assert err["stiff"] > 1.2 * err["plain"]
    # where there is no data the net is held: the whole rectangle leaves the box by 4.8 mm,
    # against 16.6 mm for plain least squares
    whole = held.sample(40, 40, trim=False)
    assert held.excess(whole.vertices) < 0.4 * plain.excess(
        plain.sample(40, 40, trim=False).vertices
    )
    # the trimmed sample lies over the data only, inside the data's box
    mesh = held.sample(40, 40)
    suv = mesh.vertex_attributes["uv"]
    assert not np.any((suv[:, 0] > 0.55 + 1.5 / 39) & (suv[:, 1] > 0.55 + 1.5 / 39))
    assert mesh.n_faces > 0.65 * 2 * 39 * 39  # the data covers 70 % of the rectangle
    assert held.excess(mesh.vertices) < held.box_margin and held.ok


def test_trimmed_sample_keeps_to_the_data_and_the_support_grid_closes_gaps() -> None:
    rng = np.random.default_rng(4)
    uv = rng.uniform(0, 1, (5000, 2))
    disc = uv[np.hypot(uv[:, 0] - 0.5, uv[:, 1] - 0.5) < 0.4]  # a round patch
    grid = support_grid(disc, [[0, 1], [0, 1]])
    k = grid.shape[0]
    centres = (np.arange(k) + 0.5) / k
    cu, cv = np.meshgrid(centres, centres, indexing="ij")
    r = np.hypot(cu - 0.5, cv - 0.5)
    assert grid[r < 0.4 - 1.5 / k].all()  # no holes inside (Poisson gaps closed)
    assert not grid[r > 0.4 + 1.5 / k].any()
    pts = np.column_stack([60 * disc, 3 * np.sin(6 * disc[:, 0])])
    fit = fit_nurbs(PointCloud(pts, unit="mm"), uv=disc, n_control=6, optimize=False)
    mesh = fit.sample(50, 50)
    suv = mesh.vertex_attributes["uv"]
    assert np.hypot(suv[:, 0] - 0.5, suv[:, 1] - 0.5).max() < 0.4 + 2 / 49
    assert fit.near_data(mesh.vertices).all()
    assert fit.sample(50, 50, trim=False).n_faces == 2 * 49 * 49
    # the domain is the disc's parameter range [0.1, 0.9]²: the disc covers pi / 4 of it
    assert 0.72 < mesh.n_faces / (2 * 49 * 49) < 0.8


def test_a_net_the_data_cannot_support_fails_its_checks() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 50, (150, 2))
    pts = np.column_stack([xy, 5 * np.sin(xy[:, 0] / 15) + rng.normal(0, 0.5, 150)])
    over = fit_nurbs(PointCloud(pts, unit="mm"), n_control=12, optimize=False)
    assert not over.ok
    assert any(
        r.startswith("the data cannot support the 12 x 12 control net: 150 points")
        for r in over.reasons
    )
    assert over.metrics()["ok"] is False and over.metrics()["reasons"] == list(over.reasons)
    fine = fit_nurbs(PointCloud(pts, unit="mm"), n_control=5, optimize=False)
    assert fine.ok and fine.reasons == () and fine.box_excess < fine.box_margin


def test_a_refinement_that_ends_worse_or_leaves_the_box_is_a_failed_fit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    pts, uv = missing_quadrant(3000)

    def diverged(surface: NurbsSurface, points: np.ndarray, params: np.ndarray, **_: object):
        away = surface.control_points.copy()
        away[..., 2] += 40.0  # 40 mm above a 0-12 mm plate
        moved = NurbsSurface(away, surface.weights, surface.knots_u, surface.knots_v, 3, 3, "mm")
        return NurbsOptimization(moved, params, (1.0, 2.0), 3, False, "diverged")

    monkeypatch.setattr(nurbs_fit, "optimize_nurbs", diverged)
    fit = fit_nurbs(PointCloud(pts, unit="mm"), uv=uv, n_control=8)
    assert not fit.ok and fit.rms > 30
    text = " | ".join(fit.reasons)
    assert "the Levenberg-Marquardt refinement ended worse than it started: RMS" in text
    assert "the sampled surface leaves the data's bounding box by" in text
    assert "of the data's size" in text  # the RMS check


@pytest.mark.slow
def test_lm_stays_over_the_data_where_part_of_the_rectangle_is_empty() -> None:
    pts, _ = missing_quadrant(2500, sigma=0.05)
    fit = fit_nurbs(PointCloud(pts, unit="mm"), n_control=8, max_iterations=20)  # plane uv
    assert fit.parameterization == "plane" and fit.ok, fit.reasons
    # orthogonal distances keep the normal third of the noise: sqrt(1/3) of the linear RMS
    assert fit.rms < 0.6 * fit.rms_linear and fit.rms < 1.1 * 0.05
    whole = fit.sample(40, 40, trim=False)  # even untrimmed, within a few mm of the box
    assert fit.excess(whole.vertices) < 2 * fit.box_margin
    assert fit.surface.weights.min() >= 0.01 and fit.surface.weights.max() <= 100


def test_plane_parameters_fill_the_square_of_a_turned_rectangle() -> None:
    rng = np.random.default_rng(5)
    local = rng.uniform(0, 1, (4000, 2)) * [40.0, 25.0]  # a 40 x 25 patch
    c, s = np.cos(0.5), np.sin(0.5)
    frame = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    tilt = np.array(
        [[1.0, 0.0, 0.0], [0.0, np.cos(0.4), np.sin(0.4)], [0.0, -np.sin(0.4), np.cos(0.4)]]
    )
    pts = np.column_stack([local, np.zeros(len(local))]) @ frame.T @ tilt.T
    uv, axes = parameterize_plane(pts)
    corners = np.array([[0, 0], [0, 1], [1, 0], [1, 1]])
    nearest = np.min(np.linalg.norm(uv[:, None, :] - corners[None], axis=2), axis=0)
    assert nearest.max() < 0.03  # all four corners of the parameter square hold data
    extent = np.ptp((pts - pts.mean(axis=0)) @ axes[:2].T, axis=0)
    np.testing.assert_allclose(extent, [40.0, 25.0], rtol=0.01)


def test_memory_estimates_grow_with_the_options() -> None:
    from meshwright.surface.bspline import SAMPLE_BYTES, sample_memory

    assert sample_memory(100_000, 100_000) > 100_000**2 * SAMPLE_BYTES
    assert sample_memory(60, 60) < 50 * 2**20
    assert fit_memory(40_000, (8, 8)) < 2**30
    assert fit_memory(40_000, (1000, 1000)) > 100 * 2**30


@pytest.mark.slow
def test_bunny_range_grid_net_is_held_and_the_surface_trimmed(data_dir: Path) -> None:
    """bun000's range grid (40,245 points, 0.156 m): plain least squares spans metres."""
    from meshwright.io.range_grid import read_range_grid
    from meshwright.surface.grid_mesh import organised_grid_mesh

    mesh = organised_grid_mesh(read_range_grid(data_dir / "scans/stanford_bunny/bun000.ply"))
    points = mesh.to_pointcloud().replace(meta={})  # flat grid_index without a grid shape
    size = np.ptp(mesh.vertices, axis=0).max()
    plain = fit_nurbs(points, optimize=False, support_smoothing=0.0)
    held = fit_nurbs(points, optimize=False)
    assert plain.parameterization == held.parameterization == "plane"
    # untrimmed: 2.1 x 10 x 25 m plain (570 m with the PCA axes), 0.21 x 0.21 x 0.38 m held
    assert np.ptp(plain.sample(60, 60, trim=False).vertices, axis=0).max() > 20 * size
    assert np.ptp(held.sample(60, 60, trim=False).vertices, axis=0).max() < 3 * size
    # trimmed, both stay on the scan; held costs 8 % RMS (measured 3.75 -> 4.06 mm)
    for fit in (plain, held):
        assert fit.ok and fit.excess(fit.sample(60, 60).vertices) < fit.box_margin
    assert held.rms < 1.15 * plain.rms and held.rms < 0.0045
    # with its grid (row, col) as parameters: measured 3.34 mm
    grid = fit_nurbs(mesh, optimize=False)
    assert grid.parameterization == "grid_index" and grid.ok and grid.rms < 0.0036
