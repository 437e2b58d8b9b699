"""Polygon lists and triangle strips to triangles, vectorised (shared by the PLY and OBJ readers).

Polygons arrive as one flat array of corner values plus a length per polygon (the layout of PLY
list properties and OBJ ``f`` lines). Hand-written: the readers need the triangle *corners*
(positions in the flat array) so that per-corner data (UVs, normals) follows the triangulation,
which neither trimesh nor Open3D expose.
"""

from __future__ import annotations

import numpy as np


def fan_triangulate(lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons stored back to back in one flat corner array.

    Polygon ``i`` with corners ``c0 .. c(k-1)`` becomes the triangles ``(c0, cj, cj+1)`` for
    ``j = 1 .. k-2``; polygons with fewer than three corners give no triangle.

    Args:
        lengths: (p,) int, the number of corners of each polygon.

    Returns:
        corners: (t, 3) int64 positions into the flat corner array, one row per triangle.
        polygon: (t,) int64 index of the polygon each triangle came from.

    Example:
        >>> corners, polygon = fan_triangulate(np.array([3, 4]))
        >>> corners.tolist(), polygon.tolist()
        ([[0, 1, 2], [3, 4, 5], [3, 5, 6]], [0, 1, 1])
    """
    lengths = np.asarray(lengths, dtype=np.int64)
    starts = np.cumsum(lengths) - lengths
    n_tri = np.maximum(lengths - 2, 0)
    polygon = np.repeat(np.arange(lengths.size, dtype=np.int64), n_tri)
    first_tri = np.cumsum(n_tri) - n_tri
    k = np.arange(int(n_tri.sum()), dtype=np.int64) - np.repeat(first_tri, n_tri)
    s = starts[polygon]
    corners = np.stack([s, s + k + 1, s + k + 2], axis=1)
    return corners, polygon


def strips_to_triangles(values: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Decode triangle strips (PLY ``tristrips``) into triangles with consistent orientation.

    Each strip is a run of vertex indices; ``-1`` restarts the strip. Triangle ``k`` of a run
    ``v0 v1 v2 ...`` is ``(vk, vk+1, vk+2)`` for even ``k`` and ``(vk+1, vk, vk+2)`` for odd
    ``k``; degenerate triangles (a repeated index, used to stitch strips) are dropped.

    Args:
        values: (s,) int, all strips' indices back to back.
        lengths: (r,) int, the length of each strip (they sum to ``s``).

    Returns:
        (t, 3) int64 vertex indices.

    Example:
        >>> strips_to_triangles(np.array([0, 1, 2, 3, -1, 4, 5, 6]), np.array([8])).tolist()
        [[0, 1, 2], [2, 1, 3], [4, 5, 6]]
    """
    seq = np.asarray(values, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    if seq.size < 3:
        return np.zeros((0, 3), dtype=np.int64)
    idx = np.arange(seq.size, dtype=np.int64)
    run_start = np.zeros(seq.size, dtype=bool)
    run_start[(np.cumsum(lengths) - lengths)[lengths > 0]] = True
    run_start[1:] |= seq[:-1] == -1
    start_of = np.maximum.accumulate(np.where(run_start, idx, 0))
    j = idx[:-2]
    a, b, c = seq[:-2], seq[1:-1], seq[2:]
    valid = (a >= 0) & (b >= 0) & (c >= 0) & (start_of[j + 2] == start_of[j])
    odd = ((j - start_of[j]) % 2) == 1
    tri = np.stack([np.where(odd, b, a), np.where(odd, a, b), c], axis=1)[valid]
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    return np.ascontiguousarray(tri[keep])
