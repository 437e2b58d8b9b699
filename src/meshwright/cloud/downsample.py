"""Down-sampling (decimation) of point clouds: voxel centroids, seed 001's grid mode, random, even.

- :func:`voxel_downsample`: one point per occupied voxel, the centroid of the points in it. The
  voxel grid is Open3D's (``floor((p - (min - voxel / 2)) / voxel)``), so the result matches
  ``open3d.geometry.PointCloud.voxel_down_sample`` (same voxels, same centroids to rounding);
  here it is vectorised with ``np.unique`` on linear voxel keys and ``np.bincount`` sums,
  and keeps every attribute, which Open3D cannot. When the voxel grid is small enough for a
  dense table (up to ~4 cells a point) a numba loop labels the points and sums the
  coordinates in one pass each (written by hand: 2x faster than the numpy passes, which
  lost to Open3D at coarse voxels); sums run in input order either way, so the results
  are identical.
- :func:`grid_downsample`: seed 001, 3.3.2 ("divide P into grids along the XY plane, keep the
  points whose Z matches the cell's average Z"): one point per XY cell, the one whose z is
  nearest the cell's mean z (the seed's equality test is read as "nearest", since exact
  equality almost never holds). ``axes="xyz"`` keeps, per 3D cell, the point nearest the cell
  centre instead. Kept points are original points, unchanged.
- :func:`random_downsample`: a seeded uniform subset without replacement.
- :func:`farthest_point_downsample`: even spacing by farthest point sampling (each new point is
  the one farthest from those already chosen), O(n m). Written by hand because Open3D's version
  returns a new cloud without the indices, so attributes could not follow the points.

Each function returns ``(cloud, index)``; see each docstring for what ``index`` holds.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numba
import numpy as np

from meshwright.core.checks import check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud


def _check_cloud(cloud: Any) -> PointCloud:
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    return cloud


def _column_bounds(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column min and max of (n, d) rows (20x faster than ``min(axis=0)`` on tall arrays)."""
    lo = np.array([values[:, j].min() for j in range(values.shape[1])])
    hi = np.array([values[:, j].max() for j in range(values.shape[1])])
    return lo, hi


def _cell_labels(cells: np.ndarray, dims: np.ndarray | None = None) -> tuple[int, np.ndarray]:
    """Group integer cell coordinates (n, d) >= 0: (number of groups g, label (n,) in [0, g)).

    Labels are ordered by the linear cell key (last axis slowest). When the grid has few cells
    compared with the points, a dense occupancy table replaces the sort of ``np.unique``.
    """
    if dims is None:
        lo, hi = _column_bounds(cells)
        cells = cells - lo
        dims = hi - lo + 1
    n_cells = float(np.prod(dims.astype(np.float64)))
    if n_cells >= 2.0**62:  # astronomically many cells: row-wise unique
        uniq, label = np.unique(cells, axis=0, return_inverse=True)
        return len(uniq), label.ravel().astype(np.int64)
    key = np.zeros(len(cells), dtype=np.int64)
    stride = 1
    for axis in range(cells.shape[1]):
        key += cells[:, axis] * stride
        stride *= int(dims[axis])
    if n_cells <= min(4.0 * len(cells) + 1024.0, 2.0**27):
        occupied = np.bincount(key, minlength=int(n_cells)) > 0
        remap = np.cumsum(occupied) - 1
        return int(remap[-1]) + 1, remap[key]
    uniq, label = np.unique(key, return_inverse=True)
    return len(uniq), label.ravel().astype(np.int64)


