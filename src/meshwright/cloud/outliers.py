"""Outlier and noise removal on unorganised point clouds (seed 000, section 2).

- :func:`remove_isolated`: seed 000's "distance threshold: distance between adjacent points >
  threshold -> remove point". The adjacent point is the ``k``-th nearest neighbour (``k = 1``:
  the nearest one, the seed's rule), so a small clump of ``k`` outliers can also be caught.
- :func:`remove_statistical`: PCL/Open3D's statistical filter: the mean distance of each point
  to its ``k`` nearest neighbours; points above ``mean + std_ratio * std`` of that statistic
  are outliers. Scale-free: no threshold in length units to choose.
- :func:`remove_radius`: points with fewer than ``min_neighbors`` other points within
  ``radius`` are outliers.

All three use ``scipy.spatial.cKDTree`` (multi-threaded queries) and return
``(inlier cloud, inlier_mask (n,) bool)``; ``cloud.select(~mask)`` shows what was removed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from meshwright.core.checks import check_positive
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud


def _check_cloud(cloud: Any) -> PointCloud:
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    return cloud


def _check_count(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not float(value).is_integer() or int(value) < minimum:
        raise ValidationError(f"`{name}` must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _neighbour_distances(points: np.ndarray, k: int) -> np.ndarray:
    """(n, k) distances to the k nearest *other* points (the point itself excluded)."""
    if len(points) < k + 1:
        raise TooFewPointsError(
            f"need at least {k + 1} points for {k} neighbours each, got {len(points)}"
        )
    dist, _ = cKDTree(points).query(points, k=k + 1, workers=-1)
    return np.asarray(dist, dtype=np.float64).reshape(len(points), k + 1)[:, 1:]


def remove_isolated(
    cloud: PointCloud, max_distance: float, *, k: int = 1
) -> tuple[PointCloud, np.ndarray]:
    """Seed 000's neighbour-distance threshold: drop points far from their neighbours.

    A point is an inlier when its ``k``-th nearest other point is at most ``max_distance``
    away. Duplicated points count as each other's neighbours (distance 0).

    Args:
        cloud: input cloud, points (n, 3) float64, n > k.
        max_distance: threshold, > 0, in the cloud's unit (a few times the sampling spacing).
        k: which neighbour counts as "adjacent", >= 1 (1 = the nearest, as in the seed).

    Returns:
        (inlier cloud, inlier_mask (n,) bool).
    """
    cloud = _check_cloud(cloud)
    d = check_positive(max_distance, "max_distance")
    k = _check_count(k, "k", 1)
    if cloud.is_empty:
        mask = np.zeros(0, dtype=bool)
        return cloud.select(mask), mask
    mask = _neighbour_distances(cloud.points, k)[:, -1] <= d
    return cloud.select(mask), mask


def remove_statistical(
    cloud: PointCloud, *, k: int = 20, std_ratio: float = 2.0, robust: bool = False
) -> tuple[PointCloud, np.ndarray]:
    """Statistical outlier removal on the mean k-NN distance.

    For each point, ``m_i`` is its mean distance to its ``k`` nearest other points; points with
    ``m_i > mean(m) + std_ratio * std(m)`` are outliers (PCL's ``StatisticalOutlierRemoval``;
    Open3D's ``remove_statistical_outlier`` is the same but counts the point itself among its
    ``k`` neighbours). ``std`` is the sample standard deviation (ddof 1), as in both.

    The mean and std are themselves pulled up by the outliers (a few percent of scattered
    points can hide a fifth of them); ``robust=True`` uses ``median(m) + std_ratio * 1.4826 *
    MAD(m)`` instead, which is not (measured in tests/cloud/test_outliers.py, 5 % uniform
    outliers around a synthetic scene: recall 0.85 at ratio 2 -> 0.98 robust at ratio 4,
    precision 1.0 -> 0.98).

    Args:
        cloud: input cloud, points (n, 3) float64, n > k.
        k: neighbours per point, >= 1.
        std_ratio: threshold in standard deviations, > 0 (smaller removes more).
        robust: use the median and the MAD-based sigma instead of the mean and std.

    Returns:
        (inlier cloud, inlier_mask (n,) bool).
    """
    cloud = _check_cloud(cloud)
    k = _check_count(k, "k", 1)
    ratio = check_positive(std_ratio, "std_ratio")
    if cloud.is_empty:
        mask = np.zeros(0, dtype=bool)
        return cloud.select(mask), mask
    mean_d = _neighbour_distances(cloud.points, k).mean(axis=1)
    if robust:
        centre = float(np.median(mean_d))
        spread = 1.4826 * float(np.median(np.abs(mean_d - centre)))
    else:
        centre = float(mean_d.mean())
        spread = float(mean_d.std(ddof=1)) if len(mean_d) > 1 else 0.0
    mask = mean_d <= centre + ratio * spread
    return cloud.select(mask), mask


def remove_radius(
    cloud: PointCloud, radius: float, *, min_neighbors: int = 4
) -> tuple[PointCloud, np.ndarray]:
    """Radius outlier removal: keep points with at least ``min_neighbors`` others within ``radius``.

    Args:
        cloud: input cloud, points (n, 3) float64.
        radius: search radius, > 0, in the cloud's unit (inclusive).
        min_neighbors: required count of *other* points in the ball, >= 1.

    Returns:
        (inlier cloud, inlier_mask (n,) bool).
    """
    cloud = _check_cloud(cloud)
    r = check_positive(radius, "radius")
    need = _check_count(min_neighbors, "min_neighbors", 1)
    if cloud.is_empty:
        mask = np.zeros(0, dtype=bool)
        return cloud.select(mask), mask
    tree = cKDTree(cloud.points)
    counts = tree.query_ball_point(cloud.points, r, return_length=True, workers=-1)
    mask = np.asarray(counts) - 1 >= need
    return cloud.select(mask), mask
