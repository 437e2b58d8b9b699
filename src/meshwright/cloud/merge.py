"""Merging point clouds: concatenation, and fusion of points closer than a threshold (seed 003).

Seed 003 merges registered clouds "within a specified distance threshold, ensuring that
overlapping points ... are combined into a single point, thereby preserving the structural and
colour integrity". :func:`merge_close_points` does it with a greedy radius merge: points are
visited in input order; a point not yet taken becomes a representative and takes every free
point closer than half the distance to it. Each group thus fits in a ball of diameter
``distance`` about its representative, and is replaced by one point: the mean of positions,
colours and normals (``keep="mean"``) or the representative (``keep="first"``).

An earlier version grouped points by the connected components of the radius graph (single
linkage): wherever a scan is denser than the distance the groups chained across the whole
surface (two bunny scans at 1 mm kept 1,275 of 80,353 points). Groups are now bounded.

Hand-written (numba over a uniform grid, O(n) memory, see :mod:`meshwright.cloud._grid`):
neither Open3D nor trimesh fuses coloured points by distance with a group map.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from meshwright.cloud import _grid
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

    @property
    def fused(self) -> int:
        """How many input points were fused into another (input points - output points)."""
        return len(self.group) - len(self.cloud)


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

    Greedy radius merge in input order: a point not yet in a group starts one (its
    representative) and takes every point not yet in a group that lies closer than
    ``distance / 2`` to it. Guarantees:

    - every group lies inside the ball of radius ``distance / 2`` about its representative,
      so it is less than ``distance`` wide, and each output point (mean or representative)
      lies closer than ``distance`` to every input point it absorbed;
    - representatives are at least ``distance / 2`` apart (each was outside the balls of all
      earlier ones), so with ``keep="first"`` no two output points are closer than
      ``distance / 2``; with ``keep="mean"`` each output point lies within ``distance / 2``
      of its representative;
    - duplicates closer than ``distance / 2`` to the first of them always fuse; a group
      never chains along a surface, however dense.

    Points of one scan closer than ``distance`` may fuse too: for fusing only duplicates of
    overlapping scans pick ``distance`` below a scan's own point spacing.

    Args:
        cloud: points (n, 3) float64 in ``cloud.unit``, optional colours, normals, attributes.
        distance: largest group width, ``cloud.unit`` (> 0).
        keep: ``"mean"``: each output point is the mean of its group's positions; colours are
            the rounded mean (uint8), normals the renormalised mean, float attributes the mean,
            other attributes the first member's value. ``"first"``: the group's lowest-index
            point (its representative) is kept unchanged.

    Returns:
        MergeResult(cloud, group): the merged cloud (groups ordered by their first member),
        the (n,) int64 map from input points to output points; ``.fused`` counts the points
        fused away.

    Raises:
        ValidationError: bad ``distance`` or ``keep``, or a distance below the resolution of
            the coordinates.
        ResourceError: the cloud is too large for the memory budget.
    """
    from meshwright.core.resources import check_memory

    d = check_positive(distance, "distance")
    if keep not in ("mean", "first"):
        raise ValidationError(f"`keep` must be 'mean' or 'first', got {keep!r}")
    n = len(cloud)
    if n == 0:
        return MergeResult(cloud, np.zeros(0, np.int64))
    check_memory(
        _grid.BYTES_PER_POINT * n,
        option=f"merging {n:,} points",
        what="the merge grid",
        advice="merge the clouds in parts",
    )
    m, group = _grid.greedy_groups(np.ascontiguousarray(cloud.points), d / 2.0)
    group = group.astype(np.int64)
    reps = np.full(m, n, np.int64)
    np.minimum.at(reps, group, np.arange(n))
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
