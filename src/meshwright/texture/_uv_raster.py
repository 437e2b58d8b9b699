"""Rasterisation of triangles in UV space at texel centres (numba kernels for :mod:`.atlas`).

Coordinates are texel units with texel ``(i, j)`` (row ``i`` from the top, column ``j``) centred
at ``(x, y) = (j, i)``: ``x = u * w - 0.5``, ``y = (1 - v) * h - 0.5``.

Fill rule: a texel centre belongs to a triangle when it is strictly inside it; a centre exactly
on an edge or a vertex is resolved by a symbolic perturbation of the centre to
``(x + eps, y + eps^2)``, so that triangles sharing an edge (same corner coordinates) never both
claim it and never both miss it. Each edge function is evaluated from the edge's endpoints in a
canonical (lexicographic) order, so both triangles of a shared edge compute the very same value
with opposite signs: the partition is exact in floating point.

Hand-written because no library rasterises into a list of (face, texel, barycentric) fragments:
OpenCV's ``fillPoly`` paints with its own (non-centre) rule and no barycentrics, and the z-buffer
of :mod:`meshwright.geometry.raster` keeps one fragment per pixel.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, inline="always")
def _edge(
    ax: float, ay: float, bx: float, by: float, sign: float
) -> tuple[float, float, float, float, float]:
    """Canonical edge a-b: ``(lx, ly, dx, dy, s)`` with E(p) = s * (dx (py-ly) - dy (px-lx)).

    ``s`` is +1 or -1 so that E > 0 inside the triangle (``sign`` = the triangle's orientation).
    """
    if ax < bx or (ax == bx and ay < by):
        return ax, ay, bx - ax, by - ay, sign
    return bx, by, ax - bx, ay - by, -sign


@numba.njit(cache=True, nogil=True, inline="always")
def _inside(e: float, dx: float, dy: float, s: float) -> bool:
    """Whether the (perturbed) centre is on the inner side of an edge, given E = ``e``."""
    if e > 0.0:
        return True
    if e < 0.0:
        return False
    # on the edge line: move the centre by (eps, eps^2); dE/dx = -s dy, dE/dy = s dx
    if dy != 0.0:
        return -s * dy > 0.0
    return s * dx > 0.0


@numba.njit(cache=True, nogil=True)
def _triangle(
    x: np.ndarray, y: np.ndarray, t: int, width: int, height: int, scratch: np.ndarray
) -> tuple[np.ndarray, int, int, int, int]:
    """Edge set-up of triangle ``t`` in ``scratch[t]``: (3, 5) rows ``(lx, ly, dx, dy, s)`` per
    edge k (the edge opposite corner k) and the clipped bounding box ``r0, r1, c0, c1`` (empty
    when r1 < r0). ``scratch`` (m, 3, 5) is allocated once per call of a kernel."""
    edges = scratch[t]
    x0, x1, x2 = x[t, 0], x[t, 1], x[t, 2]
    y0, y1, y2 = y[t, 0], y[t, 1], y[t, 2]
    area2 = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    if not (area2 != 0.0 and np.isfinite(area2)):
        return edges, 0, -1, 0, -1
    sign = 1.0 if area2 > 0.0 else -1.0
    for k in range(3):
        a = (k + 1) % 3
        b = (k + 2) % 3
        lx, ly, dx, dy, s = _edge(x[t, a], y[t, a], x[t, b], y[t, b], sign)
        edges[k, 0] = lx
        edges[k, 1] = ly
        edges[k, 2] = dx
        edges[k, 3] = dy
        edges[k, 4] = s
    c0 = max(int(np.ceil(min(x0, x1, x2))), 0)
    c1 = min(int(np.floor(max(x0, x1, x2))), width - 1)
    r0 = max(int(np.ceil(min(y0, y1, y2))), 0)
    r1 = min(int(np.floor(max(y0, y1, y2))), height - 1)
    return edges, r0, r1, c0, c1


@numba.njit(cache=True, nogil=True, inline="always")
def _edge_value(edges: np.ndarray, k: int, px: float, py: float) -> float:
    return edges[k, 4] * (edges[k, 2] * (py - edges[k, 1]) - edges[k, 3] * (px - edges[k, 0]))


@numba.njit(cache=True, nogil=True)
def _covers(edges: np.ndarray, px: float, py: float) -> bool:
    for k in range(3):
        if not _inside(_edge_value(edges, k, px, py), edges[k, 2], edges[k, 3], edges[k, 4]):
            return False
    return True


@numba.njit(cache=True, nogil=True, parallel=True)
def count_texels(x: np.ndarray, y: np.ndarray, width: int, height: int) -> np.ndarray:
    """(m,) int64 number of texel centres each triangle (corners ``x, y`` (m, 3)) claims."""
    m = x.shape[0]
    counts = np.zeros(m, dtype=np.int64)
    scratch = np.empty((m, 3, 5))
    for t in numba.prange(m):
        edges, r0, r1, c0, c1 = _triangle(x, y, t, width, height, scratch)
        n = 0
        for row in range(r0, r1 + 1):
            for col in range(c0, c1 + 1):
                if _covers(edges, float(col), float(row)):
                    n += 1
        counts[t] = n
    return counts


@numba.njit(cache=True, nogil=True)
def claim_image(x: np.ndarray, y: np.ndarray, width: int, height: int) -> np.ndarray:
    """(height, width) int32 number of triangles claiming each texel centre."""
    claims = np.zeros((height, width), dtype=np.int32)
    scratch = np.empty((x.shape[0], 3, 5))
    for t in range(x.shape[0]):
        edges, r0, r1, c0, c1 = _triangle(x, y, t, width, height, scratch)
        for row in range(r0, r1 + 1):
            for col in range(c0, c1 + 1):
                if _covers(edges, float(col), float(row)):
                    claims[row, col] += 1
    return claims


@numba.njit(cache=True, nogil=True, parallel=True)
def fill_texels(
    x: np.ndarray,
    y: np.ndarray,
    width: int,
    height: int,
    offsets: np.ndarray,
    corners: np.ndarray,
    normals: np.ndarray,
    face_normals: np.ndarray,
    face: np.ndarray,
    ij: np.ndarray,
    bary: np.ndarray,
    points: np.ndarray,
    out_normals: np.ndarray,
) -> None:
    """Write every claimed texel of triangle ``t`` at rows ``offsets[t]:offsets[t + 1]``.

    ``corners`` / ``normals`` (m, 3, 3): corner positions / corner unit normals; the texel's
    point is the barycentric mix of the corners and its normal the normalised mix of the corner
    normals (the face normal where that mix vanishes).
    """
    m = x.shape[0]
    scratch = np.empty((m, 3, 5))
    for t in numba.prange(m):
        start = offsets[t]
        if offsets[t + 1] == start:
            continue
        edges, r0, r1, c0, c1 = _triangle(x, y, t, width, height, scratch)
        p = start
        for row in range(r0, r1 + 1):
            py = float(row)
            for col in range(c0, c1 + 1):
                px = float(col)
                e0 = _edge_value(edges, 0, px, py)
                if not _inside(e0, edges[0, 2], edges[0, 3], edges[0, 4]):
                    continue
                e1 = _edge_value(edges, 1, px, py)
                if not _inside(e1, edges[1, 2], edges[1, 3], edges[1, 4]):
                    continue
                e2 = _edge_value(edges, 2, px, py)
                if not _inside(e2, edges[2, 2], edges[2, 3], edges[2, 4]):
                    continue
                total = e0 + e1 + e2
                w0 = e0 / total
                w1 = e1 / total
                w2 = 1.0 - w0 - w1
                face[p] = t
                ij[p, 0] = row
                ij[p, 1] = col
                bary[p, 0] = w0
                bary[p, 1] = w1
                bary[p, 2] = w2
                for d in range(3):
                    points[p, d] = (
                        w0 * corners[t, 0, d] + w1 * corners[t, 1, d] + w2 * corners[t, 2, d]
                    )
                nx = w0 * normals[t, 0, 0] + w1 * normals[t, 1, 0] + w2 * normals[t, 2, 0]
                ny = w0 * normals[t, 0, 1] + w1 * normals[t, 1, 1] + w2 * normals[t, 2, 1]
                nz = w0 * normals[t, 0, 2] + w1 * normals[t, 1, 2] + w2 * normals[t, 2, 2]
                length = np.sqrt(nx * nx + ny * ny + nz * nz)
                if length > 1e-12:
                    out_normals[p, 0] = nx / length
                    out_normals[p, 1] = ny / length
                    out_normals[p, 2] = nz / length
                else:
                    out_normals[p, 0] = face_normals[t, 0]
                    out_normals[p, 1] = face_normals[t, 1]
                    out_normals[p, 2] = face_normals[t, 2]
                p += 1


@numba.njit(cache=True, nogil=True)
def _root(parent: np.ndarray, i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True, nogil=True)
def glue_charts(
    faces: np.ndarray, uvs: np.ndarray, order: np.ndarray, key: np.ndarray
) -> np.ndarray:
    """(m,) int64 chart labels 0..k-1: faces joined across edges with the same UVs at both ends.

    ``order``: half-edge indices (3 f + k: corner k to corner k + 1 of face f) sorted by
    ``key`` (the undirected vertex pair, sorted alike).
    """
    m = faces.shape[0]
    parent = np.arange(m)
    for s in range(len(order) - 1):
        if key[s] != key[s + 1]:
            continue
        h0, h1 = order[s], order[s + 1]
        f0, c0 = h0 // 3, h0 % 3
        f1, c1 = h1 // 3, h1 % 3
        n0, n1 = (c0 + 1) % 3, (c1 + 1) % 3
        # match the ends by vertex: same direction or opposite
        if faces[f0, c0] == faces[f1, c1]:
            a1, b1 = c1, n1
        else:
            a1, b1 = n1, c1
        if (
            uvs[f0, c0, 0] == uvs[f1, a1, 0]
            and uvs[f0, c0, 1] == uvs[f1, a1, 1]
            and uvs[f0, n0, 0] == uvs[f1, b1, 0]
            and uvs[f0, n0, 1] == uvs[f1, b1, 1]
        ):
            r0, r1 = _root(parent, f0), _root(parent, f1)
            if r0 != r1:
                parent[max(r0, r1)] = min(r0, r1)
    labels = np.empty(m, dtype=np.int64)
    count = 0
    for f in range(m):
        r = _root(parent, f)
        if r == f:
            labels[f] = count
            count += 1
        else:
            labels[f] = labels[r]
    return labels
