"""Concatenation and fusion of close points (seed 003)."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.cloud.merge import merge, merge_close_points
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud


def _grid(offset: float = 0.0) -> PointCloud:
    g = np.stack(np.meshgrid(np.arange(5.0), np.arange(4.0), indexing="ij"), -1).reshape(-1, 2)
    pts = np.c_[g, np.zeros(len(g))] + offset
    colors = np.full((len(pts), 3), 100, np.uint8)
    return PointCloud(
        pts, colors, np.tile([0.0, 0.0, 1.0], (len(pts), 1)), {"w": np.ones(len(pts))}
    )


def test_merge_concatenates_with_attributes() -> None:
    a, b = _grid(), _grid(10.0)
    out = merge([a, b], source_attribute="source")
    assert len(out) == 40
    assert np.array_equal(out.points, np.r_[a.points, b.points])
    assert np.array_equal(out.attributes["source"], np.repeat([0, 1], 20))
    assert np.array_equal(out.attributes["w"], np.ones(40))
    with pytest.raises(ValidationError, match="at least one"):
        merge([])
    with pytest.raises(ValidationError, match="different units"):
        merge([a.replace(unit="m"), b.replace(unit="mm")])


def test_merge_close_points_averages_duplicates() -> None:
    a = _grid()
    b = a.replace(
        points=a.points + np.array([0.01, 0.0, 0.0]),
        colors=np.full((20, 3), 200, np.uint8),
        normals=np.tile([0.0, 0.6, 0.8], (20, 1)),
        attributes={"w": np.full(20, 3.0)},
    )
    both = merge([a, b], source_attribute="source")
    out, group = merge_close_points(both, 0.05)
    assert len(out) == 20
    assert np.array_equal(group, np.r_[np.arange(20), np.arange(20)])
    assert np.allclose(out.points, a.points + np.array([0.005, 0.0, 0.0]))
    assert np.all(out.colors == 150)
    expected = np.array([0.0, 0.6, 1.8]) / np.linalg.norm([0.0, 0.6, 1.8])
    assert out.normals is not None and np.allclose(out.normals, expected)
    assert np.allclose(out.attributes["w"], 2.0)
    assert np.all(out.attributes["source"] == 0)  # integer attribute: first member's value
    first, _ = merge_close_points(both, 0.05, keep="first")
    assert np.array_equal(first.points, a.points) and np.all(first.colors == 100)


def test_merge_close_points_leaves_separate_points_alone() -> None:
    a = _grid()
    out, group = merge_close_points(a, 0.5)
    assert len(out) == len(a) and np.array_equal(group, np.arange(20))
    assert np.array_equal(out.points, a.points)
    empty, g = merge_close_points(PointCloud(np.zeros((0, 3))), 1.0)
    assert len(empty) == 0 and g.shape == (0,)
    with pytest.raises(ValidationError, match="`distance`"):
        merge_close_points(a, -1.0)
    with pytest.raises(ValidationError, match="`keep`"):
        merge_close_points(a, 1.0, keep="median")


def test_merge_close_points_count_on_jittered_grid() -> None:
    rng = np.random.default_rng(0)
    g = np.stack(np.meshgrid(*[np.arange(10.0)] * 3, indexing="ij"), -1).reshape(-1, 3) * 0.1
    base = g + rng.uniform(-0.01, 0.01, g.shape)  # neighbours >= 0.08 apart
    pick = rng.choice(len(base), 400, replace=False)
    dup = base[pick] + rng.uniform(-0.002, 0.002, (400, 3))
    out, group = merge_close_points(PointCloud(np.r_[base, dup]), 0.01)
    assert len(out) == 1000
    assert np.array_equal(group[:1000], np.arange(1000))
    assert np.array_equal(group[1000:], pick)
    expected = base.copy()
    expected[pick] = (base[pick] + dup) / 2
    assert np.allclose(out.points, expected)
