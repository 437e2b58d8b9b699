"""Sphere accuracy test: the seed's intersecting-normals radius (eq. 16-18) and the
least-squares sphere fit, on synthetic scanner caps with known radius and on a real scan.

Synthetic scan (``_cap_scan``, mm): seed 004's 36.10 mm ball seen by a camera at the origin,
stripe points every 0.25 mm up to 70 deg from the view axis (14,458 points), depth noise along
the camera ray ``sigma_z = z² sigma_px / (f b)`` with f = 1400 px, b = 100 mm, 0.15 px
(0.06 mm at 250 mm, 0.25 mm at 500 mm). Measured radius errors:

columns: least squares | normals as the seed (centroid rays, raw points, ~450 nodes) |
normals with circumcentre rays, fitted heights, 3 mm grid

| distance | least squares | normals (seed) | normals (better variant) |
| 250 mm | 0.0001 mm | 1.05 mm (Sd 9.7) | 0.02 mm (Sd 0.55) |
| 375 mm | 0.003 mm  | 6.0 mm (Sd 9.2)  | 0.03 mm (Sd 1.3) |
| 500 mm | 0.014 mm  | 10.5 mm (Sd 6.2) | 0.15 mm (Sd 2.4) |

Over all 11 distances of the seed's Table 1 (250 to 500 mm, 25 mm steps, one scan each):
least squares 0.000 to 0.016 mm, the seed's estimate 1.05 to 10.7 mm (Sd 6 to 12 mm, ~448
nodes); after Savitzky-Golay smoothing of the scan lines the seed's estimate is 0.19 mm off at
250 mm, 0.40 mm at 375 mm, 4.4 mm at 500 mm (after the causal LMS: 1.95, 3.26, 6.41 mm).
Without noise the seed's centroid rays give 17.50 mm (0.55 mm low: the sheared triangles near
the rim) and circumcentre rays the exact radius. The least-squares fit meets the <= 0.1 mm goal
at every distance; the seed's estimate does not.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.evaluate import (
    SphereEstimate,
    evaluate_sphere,
    sphere_accuracy_table,
    sphere_from_normals,
    sphere_least_squares,
)

RADIUS = 18.05
DIAMETER = 36.10


def _cap_scan(
    distance: float,
    *,
    radius: float = RADIUS,
    sigma_px: float = 0.15,
    step: float = 0.25,
    seed: int = 0,
) -> np.ndarray:
    """Points (mm) of the cap a scanner at the origin looking along +z sees of a sphere centred
    at (0, 0, distance): up to 70 deg incidence, depth noise along the camera ray."""
    rng = np.random.default_rng(seed)
    g = np.arange(-radius, radius + step / 2, step)
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    keep = x**2 + y**2 < (radius * np.sin(np.radians(70.0))) ** 2
    x, y = x[keep], y[keep]
    z = distance - np.sqrt(radius**2 - x**2 - y**2)
    p = np.column_stack([x, y, z])
    sigma_z = z**2 * sigma_px / (1400.0 * 100.0)
    ray = p / np.linalg.norm(p, axis=1, keepdims=True)
    return p + ray * (rng.normal(0.0, 1.0, len(z)) * sigma_z / ray[:, 2])[:, None]


def test_noiseless_cap_circumcentre_exact_centroid_biased() -> None:
    pts = _cap_scan(300.0, sigma_px=0.0)
    exact = sphere_from_normals(pts, diameter=DIAMETER, origin="circumcentre")
    assert exact.error is not None and exact.error < 1e-6
    np.testing.assert_allclose(exact.center, [0.0, 0.0, 300.0], atol=1e-6)
    seed = sphere_from_normals(pts, diameter=DIAMETER)
    assert isinstance(seed, SphereEstimate) and seed.method == "normals"
    # measured 17.50 mm: centroid rays of sheared rim triangles miss the centre
    assert 0.3 < RADIUS - seed.radius < 0.8
    assert 400 < seed.n_nodes < 500  # default grid: about 450 nodes like the seed's table
    assert len(seed.node_radii) == seed.n_nodes
    assert seed.sd == pytest.approx(float(np.std(seed.node_radii, ddof=1)))  # eq. 18


@pytest.mark.parametrize("distance", [250.0, 375.0, 500.0])
def test_noisy_cap_both_estimates(distance: float) -> None:
    pts = _cap_scan(distance, seed=int(distance))
    est = evaluate_sphere(pts, diameter=DIAMETER)
    ls = est["least_squares"]
    assert ls.error is not None and ls.error < 0.05  # measured <= 0.014 mm
    np.testing.assert_allclose(ls.center, [0.0, 0.0, distance], atol=0.05)
    better = sphere_from_normals(
        pts, diameter=DIAMETER, spacing=3.0, depth="fit", origin="circumcentre"
    )
    assert better.error is not None and better.error < 0.3  # measured 0.02-0.15 mm
    seed = est["normals"]
    assert seed.error is not None and seed.error > ls.error
    assert seed.sd > 1.0  # the seed's estimate is dominated by normal noise


def test_least_squares_rms_is_the_noise() -> None:
    pts = _cap_scan(250.0, seed=1)
    ls = sphere_least_squares(pts, diameter=DIAMETER)
    # depth noise 0.06 mm along rays nearly normal to the cap front
    assert 0.03 < ls.rms < 0.07
    assert ls.n_points == len(pts)


def test_accuracy_table_rows() -> None:
    scans = [(d, _cap_scan(d, seed=i)) for i, d in enumerate((500.0, 250.0))]
    rows = sphere_accuracy_table(scans, diameter=DIAMETER, spacing=3.0)
    assert [(r.distance, r.method) for r in rows] == [
        (250.0, "normals"),
        (250.0, "least_squares"),
        (500.0, "normals"),
        (500.0, "least_squares"),
    ]
    for r in rows:
        assert r.error == pytest.approx(abs(RADIUS - r.radius))
    ls = [r for r in rows if r.method == "least_squares"]
    assert max(r.error for r in ls if r.error is not None) < 0.05
    assert ls[0].n_nodes == len(scans[1][1])


def test_bad_input() -> None:
    with pytest.raises(TooFewPointsError, match="at least 5 points, got 4"):
        sphere_least_squares(np.random.default_rng(0).normal(size=(4, 3)))
    line = np.column_stack([np.arange(20.0), 2 * np.arange(20.0), np.zeros(20)])
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        sphere_from_normals(line)
    flat = np.random.default_rng(1).uniform(size=(50, 3)) * [1, 1, 0]
    with pytest.raises(DegenerateGeometryError, match="coplanar"):
        evaluate_sphere(flat)
    pts = _cap_scan(300.0)
    pts[5, 1] = np.nan
    with pytest.raises(ValidationError, match="1 of the 14458 points have NaN"):
        evaluate_sphere(pts)
    with pytest.raises(ValidationError, match="must be \\(n, 3\\)"):
        sphere_least_squares(np.zeros((10, 2)))
    with pytest.raises(ValidationError, match="`methods` must name some of"):
        evaluate_sphere(_cap_scan(300.0), methods=("ransac",))
    with pytest.raises(ValidationError, match="`diameter` must be a finite number > 0"):
        sphere_least_squares(_cap_scan(300.0), diameter=-1.0)
    with pytest.raises(ValidationError, match="at least one"):
        sphere_accuracy_table([], diameter=DIAMETER)


def test_grid_too_coarse_is_an_error() -> None:
    with pytest.raises(TooFewPointsError, match="six patches around it: choose a spacing"):
        sphere_from_normals(_cap_scan(300.0), spacing=40.0)


@pytest.mark.slow
def test_real_gym_ball(data_dir: Path) -> None:
    from meshwright.io import load

    cloud = load(data_dir / "scans" / "known_geometry" / "Gym_Ball_iPad_1.xyz")
    assert len(cloud.points) > 35000
    est = evaluate_sphere(cloud, ransac_threshold=0.01, radius_range=(0.1, 1.0))
    ls = est["least_squares"]
    # data README: RANSAC r ~ 0.349 m, RMS ~ 5.5 mm; measured 0.3442 m, 5.50 mm, 5504 inliers
    assert ls.radius == pytest.approx(0.349, abs=0.008)
    assert 0.004 < ls.rms < 0.007
    assert 4000 < ls.n_points < 8000
    # The seed's estimate fails at this noise (5.5 mm on patches ~3 cm apart): measured
    # 0.069 m from 258 nodes, a fifth of the radius.
    seed = est["normals"]
    assert seed.radius < 0.5 * ls.radius
