"""Cross-sections: a sphere's section is the expected circle; ordering gives a polyline."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.cloud.fitting import fit_circle, fit_plane
from meshwright.cloud.sections import cross_section
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud


def test_sphere_section_is_a_circle_of_the_right_radius() -> None:
    rng = np.random.default_rng(0)
    d = rng.normal(size=(20000, 3))
    pts = np.array([0.2, 0.1, -0.3]) + 0.5 * d / np.linalg.norm(d, axis=1)[:, None]
    cloud = PointCloud(pts, colors=np.zeros((20000, 3), np.uint8))
    h = 0.3
    sec = cross_section(cloud, ((0.0, 0.0, -0.3 + h), (0.0, 0.0, 2.0)), 0.01)
    assert len(sec) > 50
    # every point kept is within half the thickness and none outside was dropped
    full = np.abs(pts[:, 2] - (-0.3 + h)) <= 0.005
    np.testing.assert_array_equal(np.sort(sec.indices), np.flatnonzero(full))
    np.testing.assert_allclose(sec.points[:, 2], -0.3 + h, atol=1e-12)
    np.testing.assert_allclose(sec.points, sec.origin + sec.uv @ sec.basis, atol=1e-12)
    np.testing.assert_allclose(np.abs(sec.distances), np.abs(pts[sec.indices, 2] - (-0.3 + h)))
    circle = fit_circle(sec.points)
    assert circle.radius == pytest.approx(np.sqrt(0.5**2 - h**2), abs=2e-3)
    np.testing.assert_allclose(circle.center[:2], [0.2, 0.1], atol=2e-3)


def test_angle_order_walks_round_a_closed_section() -> None:
    a = np.random.default_rng(1).permutation(np.linspace(0, 2 * np.pi, 200, endpoint=False))
    pts = np.c_[np.cos(a), np.sin(a), np.zeros(200)]
    sec = cross_section(pts, ((0, 0, 0), (0, 0, 1)), 0.1, order="angle")
    steps = np.linalg.norm(np.diff(sec.points, axis=0), axis=1)
    assert steps.max() < 2 * 2 * np.pi / 200


def test_chain_order_follows_an_open_profile() -> None:
    x = np.random.default_rng(2).permutation(np.linspace(-1, 1, 300))
    pts = np.c_[x, np.zeros(300), 0.2 * x**2]  # a parabola in the plane y = 0
    plane = fit_plane(pts)
    sec = cross_section(pts, ((0, 0, 0), (0, 1, 0)), 1e-3, order="chain")
    assert len(sec) == 300
    order_x = pts[sec.indices, 0]
    assert np.all(np.diff(order_x) > 0) or np.all(np.diff(order_x) < 0)
    assert abs(abs(plane.normal[1]) - 1) < 1e-9
    sec2 = cross_section(pts, plane, 1e-3)
    assert len(sec2) == 300


def test_empty_section_and_bad_arguments() -> None:
    pts = np.tile([0.0, 0.0, 10.0], (5, 1))
    sec = cross_section(pts, ((0, 0, 0), (0, 0, 1)), 0.1, order="chain")
    assert len(sec) == 0 and sec.uv.shape == (0, 2)
    with pytest.raises(ValidationError, match="thickness"):
        cross_section(pts, ((0, 0, 0), (0, 0, 1)), 0.0)
    with pytest.raises(ValidationError, match="non-zero"):
        cross_section(pts, ((0, 0, 0), (0, 0, 0)), 0.1)
    with pytest.raises(ValidationError, match="order"):
        cross_section(pts, ((0, 0, 0), (0, 0, 1)), 0.1, order="spiral")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="plane"):
        cross_section(pts, 5, 0.1)  # type: ignore[arg-type]
