"""Merging point clouds: concatenation, and fusion of points closer than a threshold (seed 003).

Seed 003 merges registered clouds "within a specified distance threshold, ensuring that
overlapping points ... are combined into a single point, thereby preserving the structural and
colour integrity". :func:`merge_close_points` groups points by the connected components of the
radius graph (scipy cKDTree pairs + csgraph) and replaces each group by one point: the mean of
positions, colours and normals (``keep="mean"``) or the group's first point (``keep="first"``).
Hand-written: neither Open3D nor trimesh fuses coloured points by distance with a group map.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from meshwright.core.checks import check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud


class MergeResult(NamedTuple):
    """Outcome of :func:`merge_close_points`.

    Attributes:
        cloud: the merged cloud, one point per group (m points).
        group: (n,) int64, for every input point the index of the output point it went into.
    """

    cloud: PointCloud
    group: np.ndarray


def merge(clouds: list[PointCloud], *, source_attribute: str | None = None) -> PointCloud:
    """Concatenate clouds into one (colours, normals, attributes kept where all clouds have them).

    Args:
        clouds: one or more clouds in the same unit.
        source_attribute: if given, add this attribute, (n,) int64, holding the index of the
            cloud each point came from.

    Returns:
        a new PointCloud with ``sum(len(c))`` points, in input order.

    Raises:
        ValidationError: no clouds, or clouds in different units.
    """
    clouds = list(clouds)
    if not clouds:
        raise ValidationError("`clouds` must hold at least one point cloud")
    if source_attribute is not None:
        clouds = [
            c.with_attribute(source_attribute, np.full(len(c), i, np.int64))
            for i, c in enumerate(clouds)
        ]
    return PointCloud.concatenate(clouds)


def _group_mean(values: np.ndarray, group: np.ndarray, m: int, counts: np.ndarray) -> np.ndarray:
    flat = values.reshape(len(values), -1).astype(np.float64)
    out = np.stack(
        [np.bincount(group, weights=flat[:, j], minlength=m) for j in range(flat.shape[1])], 1
    )
    return (out / counts[:, None]).reshape((m, *values.shape[1:]))


def merge_close_points(cloud: PointCloud, distance: float, *, keep: str = "mean") -> MergeResult:
    """Fuse points closer than ``distance`` into one point each (seed 003's merge after ICP).

    Groups are the connected components of the graph joining points at most ``distance`` apart,
    so a group can chain over more than ``distance`` where the cloud is denser than the
    threshold: pick ``distance`` below the point spacing of one scan, so that only points
    duplicated between overlapping scans merge.

    Args:
        cloud: points (n, 3) float64 in ``cloud.unit``, optional colours, normals, attributes.
        distance: merge threshold, ``cloud.unit`` (> 0).
        keep: ``"mean"``: each output point is the mean of its group's positions; colours are
            the rounded mean (uint8), normals the renormalised mean, float attributes the mean,
            other attributes the first member's value. ``"first"``: the group's lowest-index
            point is kept unchanged.

    Returns:
        MergeResult(cloud, group): the merged cloud (groups ordered by their first member) and
        the (n,) int64 map from input points to output points.

    Raises:
        ValidationError: bad ``distance`` or ``keep``.
    """
    d = check_positive(distance, "distance")
    if keep not in ("mean", "first"):
        raise ValidationError(f"`keep` must be 'mean' or 'first', got {keep!r}")
    n = len(cloud)
    if n == 0:
        return MergeResult(cloud, np.zeros(0, np.int64))
    pairs = cKDTree(cloud.points).query_pairs(d, output_type="ndarray")
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = csgraph.connected_components(graph, directed=False)
    # renumber groups by their first (lowest-index) member
    first = np.full(labels.max() + 1, n, np.int64)
    np.minimum.at(first, labels, np.arange(n))
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    group = rank[labels].astype(np.int64)
    reps = first[order]
    m = len(reps)
    kept = cloud.select(reps)
    if keep == "first" or m == n:
        return MergeResult(kept, group)
    counts = np.bincount(group, minlength=m).astype(np.float64)
    points = _group_mean(cloud.points, group, m, counts)
    colors = None
    if cloud.colors is not None:
        colors = np.clip(np.round(_group_mean(cloud.colors, group, m, counts)), 0, 255)
        colors = colors.astype(np.uint8)
    normals = None
    if cloud.normals is not None:
        normals = _group_mean(cloud.normals, group, m, counts)
        norm = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = np.where(norm > 0, normals / np.where(norm > 0, norm, 1.0), cloud.normals[reps])
    attrs = {
        k: _group_mean(v, group, m, counts) if np.issubdtype(v.dtype, np.floating) else kept_v
        for (k, v), kept_v in zip(cloud.attributes.items(), kept.attributes.values(), strict=True)
    }
    return MergeResult(
        kept.replace(points=points, colors=colors, normals=normals, attributes=attrs), group
    )
