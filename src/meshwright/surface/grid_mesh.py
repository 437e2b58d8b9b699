"""O(n) triangulation of organised grids of points: range grids, organised clouds, depth images.

Neighbouring grid cells become triangles: each 2 x 2 block of four valid cells gives two
triangles split along the shorter diagonal, a block with three valid cells gives the one
triangle they span (so scan borders are not eaten away), and a triangle with an edge longer
than ``max_edge`` is dropped (a jump between a foreground and a background surface, seed 003's
long-edge threshold). Winding: with row 0 at the top and column 0 at the left (an image seen
from the sensor), the normals point towards the sensor, as in
:mod:`meshwright.surface.depth_grid` (which works on posed depth frames; this module works on
any (h, w, 3) grid of points).

Written by hand (plain numpy, no Python loop over cells): no well-kept library triangulates an
organised grid with holes; Open3D and trimesh only mesh unorganised clouds or full height maps.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meshwright.core.checks import check_positive
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud

__all__ = ["cloud_to_grid", "organised_grid_mesh"]


def organised_grid_mesh(
    points: np.ndarray,
    *,
    max_edge: float | None = None,
    colors: np.ndarray | None = None,
    unit: str | None = None,
) -> Mesh:
    """Triangulate an organised grid of points in O(n).

    Args:
        points: (h, w, 3) float, the grid's 3D points in any length unit; NaN (in any
            coordinate) marks a cell without a sample. Row 0 is the top of the view.
        max_edge: drop triangles with an edge longer than this, in the unit of ``points``;
            None keeps every triangle.
        colors: (h, w, 3) uint8 RGB per cell, or None.
        unit: length unit recorded on the mesh.

    Returns:
        Mesh of the used cells only, in grid (row-major) order: vertices (n, 3) float64,
        faces (m, 3) int64, vertex colours if given, vertex attribute ``grid_index`` (n,) int64
        = ``row * w + col``. ``meta`` holds ``grid_shape`` (h, w), ``n_valid_cells``,
        ``n_candidate_triangles`` and ``removed_long_edge`` (triangles dropped by
        ``max_edge``).

    Raises:
        ValidationError: ``points`` not (h, w, 3), infinite values, bad ``colors`` shape,
            ``max_edge`` not > 0.
        TooFewPointsError: no triangle is left (no 2 x 2 block with three valid cells, or all
            removed by ``max_edge``).

    Example:
        >>> v, u = np.mgrid[0:2, 0:3].astype(float)
        >>> organised_grid_mesh(np.dstack([u, -v, np.zeros_like(u)])).n_faces
        4
    """
    grid = _check_grid(points)
    h, w = grid.shape[:2]
    limit = None if max_edge is None else check_positive(max_edge, "max_edge")
    if colors is not None:
        colors = np.asarray(colors)
        if colors.shape != (h, w, 3):
            raise ValidationError(f"`colors` must have shape ({h}, {w}, 3), got {colors.shape}")
    valid = np.isfinite(grid).all(axis=2)
    flat = np.where(valid[..., None], grid, 0.0).reshape(-1, 3)
    faces = _block_triangles(flat, valid)
    n_candidates = len(faces)
    removed = 0
    if limit is not None and len(faces):
        keep = _longest_edge(flat, faces) <= limit
        removed = int(n_candidates - keep.sum())
        faces = faces[keep]
    if len(faces) == 0:
        reason = "all were longer than `max_edge`" if removed else "no 2 x 2 block of cells has"
        raise TooFewPointsError(
            f"the grid gives no triangle: {reason}"
            + ("" if removed else " three valid points (is it organised, or mostly NaN?)")
        )
    used = np.zeros(h * w, dtype=bool)
    used[faces.ravel()] = True
    new_index = np.cumsum(used) - 1
    grid_index = np.flatnonzero(used)
    meta: dict[str, Any] = {
        "grid_shape": (h, w),
        "n_valid_cells": int(valid.sum()),
        "n_candidate_triangles": int(n_candidates),
        "removed_long_edge": removed,
    }
    return Mesh(
        flat[grid_index],
        new_index[faces],
        vertex_colors=None if colors is None else colors.reshape(-1, 3)[grid_index],
        vertex_attributes={"grid_index": grid_index.astype(np.int64)},
        unit=unit,
        meta=meta,
    )


def cloud_to_grid(cloud: PointCloud) -> tuple[np.ndarray, np.ndarray | None]:
    """Scatter an organised cloud back onto its grid.

    Args:
        cloud: a cloud with ``meta["grid_shape"]`` (h, w) and ``attributes["pixel_index"]``
            (n,) int (row * w + col), as :func:`meshwright.io.pcd.read_pcd` gives for an
            organised PCD.

    Returns:
        points (h, w, 3) float64 with NaN in empty cells, and colours (h, w, 3) uint8 (zero in
        empty cells) or None.

    Raises:
        ValidationError: the cloud is not organised, or a ``pixel_index`` lies outside the
            grid or repeats.
    """
    shape = cloud.meta.get("grid_shape")
    index = cloud.attributes.get("pixel_index")
    if shape is None or index is None:
        raise ValidationError(
            "the cloud is not organised: it needs meta['grid_shape'] and "
            "attributes['pixel_index'] (an organised PCD, or a range-grid PLY)"
        )
    try:
        h, w = (int(s) for s in shape)
    except (TypeError, ValueError):
        raise ValidationError(f"meta['grid_shape'] must be (h, w), got {shape!r}") from None
    idx = np.asarray(index).astype(np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= h * w):
        raise ValidationError(f"`pixel_index` must lie in [0, {h * w}) for grid {h} x {w}")
    if len(np.unique(idx)) != len(idx):
        raise ValidationError("`pixel_index` repeats a cell: the cloud is not one organised grid")
    grid = np.full((h * w, 3), np.nan)
    grid[idx] = cloud.points
    if cloud.colors is None:
        return grid.reshape(h, w, 3), None
    colors = np.zeros((h * w, 3), dtype=np.uint8)
    colors[idx] = cloud.colors
    return grid.reshape(h, w, 3), colors.reshape(h, w, 3)


def _check_grid(points: np.ndarray) -> np.ndarray:
    try:
        grid = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"`points` is not a numeric array: {exc}") from None
    if grid.ndim != 3 or grid.shape[2] != 3:
        raise ValidationError(f"`points` must have shape (h, w, 3), got {grid.shape}")
    if min(grid.shape[:2]) < 2:
        raise TooFewPointsError(f"`points` must be at least 2 x 2 cells, got {grid.shape[:2]}")
    if np.isinf(grid).any():
        raise ValidationError("`points` contains infinite values; mark missing cells with NaN")
    return grid


def _block_triangles(flat: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(m, 3) int64 flat-cell triangles of every 2 x 2 block with at least three valid cells."""
    h, w = valid.shape
    idx = np.arange(h * w, dtype=np.int64).reshape(h, w)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()  # top-left, top-right
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()  # bottom-left, bottom-right
    ok = valid.ravel()
    va, vb, vc, vd = ok[a], ok[b], ok[c], ok[d]
    count = va.astype(np.int8) + vb + vc + vd
    full = count == 4
    fa, fb, fc, fd = a[full], b[full], c[full], d[full]
    bc = _sq_dist(flat, fb, fc)
    ad = _sq_dist(flat, fa, fd)
    split_bc = bc <= ad
    s, t = split_bc, ~split_bc
    pieces = [
        np.column_stack([fa[s], fc[s], fb[s]]),  # diagonal b-c
        np.column_stack([fb[s], fc[s], fd[s]]),
        np.column_stack([fa[t], fc[t], fd[t]]),  # diagonal a-d
        np.column_stack([fa[t], fd[t], fb[t]]),
    ]
    three = count == 3
    for missing, tri in (
        (~va, (b, c, d)),
        (~vb, (a, c, d)),
        (~vc, (a, d, b)),
        (~vd, (a, c, b)),
    ):
        sel = three & missing
        pieces.append(np.column_stack([v[sel] for v in tri]))
    return np.concatenate(pieces).astype(np.int64, copy=False)


def _sq_dist(flat: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    diff = flat[i] - flat[j]
    return np.einsum("ij,ij->i", diff, diff)


def _longest_edge(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) float64 longest edge of each face."""
    p0, p1, p2 = (vertices[faces[:, k]] for k in range(3))
    sq = np.maximum(
        np.maximum(
            np.einsum("ij,ij->i", p1 - p0, p1 - p0), np.einsum("ij,ij->i", p2 - p1, p2 - p1)
        ),
        np.einsum("ij,ij->i", p0 - p2, p0 - p2),
    )
    return np.sqrt(sq)
