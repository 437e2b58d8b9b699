"""Fixed-radius neighbourhood work on a uniform grid, in O(n) memory (numba kernels).

Used by :func:`meshwright.cloud.merge.merge_close_points` (greedy radius merge) and
:func:`meshwright.cloud.segmentation.explode` (connected components of the radius graph by
union-find). Neither builds the list of point pairs, which grows with the square of the
radius (a KD-tree ``query_pairs`` at ten point spacings on a million-point scan holds hundreds
of millions of pairs); both only hold the grid (a sorted copy of the cell coordinates) and a
label per point.

The grid: cell ``floor((p - min) / cell)`` per axis, points sorted lexicographically by cell
(x, then y, then z), one row per occupied cell, cells found by binary search. Written by hand:
scipy and Open3D offer fixed-radius queries only as pair lists or per-point neighbour lists.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from meshwright.core.errors import ValidationError

BYTES_PER_POINT = 120  # cell coordinates (twice), sort order, labels, parents: an upper bound


class Grid:
    """Points (n, 3) bucketed into cubic cells of edge ``cell``.

    Attributes:
        cell: cell edge length, the points' unit.
        keys: (m, 3) int64 occupied cells, sorted lexicographically.
        starts: (m + 1,) int64: the points of cell ``k`` are ``order[starts[k]:starts[k + 1]]``.
        order: (n,) int64 point indices sorted by cell (input order inside a cell).
        cell_of: (n,) int64 the row of ``keys`` holding each point.
    """

    def __init__(self, points: np.ndarray, cell: float, *, what: str = "distance") -> None:
        lo = points.min(axis=0)
        scaled = (points - lo) / cell
        if scaled.max() >= 2.0**52:
            raise ValidationError(
                f"`{what}` {cell:g} is below the resolution of coordinates spanning "
                f"{float(np.ptp(points, axis=0).max()):g}"
            )
        cells = np.floor(scaled).astype(np.int64)
        order = np.lexsort((cells[:, 2], cells[:, 1], cells[:, 0])).astype(np.int64)
        sorted_cells = cells[order]
        new = np.r_[True, np.any(sorted_cells[1:] != sorted_cells[:-1], axis=1)]
        first = np.flatnonzero(new)
        self.cell = float(cell)
        self.keys = np.ascontiguousarray(sorted_cells[first])
        self.starts = np.r_[first, len(points)].astype(np.int64)
        self.order = order
        row = np.cumsum(new) - 1
        self.cell_of = np.empty(len(points), np.int64)
        self.cell_of[order] = row


@numba.njit(cache=True)
def _find(keys: np.ndarray, x: int, y: int, z: int) -> int:  # pragma: no cover - compiled
    """Row of cell (x, y, z) in the lexicographically sorted ``keys`` (m, 3), or -1."""
    lo = 0
    hi = keys.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        a, b, c = keys[mid, 0], keys[mid, 1], keys[mid, 2]
        if a < x or (a == x and (b < y or (b == y and c < z))):
            lo = mid + 1
        else:
            hi = mid
    if lo < keys.shape[0] and keys[lo, 0] == x and keys[lo, 1] == y and keys[lo, 2] == z:
        return lo
    return -1


@numba.njit(cache=True)
def greedy_radius_labels(
    p: np.ndarray,
    keys: np.ndarray,
    starts: np.ndarray,
    order: np.ndarray,
    cell_of: np.ndarray,
    radius: float,
) -> tuple[int, np.ndarray]:  # pragma: no cover - compiled
    """Greedy radius clustering in input order (grid cell edge >= ``radius``).

    Each point still unlabelled when visited becomes a representative and takes every
    unlabelled point closer than ``radius`` to it. Returns (groups g, label (n,) in [0, g)),
    groups numbered in the order of their representatives (= their lowest index).
    """
    n = p.shape[0]
    label = np.full(n, -1, np.int64)
    r2 = radius * radius
    g = 0
    for i in range(n):
        if label[i] >= 0:
            continue
        label[i] = g
        k = cell_of[i]
        cx, cy, cz = keys[k, 0], keys[k, 1], keys[k, 2]
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    c = _find(keys, cx + dx, cy + dy, cz + dz)
                    if c < 0:
                        continue
                    for s in range(starts[c], starts[c + 1]):
                        j = order[s]
                        if label[j] >= 0:
                            continue
                        d2 = 0.0
                        for a in range(3):
                            e = p[j, a] - p[i, a]
                            d2 += e * e
                        if d2 < r2:
                            label[j] = g
        g += 1
    return g, label


@numba.njit(cache=True)
def _root(parent: np.ndarray, i: int) -> int:  # pragma: no cover - compiled
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True)
def radius_components(
    p: np.ndarray,
    keys: np.ndarray,
    starts: np.ndarray,
    order: np.ndarray,
    distance: float,
    cell: float,
    box_lo: np.ndarray,
    box_hi: np.ndarray,
) -> np.ndarray:  # pragma: no cover - compiled
    """Connected components of the graph joining points at most ``distance`` apart.

    The grid's cell diagonal (``cell`` times sqrt 3) must not exceed ``distance``: points of
    one cell are joined without a test. Union-find over
    cells: a pair of neighbouring cells already in one component, or whose point bounding
    boxes (``box_lo``, ``box_hi``, (m, 3)) lie more than ``distance`` apart, is skipped;
    otherwise their points are compared until one pair within ``distance`` is found.
    Returns the root point index of each point's component (n,).
    """
    n = p.shape[0]
    m = keys.shape[0]
    parent = np.arange(n)
    d2max = distance * distance
    reach = math.ceil(distance / cell)
    gap2 = (distance / cell) ** 2
    for c in range(m):  # every cell is one clique
        a = order[starts[c]]
        for s in range(starts[c] + 1, starts[c + 1]):
            parent[order[s]] = a
    for c in range(m):
        cx, cy, cz = keys[c, 0], keys[c, 1], keys[c, 2]
        for dx in range(-reach, reach + 1):
            for dy in range(-reach, reach + 1):
                for dz in range(-reach, reach + 1):
                    # nearest possible distance between the two cells, in cells
                    gx = max(abs(dx) - 1, 0)
                    gy = max(abs(dy) - 1, 0)
                    gz = max(abs(dz) - 1, 0)
                    if gx * gx + gy * gy + gz * gz > gap2:
                        continue
                    o = _find(keys, cx + dx, cy + dy, cz + dz)
                    if o <= c:  # each pair of cells once
                        continue
                    ra = _root(parent, order[starts[c]])
                    rb = _root(parent, order[starts[o]])
                    if ra == rb:
                        continue
                    gap = 0.0
                    for a in range(3):
                        e = max(box_lo[o, a] - box_hi[c, a], box_lo[c, a] - box_hi[o, a], 0.0)
                        gap += e * e
                    if gap > d2max:
                        continue
                    joined = False
                    for s in range(starts[c], starts[c + 1]):
                        i = order[s]
                        for u in range(starts[o], starts[o + 1]):
                            j = order[u]
                            d2 = 0.0
                            for a in range(3):
                                e = p[j, a] - p[i, a]
                                d2 += e * e
                            if d2 <= d2max:
                                joined = True
                                break
                        if joined:
                            break
                    if joined:
                        parent[ra] = rb
    out = np.empty(n, np.int64)
    for i in range(n):
        out[i] = _root(parent, i)
    return out


def components(points: np.ndarray, distance: float) -> np.ndarray:
    """Component root (n,) int64 of each point in the radius graph (:func:`radius_components`)."""
    cell = distance / math.sqrt(3.0) * (1.0 - 1e-9)
    grid = Grid(points, cell)
    ordered = points[grid.order]
    box_lo = np.minimum.reduceat(ordered, grid.starts[:-1], axis=0)
    box_hi = np.maximum.reduceat(ordered, grid.starts[:-1], axis=0)
    return radius_components(
        points, grid.keys, grid.starts, grid.order, distance, cell, box_lo, box_hi
    )


def greedy_groups(points: np.ndarray, radius: float) -> tuple[int, np.ndarray]:
    """(groups, label (n,)) of :func:`greedy_radius_labels` on ``points`` (n, 3)."""
    grid = Grid(points, radius)
    return greedy_radius_labels(points, grid.keys, grid.starts, grid.order, grid.cell_of, radius)
