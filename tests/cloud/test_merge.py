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


def _check_guarantees(points: np.ndarray, d: float) -> tuple[int, int]:
    """Assert what merge_close_points guarantees on ``points``; returns (in, out) counts."""
    from scipy.spatial import cKDTree

    cloud = PointCloud(points)
    mean, group = merge_close_points(cloud, d)
    first, group_first = merge_close_points(cloud, d, keep="first")
    assert np.array_equal(group, group_first)
    # every output point lies closer than d to each input point it absorbed
    assert np.all(np.linalg.norm(points - mean.points[group], axis=1) < d)
    # every member lies closer than d / 2 to its group's first point (the representative)
    assert np.all(np.linalg.norm(points - first.points[group], axis=1) < d / 2)
    # representatives (keep="first") are at least d / 2 apart: no two outputs closer
    if len(first) > 1:
        gap, _ = cKDTree(first.points).query(first.points, k=2)
        assert gap[:, 1].min() >= d / 2
    # each mean lies within d / 2 of its representative
    assert np.all(np.linalg.norm(mean.points - first.points, axis=1) < d / 2)
    return len(points), len(mean)


@pytest.mark.parametrize("seed", range(6))
def test_merge_close_points_guarantees_on_random_clouds(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 3000))
    points = rng.uniform(0, 1, (n, 3)) * rng.uniform(0.05, 3, 3)
    _check_guarantees(points, float(rng.uniform(0.005, 0.5)))


def test_merge_close_points_does_not_chain_along_a_dense_line() -> None:
    # 1,000 points 0.1 apart: single linkage at 1.0 joined them all into one point
    points = np.c_[np.arange(1000) * 0.1, np.zeros(1000), np.zeros(1000)]
    _, n_out = _check_guarantees(points, 1.0)
    result = merge_close_points(PointCloud(points), 1.0)
    assert n_out == 200 and result.fused == 800  # groups of 5: within 0.5 of their first
    assert np.bincount(result.group).max() == 5


def test_merge_close_points_memory_guard() -> None:
    from meshwright.core.errors import ResourceError
    from meshwright.core.resources import set_memory_budget

    set_memory_budget(1000)
    try:
        with pytest.raises(ResourceError, match="merge grid"):
            merge_close_points(_grid(), 0.1)
    finally:
        set_memory_budget(None)


@pytest.mark.slow
def test_merge_close_points_keeps_most_of_two_bunny_scans(data_dir) -> None:
    from meshwright.io import load

    folder = data_dir / "scans" / "stanford_bunny"
    both = merge([load(folder / "bun000.ply"), load(folder / "bun045.ply")], source_attribute="s")
    n_in, n_out = _check_guarantees(both.points, 0.001)
    # the chained single-linkage groups kept 1,275 of the 80,353 points
    assert n_in == 80_353 and n_out == 75_988, n_out
    result = merge_close_points(both, 0.001)
    assert result.fused == n_in - n_out
    # duplicates of the two scans were fused: groups holding points of both
    src = both.attributes["s"]
    lo = np.full(n_out, 2)
    hi = np.full(n_out, -1)
    np.minimum.at(lo, result.group, src)
    np.maximum.at(hi, result.group, src)
    assert np.count_nonzero(lo != hi) > 500
