"""Distance clusters (explode) by union-find on a grid: same partition as single linkage on
the radius graph, O(n) memory where the pair list would not fit, and a memory guard."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from meshwright.cloud.segmentation import explode
from meshwright.core.errors import ResourceError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.resources import set_memory_budget


def _single_linkage(points: np.ndarray, d: float) -> np.ndarray:
    n = len(points)
    pairs = cKDTree(points).query_pairs(d, output_type="ndarray")
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return csgraph.connected_components(graph, directed=False)[1]


def _same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    joint = len(np.unique(np.c_[a, b], axis=0))
    return joint == len(np.unique(a)) == len(np.unique(b))


@pytest.mark.parametrize("seed", range(8))
def test_explode_matches_single_linkage_of_the_radius_graph(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 2500))
    points = rng.uniform(0, 1, (n, 3)) * rng.uniform(0.1, 5, 3)
    d = float(rng.uniform(0.01, 0.4))
    assert _same_partition(explode(PointCloud(points), d), _single_linkage(points, d))


def test_explode_joins_points_exactly_at_the_distance() -> None:
    points = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [3.5, 0, 0]])
    assert explode(PointCloud(points), 1.0).tolist() == [0, 0, 0, 1]


def test_explode_dense_cloud_at_a_large_distance() -> None:
    # 200,000 points with d = half the cube: the pair list of the radius graph would hold
    # about 5e9 pairs (80 GB); the grid holds a few arrays of n
    rng = np.random.default_rng(0)
    points = rng.uniform(0, 1, (200_000, 3))
    points[:1000] += 10.0  # a second, separate blob
    labels = explode(PointCloud(points), 0.5)
    assert np.bincount(labels).tolist() == [199_000, 1000]


def test_explode_memory_guard_and_resolution() -> None:
    cloud = PointCloud(np.random.default_rng(1).uniform(0, 1, (500, 3)))
    set_memory_budget(1000)
    try:
        with pytest.raises(ResourceError, match="distance-cluster grid"):
            explode(cloud, 0.1)
    finally:
        set_memory_budget(None)
    with pytest.raises(ValidationError, match="below the resolution"):
        explode(cloud, 1e-300)