@numba.njit(cache=True)
def _dense_voxel_labels(
    p: np.ndarray, origin: np.ndarray, voxel: float, dims: np.ndarray
) -> tuple[int, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Voxel labels of points (n, 3) on a dense grid: (groups g, label (n,), counts (g,)).

    Cells are ``floor((p - origin) / voxel)``; labels are ordered by the linear cell key
    (x fastest), as :func:`_cell_labels` orders them.
    """
    n = p.shape[0]
    dx, dy = dims[0], dims[1]
    count = np.zeros(dims[0] * dims[1] * dims[2], dtype=np.int64)
    key = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = math.floor((p[i, 0] - origin[0]) / voxel)
        cy = math.floor((p[i, 1] - origin[1]) / voxel)
        cz = math.floor((p[i, 2] - origin[2]) / voxel)
        k = cx + dx * (cy + dy * cz)
        key[i] = k
        count[k] += 1
    remap = np.empty(count.shape[0], dtype=np.int64)
    sizes = np.empty(count.shape[0], dtype=np.int64)
    g = 0
    for c in range(count.shape[0]):
        remap[c] = g
        if count[c] > 0:
            sizes[g] = count[c]
            g += 1
    for i in range(n):
        key[i] = remap[key[i]]
    return g, key, sizes[:g].copy()


@numba.njit(cache=True)
def _group_sums(
    label: np.ndarray, groups: int, values: np.ndarray
) -> np.ndarray:  # pragma: no cover
    """Per-group sums of the rows of ``values`` (n, k), in input order: (groups, k) float64."""
    out = np.zeros((groups, values.shape[1]), dtype=np.float64)
    for i in range(label.shape[0]):
        for j in range(values.shape[1]):
            out[label[i], j] += values[i, j]
    return out


def _first_of_group(label: np.ndarray, groups: int) -> np.ndarray:
    """(g,) int64: the lowest index of each group."""
    first = np.full(groups, len(label), dtype=np.int64)
    np.minimum.at(first, label, np.arange(len(label), dtype=np.int64))
    return first


def _group_mean(values: np.ndarray, label: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Mean of ``values`` (n, ...) per label (g groups), via bincount per flattened column."""
    columns = np.ascontiguousarray(values.reshape(len(values), -1).T, dtype=np.float64)
    g = len(counts)
    sums = np.stack([np.bincount(label, weights=col, minlength=g) for col in columns], axis=1)
    return (sums / counts[:, None]).reshape((g, *values.shape[1:]))


def voxel_downsample(cloud: PointCloud, voxel: float) -> tuple[PointCloud, np.ndarray]:
    """One point per occupied voxel: the centroid of the points that fall in it.

    Colours are averaged (rounded to uint8); normals averaged and re-normalised (a zero mean
    normal stays zero; Open3D leaves the mean unnormalised); floating-point attributes
    (``covariance`` included) averaged; integer and boolean attributes (labels, ids) take the
    value of the first point (lowest input index) in the voxel. Output order: by voxel key
    (z slowest, x fastest).

    Args:
        cloud: input cloud, points (n, 3) float64 in ``cloud.unit``.
        voxel: voxel edge length, > 0, same unit.

    Returns:
        (down-sampled cloud (m, 3), ``point_to_voxel`` (n,) int64: the output point each input
        point was merged into).

    Example:
        >>> pc = PointCloud(np.array([[0.0, 0, 0], [0.1, 0, 0], [5.0, 0, 0]]))
        >>> out, where = voxel_downsample(pc, 1.0)
        >>> out.points[:, 0].tolist(), where.tolist()
        ([0.05, 5.0], [0, 0, 1])
    """
    cloud = _check_cloud(cloud)
    v = check_positive(voxel, "voxel")
    if cloud.is_empty:
        return cloud.select(np.zeros(0, dtype=np.int64)), np.zeros(0, dtype=np.int64)
    p = cloud.points
    bottom, top = _column_bounds(p)
    origin = bottom - v * 0.5
    extent = (top + v * 0.5 - origin).max()
    if extent / v > np.iinfo(np.int32).max:
        raise ValidationError(
            f"`voxel` {v:g} is too small for a cloud of extent {extent:g}: "
            "more than 2^31 voxels along one axis"
        )
    dims = np.floor((top - origin) / v).astype(np.int64) + 1
    if float(np.prod(dims.astype(np.float64))) <= min(4.0 * len(p) + 1024.0, 2.0**27):
        groups, label, sizes = _dense_voxel_labels(p, origin, v, dims)
        counts = sizes.astype(np.float64)

        def mean(values: np.ndarray) -> np.ndarray:
            return _group_sums(label, groups, values) / counts[:, None]
    else:
        cells = np.floor((p - origin) / v).astype(np.int64)
        groups, label = _cell_labels(cells, dims)
        counts = np.bincount(label, minlength=groups).astype(np.float64)

        def mean(values: np.ndarray) -> np.ndarray:
            return _group_mean(values, label, counts)

    points = mean(p)
    colors = None
    if cloud.colors is not None:
        colors = np.clip(np.round(mean(cloud.colors)), 0, 255).astype(np.uint8)
    normals = None
    if cloud.normals is not None:
        normals = mean(cloud.normals)
        length = np.linalg.norm(normals, axis=1)
        normals = np.divide(normals, length[:, None], out=normals, where=length[:, None] > 0)
    attrs: dict[str, np.ndarray] = {}
    first: np.ndarray | None = None
    for name, values in cloud.attributes.items():
        if np.issubdtype(values.dtype, np.floating):
            attrs[name] = _group_mean(values, label, counts)
        else:
            first = _first_of_group(label, groups) if first is None else first
            attrs[name] = values[first]
    meta = {k: val for k, val in cloud.meta.items() if k != "grid_shape"}
    out = PointCloud(points, colors, normals, attrs, cloud.unit, meta)
    return out, label.astype(np.int64)


def grid_downsample(
    cloud: PointCloud, spacing: float, *, axes: Literal["xy", "xyz"] = "xy"
) -> tuple[PointCloud, np.ndarray]:
    """Seed 001's grid down-sampling: keep one original point per grid cell.

    ``axes="xy"`` (the seed): cells are ``spacing`` x ``spacing`` columns of the XY plane; the
    kept point is the one whose z is nearest the mean z of its column. ``axes="xyz"``: cubic
    cells; the kept point is the one nearest the cell centre. Ties go to the lowest index.
    Cells are anchored at the origin (cell ``i`` spans ``[i s, (i + 1) s)``), so the same
    spacing tiles different clouds identically.

    Args:
        cloud: input cloud, points (n, 3) float64.
        spacing: cell size, > 0, in the cloud's unit.
        axes: ``"xy"`` or ``"xyz"``.

    Returns:
        (down-sampled cloud: a subset of the input with all its fields, kept indices (m,)
        int64, ascending).
    """
    cloud = _check_cloud(cloud)
    s = check_positive(spacing, "spacing")
    if axes not in ("xy", "xyz"):
        raise ValidationError(f"`axes` must be 'xy' or 'xyz', got {axes!r}")
    if cloud.is_empty:
        return cloud.select(np.zeros(0, dtype=np.int64)), np.zeros(0, dtype=np.int64)
    p = cloud.points
    dims = 2 if axes == "xy" else 3
    scaled = p[:, :dims] / s
    if np.abs(scaled).max() > 2.0**40:
        raise ValidationError(f"`spacing` {s:g} is too small for coordinates this large")
    cells = np.floor(scaled).astype(np.int64)
    groups, label = _cell_labels(cells)
    if axes == "xy":
        counts = np.bincount(label, minlength=groups).astype(np.float64)
        mean_z = np.bincount(label, weights=p[:, 2], minlength=groups) / counts
        score = np.abs(p[:, 2] - mean_z[label])
    else:
        offset = p - (cells + 0.5) * s
        score = np.einsum("ij,ij->i", offset, offset)
    order = np.lexsort((np.arange(len(p)), score, label))
    starts = np.flatnonzero(np.r_[True, label[order][1:] != label[order][:-1]])
    keep = np.sort(order[starts])
    return cloud.select(keep), keep


def random_downsample(
    cloud: PointCloud,
    n: int | None = None,
    *,
    fraction: float | None = None,
    seed: int = 0,
) -> tuple[PointCloud, np.ndarray]:
    """A uniform random subset without replacement (reproducible with ``seed``).

    Args:
        cloud: input cloud with N points.
        n: number of points to keep (0 <= n; n >= N keeps everything), or
        fraction: share to keep in (0, 1]; give exactly one of ``n`` and ``fraction``.
        seed: random seed (numpy ``default_rng``).

    Returns:
        (subset cloud, kept indices (m,) int64, ascending).
    """
    cloud = _check_cloud(cloud)
    if (n is None) == (fraction is None):
        raise ValidationError("give exactly one of `n` (a count) and `fraction` (0 < f <= 1)")
    total = len(cloud)
    if fraction is not None:
        f = check_positive(fraction, "fraction")
        if f > 1:
            raise ValidationError(f"`fraction` must be in (0, 1], got {fraction!r}")
        count = round(f * total)
    else:
        if n is None or isinstance(n, bool) or not float(n).is_integer() or n < 0:
            raise ValidationError(f"`n` must be a non-negative integer, got {n!r}")
        count = int(n)
    count = min(count, total)
    rng = np.random.default_rng(seed)
    keep = np.sort(rng.choice(total, size=count, replace=False)).astype(np.int64)
    return cloud.select(keep), keep


def farthest_point_downsample(
    cloud: PointCloud, n: int, *, start: int = 0
) -> tuple[PointCloud, np.ndarray]:
    """Evenly spread subset by farthest point sampling.

    Starting from point ``start``, repeatedly add the point farthest (Euclidean) from all
    points chosen so far; ties go to the lowest index. Cost O(N n) time, O(N) memory.

    Args:
        cloud: input cloud with N points.
        n: number of points to keep, 1 <= n (n >= N keeps everything).
        start: index of the first point, 0 <= start < N.

    Returns:
        (subset cloud, kept indices (m,) int64 in the order they were chosen).
    """
    cloud = _check_cloud(cloud)
    if isinstance(n, bool) or not float(n).is_integer() or n < 1:
        raise ValidationError(f"`n` must be a positive integer, got {n!r}")
    total = len(cloud)
    if total == 0:
        raise ValidationError("`cloud` is empty: nothing to sample")
    if not 0 <= int(start) < total:
        raise ValidationError(f"`start` must be in [0, {total}), got {start!r}")
    count = min(int(n), total)
    p = cloud.points
    chosen = np.empty(count, dtype=np.int64)
    chosen[0] = int(start)
    d2 = np.full(total, np.inf)
    for i in range(1, count):
        diff = p - p[chosen[i - 1]]
        np.minimum(d2, np.einsum("ij,ij->i", diff, diff), out=d2)
        chosen[i] = int(np.argmax(d2))
    return cloud.select(chosen), chosen
