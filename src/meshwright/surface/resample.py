"""Regular resampling mesh with noise reduction (seed 000, section 3, "regular resampling").

A regular square grid of spacing ``s`` is laid over a projection plane (the xy plane, a given
normal, or the cloud's least-squares plane). Each grid node gets its height above the plane
from the cloud points within ``radius`` of it (in the plane): a least-squares quadric
``w = c0 + c1 du + c2 dv + c3 du² + c4 du dv + c5 dv²`` in node-centred coordinates, so the
height is ``c0`` (a plane when too few points support the quadric). Nodes without enough
support are left out, and so are the triangles that would touch them. Each grid cell gives two
triangles.

Noise reduction follows the seed: "eliminating the points with deviation errors larger than a
threshold; deviation error: distance original point to resulting 3D mesh". With
``deviation=D`` the mesh is built, every point's deviation from it is measured (along the
projection normal, i.e. the 2.5D height difference, exact to first order in the slope), points
with ``|deviation| > D`` are rejected, and the mesh is rebuilt from the rest, until no more
points are rejected or ``max_iterations`` is reached.

Library use: scipy's ``cKDTree`` finds the neighbours, numpy's batched ``eigh`` solves the
per-node normal equations. Hand-written (no library fits a regular grid of local quadrics with
rejection): the batched normal equations, the grid triangulation, and the point location in
the regular grid (a cell index and a half-cell test, a few lines of numpy).

:class:`ProjectionFrame` and :func:`projection_frame` are shared by :mod:`.adaptive` and
:mod:`.nodal`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from meshwright.core.checks import check_array, check_positive
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.linalg import rows_times
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud

# PCA variance ratio below which the points' footprint in the plane counts as a line.
_COLLINEAR_RATIO = 1e-12
# A node's fit may extrapolate only so far: the neighbours' centroid must lie within this
# fraction of ``radius`` of the node (a node on a straight data border has 4 / (3 pi) = 0.42,
# a corner node 0.60): quadrics up to edge nodes, planes up to corner nodes, else no node.
_QUADRIC_OFFSET = 0.45
_PLANE_OFFSET = 0.65
# Smallest / largest eigenvalue of a node's scaled normal matrix below which the fit is singular.
_SINGULAR_RATIO = 1e-9


@dataclass(frozen=True, eq=False)
class ProjectionFrame:
    """An orthonormal frame whose third axis is the projection direction.

    Attributes:
        origin: (3,) float64, a point on the projection plane, cloud unit.
        axes: (3, 3) float64 rows ``u, v, n``: two in-plane directions and the plane normal
            (right-handed).
    """

    origin: np.ndarray
    axes: np.ndarray

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) world points -> (n, 3) local ``(u, v, w)``; ``w`` is the height above."""
        return rows_times(np.asarray(points, dtype=np.float64) - self.origin, self.axes.T)

    def to_world(self, local: np.ndarray) -> np.ndarray:
        """(n, 3) local ``(u, v, w)`` -> (n, 3) world points."""
        return rows_times(np.asarray(local, dtype=np.float64), self.axes) + self.origin


@dataclass(frozen=True)
class ResampleStats:
    """What :func:`resample_mesh` did.

    Attributes:
        n_points: points in the input cloud.
        n_rejected: points rejected as noise (``|deviation| > deviation``).
        n_grid_nodes: nodes of the full grid; n_nodes: nodes with support (mesh vertices).
        n_faces: triangles of the mesh.
        iterations: mesh builds (1 without ``deviation``).
        deviation_rms: RMS deviation of the kept points from the mesh, cloud unit.
        deviation_max: largest absolute deviation of the kept points, cloud unit.
        spacing: grid spacing, cloud unit. unit: the cloud's unit (or None).
    """

    n_points: int
    n_rejected: int
    n_grid_nodes: int
    n_nodes: int
    n_faces: int
    iterations: int
    deviation_rms: float
    deviation_max: float
    spacing: float
    unit: str | None

    def as_metrics(self) -> dict[str, Any]:
        """Plain dict for ``metrics.json`` (lengths as quantities in the cloud unit)."""
        from meshwright.report.metrics import quantity

        unit = self.unit or ""
        return {
            "n_points": self.n_points,
            "n_rejected": self.n_rejected,
            "n_grid_nodes": self.n_grid_nodes,
            "n_nodes": self.n_nodes,
            "n_faces": self.n_faces,
            "iterations": self.iterations,
            "deviation_rms": quantity(self.deviation_rms, unit),
            "deviation_max": quantity(self.deviation_max, unit),
            "spacing": quantity(self.spacing, unit),
        }


def cloud_points(cloud: PointCloud | Mesh | Any, *, min_points: int = 3) -> np.ndarray:
    """(n, 3) float64 points of a ``PointCloud``, a ``Mesh`` (its vertices) or an array.

    Raises:
        TooFewPointsError: fewer than ``min_points`` points. ValidationError: NaN/inf, shape.
    """
    if isinstance(cloud, PointCloud):
        pts = cloud.points
    elif isinstance(cloud, Mesh):
        pts = cloud.vertices
    else:
        pts = check_array(cloud, "cloud", shape=(None, 3), dtype=np.float64)
    if len(pts) < min_points:
        raise TooFewPointsError(
            f"meshing needs at least {min_points} points, got {len(pts)}; pass a larger cloud"
        )
    return np.asarray(pts)


def cloud_unit(cloud: Any) -> str | None:
    """The ``unit`` of a PointCloud or Mesh, None for arrays."""
    return getattr(cloud, "unit", None)


def projection_frame(points: np.ndarray, plane: str | Any = "fit") -> ProjectionFrame:
    """Frame of the projection plane, checked for a usable 2D footprint.

    Args:
        points: (n, 3) float64, cloud unit.
        plane: ``"xy"`` (project along z), ``"fit"`` (total least-squares plane of the points;
            its normal is turned to have a positive z) or a (3,) normal vector.

    Returns:
        :class:`ProjectionFrame` with origin at the points' centroid.

    Raises:
        DegenerateGeometryError: identical points, or points whose projection is a line.
        ValidationError: an unknown ``plane``.
    """
    centroid = points.mean(axis=0)
    q = points - centroid
    if isinstance(plane, str):
        if plane == "xy":
            n = np.array([0.0, 0.0, 1.0])
        elif plane == "fit":
            cov = np.einsum("ni,nj->ij", q, q, optimize=False) / len(points)
            _, vecs = np.linalg.eigh(cov)
            n = vecs[:, 0]
            if n[2] < 0 or (n[2] == 0 and n.sum() < 0):
                n = -n
        else:
            raise ValidationError(f"`plane` must be 'xy', 'fit' or a normal vector, got {plane!r}")
    else:
        n = check_array(plane, "plane", shape=(3,), dtype=np.float64).copy()
        length = float(np.linalg.norm(n))
        if length == 0:
            raise ValidationError("`plane` normal must not be the zero vector")
        n = n / length
    helper = np.eye(3)[0] if abs(n[0]) < 0.9 else np.eye(3)[1]
    if np.allclose(n, [0.0, 0.0, 1.0]):
        u = np.array([1.0, 0.0, 0.0])
    else:
        u = helper - n * (helper @ n)
        u /= np.linalg.norm(u)
    axes = np.stack([u, np.cross(n, u), n])
    uv = rows_times(q, axes[:2].T)
    cov2 = np.einsum("ni,nj->ij", uv, uv, optimize=False) / len(points)
    w2 = np.linalg.eigvalsh(cov2)
    scale = float(np.abs(q).max()) if len(q) else 0.0
    if scale <= 1e-12 * max(1.0, float(np.abs(points).max())):
        raise DegenerateGeometryError(
            f"all {len(points)} points are identical: there is no surface to mesh"
        )
    if w2[0] <= _COLLINEAR_RATIO * w2[1] or w2[1] <= 0:
        raise DegenerateGeometryError(
            f"the {len(points)} points project onto a line in the projection plane "
            "(collinear points, or a plane seen edge-on): a 2.5D mesh is undefined; "
            "pass points that span an area, or another `plane`"
        )
    return ProjectionFrame(centroid, axes)


def grid_faces(present: np.ndarray) -> np.ndarray:
    """Triangles of a regular grid: two per cell, kept where all three corners are present.

    Args:
        present: (rows, cols) bool, node (i, j) has a height. Node index is ``i * cols + j``.

    Returns:
        (m, 3) int64 node indices, counter-clockwise seen from +w when rows run along +v and
        columns along +u.
    """
    rows, cols = present.shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])])
    flat = present.ravel()
    return tris[flat[tris].all(axis=1)].astype(np.int64)


def local_heights(
    uv: np.ndarray,
    w: np.ndarray,
    nodes: np.ndarray,
    *,
    radius: float,
    min_points: int = 6,
) -> tuple[np.ndarray, np.ndarray]:
    """Height of the surface at each node from a local least-squares quadric (or plane).

    Args:
        uv: (n, 2) float64 point coordinates in the plane; w: (n,) float64 heights; cloud unit.
        nodes: (k, 2) float64 node coordinates in the plane.
        radius: neighbourhood radius in the plane, cloud unit.
        min_points: fewest neighbours a node needs (>= 3); a quadric needs 10, fewer fit a plane.
            A node whose neighbours lie mostly on one side (their centroid farther than
            0.45 ``radius``: beyond a border) fits a plane, and beyond 0.65 ``radius`` (outside
            a corner) gets no height: no extrapolation past the data.

    Returns:
        heights (k,) float64 (NaN where a node lacks support or its neighbours are collinear)
        and support (k,) int64 neighbour counts.
    """
    k = len(nodes)
    heights = np.full(k, np.nan)
    lists = cKDTree(uv).query_ball_point(nodes, r=radius)
    counts = np.fromiter((len(x) for x in lists), dtype=np.int64, count=k)
    node_of = np.repeat(np.arange(k), counts)
    if len(node_of) == 0:
        return heights, counts
    point_of = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists if len(x)])
    d = (uv[point_of] - nodes[node_of]) / radius
    du, dv = d[:, 0], d[:, 1]
    design = np.column_stack([np.ones_like(du), du, dv, du * du, du * dv, dv * dv])
    wi = w[point_of]
    safe = np.maximum(counts, 1)
    offset = np.hypot(
        np.bincount(node_of, du, minlength=k) / safe, np.bincount(node_of, dv, minlength=k) / safe
    )
    quadric_ok = (counts >= max(10, min_points)) & (offset < _QUADRIC_OFFSET)
    plane_ok = (counts >= max(3, min_points)) & (offset < _PLANE_OFFSET)
    for n_par, ok in ((6, quadric_ok), (3, plane_ok)):
        todo = ok & np.isnan(heights)
        if not todo.any():
            continue
        sel = todo[node_of]
        A = design[sel, :n_par]
        nid = node_of[sel]
        normal = np.empty((k, n_par, n_par))
        rhs = np.empty((k, n_par))
        for a in range(n_par):
            rhs[:, a] = np.bincount(nid, A[:, a] * wi[sel], minlength=k)
            for b in range(a, n_par):
                normal[:, a, b] = normal[:, b, a] = np.bincount(nid, A[:, a] * A[:, b], minlength=k)
        nodes_todo = np.flatnonzero(todo)
        vals, vecs = np.linalg.eigh(normal[nodes_todo])
        good = vals[:, 0] > _SINGULAR_RATIO * vals[:, -1]
        inv_vals = np.where(good[:, None], 1.0 / np.where(vals > 0, vals, 1.0), 0.0)
        proj = np.einsum("kij,ki->kj", vecs, rhs[nodes_todo]) * inv_vals
        coef0 = np.einsum("kj,kj->k", vecs[:, 0, :], proj)
        heights[nodes_todo[good]] = coef0[good]
    return heights, counts


def local_means(
    uv: np.ndarray, values: np.ndarray, nodes: np.ndarray, *, radius: float
) -> np.ndarray:
    """Mean of per-point ``values`` (n, c) over the points within ``radius`` of each node.

    Args:
        uv: (n, 2) float64 points in the plane; values: (n, c) numeric; nodes: (k, 2) float64;
        radius: cloud unit.

    Returns:
        (k, c) float64 means (NaN where a node has no neighbour).
    """
    lists = cKDTree(uv).query_ball_point(nodes, r=radius)
    counts = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(nodes))
    out = np.full((len(nodes), values.shape[1]), np.nan)
    if counts.sum() == 0:
        return out
    node_of = np.repeat(np.arange(len(nodes)), counts)
    point_of = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists if len(x)])
    vals = np.asarray(values, dtype=np.float64)[point_of]
    has = counts > 0
    for c in range(values.shape[1]):
        out[has, c] = np.bincount(node_of, vals[:, c], minlength=len(nodes))[has] / counts[has]
    return out


def mean_colors(uv: np.ndarray, colors: np.ndarray, nodes: np.ndarray, radius: float) -> np.ndarray:
    """(k, 3) uint8 mean colour of the points within ``radius`` of each node (black if none)."""
    means = local_means(uv, colors, nodes, radius=radius)
    return np.clip(np.round(np.nan_to_num(means, nan=0.0)), 0, 255).astype(np.uint8)


def _grid_deviation(
    uvw: np.ndarray, origin: np.ndarray, spacing: float, heights: np.ndarray
) -> np.ndarray:
    """(n,) float64 height of each point above the grid mesh (NaN off the mesh).

    ``heights`` is the (rows, cols) grid of node heights (NaN = no node), ``origin`` the
    (u, v) of node (0, 0); triangles as in :func:`grid_faces`.
    """
    rows, cols = heights.shape
    g = (uvw[:, :2] - origin) / spacing
    j = np.clip(np.floor(g[:, 0]).astype(np.int64), 0, cols - 2)
    i = np.clip(np.floor(g[:, 1]).astype(np.int64), 0, rows - 2)
    fu, fv = g[:, 0] - j, g[:, 1] - i
    h00, h01 = heights[i, j], heights[i, j + 1]
    h10, h11 = heights[i + 1, j], heights[i + 1, j + 1]
    lower = fu >= fv  # triangle (a, b, d): below the diagonal from (0, 0) to (1, 1)
    z = np.where(lower, h00 + fu * (h01 - h00) + fv * (h11 - h01), h00 + fv * (h10 - h00))
    z = np.where(lower, z, z + fu * (h11 - h10))
    return uvw[:, 2] - z


@dataclass(frozen=True, eq=False)
class LocalGrid:
    """A resampled grid mesh in projection-frame coordinates (see :func:`resample_local`).

    Attributes:
        vertices: (k, 3) float64 local ``(u, v, w)`` of the supported nodes, cloud unit.
        faces: (m, 3) int64 indices into ``vertices``.
        support: (k,) int64 neighbour count of each node's fit.
        keep: (n,) bool, the points not rejected as noise.
        deviations: (n,) float64 height of every point above the mesh (NaN off the mesh).
        n_grid_nodes: nodes of the full grid. iterations: mesh builds.
    """

    vertices: np.ndarray
    faces: np.ndarray
    support: np.ndarray
    keep: np.ndarray
    deviations: np.ndarray
    n_grid_nodes: int
    iterations: int


def resample_local(
    uvw: np.ndarray,
    *,
    spacing: float,
    radius: float,
    min_points: int = 6,
    deviation: float | None = None,
    max_iterations: int = 5,
) -> LocalGrid:
    """The grid resampling of :func:`resample_mesh` on points already in a projection frame.

    Args:
        uvw: (n, 3) float64 local coordinates (:meth:`ProjectionFrame.to_local`), cloud unit.
        spacing, radius, min_points, deviation, max_iterations: as in :func:`resample_mesh`
            (already validated).

    Returns:
        :class:`LocalGrid`. Raises TooFewPointsError when no triangle has support.
    """
    lo = np.array([uvw[:, 0].min(), uvw[:, 1].min()])
    hi = np.array([uvw[:, 0].max(), uvw[:, 1].max()])
    shape = np.ceil((hi - lo) / spacing - 1e-9).astype(np.int64) + 1
    cols, rows = int(max(shape[0], 2)), int(max(shape[1], 2))
    if rows * cols > 50_000_000:
        raise ValidationError(
            f"`spacing` {spacing} gives a {rows} x {cols} grid; use a larger spacing"
        )
    gu, gv = np.meshgrid(lo[0] + spacing * np.arange(cols), lo[1] + spacing * np.arange(rows))
    nodes = np.column_stack([gu.ravel(), gv.ravel()])
    keep = np.ones(len(uvw), dtype=bool)
    iterations = 0
    while True:
        iterations += 1
        heights, support = local_heights(
            uvw[keep, :2], uvw[keep, 2], nodes, radius=radius, min_points=min_points
        )
        grid = heights.reshape(rows, cols)
        dev = _grid_deviation(uvw, lo, spacing, grid)
        if deviation is None or iterations >= max_iterations:
            break
        new_keep = keep & ~(np.abs(dev) > deviation)
        if new_keep.sum() == keep.sum():
            break
        keep = new_keep
    present = ~np.isnan(grid)
    faces_grid = grid_faces(present)
    if len(faces_grid) == 0:
        raise TooFewPointsError(
            f"no grid cell has {min_points}+ points within radius {radius} of all its "
            "corners: use a larger `spacing` or `radius`"
        )
    used = np.flatnonzero(present.ravel())
    remap = np.full(rows * cols, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return LocalGrid(
        vertices=np.column_stack([nodes[used], heights[used]]),
        faces=remap[faces_grid],
        support=support[used],
        keep=keep,
        deviations=dev,
        n_grid_nodes=rows * cols,
        iterations=iterations,
    )


def resample_mesh(
    cloud: PointCloud | Mesh | Any,
    *,
    spacing: float,
    plane: str | Any = "fit",
    deviation: float | None = None,
    radius: float | None = None,
    min_points: int = 6,
    max_iterations: int = 5,
) -> tuple[Mesh, ResampleStats]:
    """Regular grid mesh whose node heights are local fits to the cloud (seed 000).

    Args:
        cloud: ``PointCloud`` (or ``Mesh`` vertices, or (n, 3) float64 array), n >= 3, any
            length unit (called "cloud unit" below).
        spacing: grid spacing in the projection plane, cloud unit, > 0.
        plane: ``"fit"`` (least-squares plane), ``"xy"``, or a (3,) normal vector.
        deviation: noise threshold, cloud unit: points deviating more than this from the
            mesh (along the plane normal) are rejected and the mesh is rebuilt; None keeps all.
        radius: neighbourhood radius of a node's fit, cloud unit (default ``spacing``).
        min_points: fewest neighbours a node needs; nodes with fewer are left out.
        max_iterations: most rebuilds with rejection.

    Returns:
        the mesh (vertices (k, 3) float64 in the cloud unit and frame, faces (m, 3) int64,
        vertex attribute ``support`` (k,) int64 neighbour counts, vertex colours (k, 3) uint8
        as the mean of the kept points within ``radius`` if the cloud has colours, the
        cloud's unit) and
        :class:`ResampleStats`.

    Raises:
        TooFewPointsError: n < 3, or no node with enough support (spacing too small?).
        DegenerateGeometryError: collinear or identical points. ValidationError: bad options.

    Example:
        >>> rng = np.random.default_rng(0)
        >>> xy = rng.uniform(0, 10, (2000, 2))
        >>> pts = np.column_stack([xy, 0.1 * xy[:, 0]])
        >>> mesh, stats = resample_mesh(pts, spacing=1.0, plane="xy")
        >>> stats.n_nodes, bool(stats.deviation_max < 1e-9)
        (121, True)
    """
    pts = cloud_points(cloud)
    spacing = check_positive(spacing, "spacing")
    radius = spacing if radius is None else check_positive(radius, "radius")
    if deviation is not None:
        deviation = check_positive(deviation, "deviation")
    if int(min_points) < 3:
        raise ValidationError(f"`min_points` must be >= 3, got {min_points}")
    if int(max_iterations) < 1:
        raise ValidationError(f"`max_iterations` must be >= 1, got {max_iterations}")
    frame = projection_frame(pts, plane)
    grid = resample_local(
        frame.to_local(pts),
        spacing=spacing,
        radius=radius,
        min_points=int(min_points),
        deviation=deviation,
        max_iterations=int(max_iterations),
    )
    colors = None
    if isinstance(cloud, PointCloud) and cloud.colors is not None:
        keep_uv = frame.to_local(pts[grid.keep])[:, :2]
        colors = mean_colors(keep_uv, cloud.colors[grid.keep], grid.vertices[:, :2], radius)
    mesh = Mesh(
        frame.to_world(grid.vertices),
        grid.faces,
        vertex_colors=colors,
        vertex_attributes={"support": grid.support},
        unit=cloud_unit(cloud),
        meta={"method": "resample", "spacing": spacing},
    )
    kept_dev = np.abs(grid.deviations[grid.keep])
    kept_dev = kept_dev[~np.isnan(kept_dev)]
    stats = ResampleStats(
        n_points=len(pts),
        n_rejected=int(len(pts) - grid.keep.sum()),
        n_grid_nodes=grid.n_grid_nodes,
        n_nodes=len(grid.vertices),
        n_faces=mesh.n_faces,
        iterations=grid.iterations,
        deviation_rms=float(np.sqrt(np.mean(kept_dev**2))) if len(kept_dev) else float("nan"),
        deviation_max=float(kept_dev.max()) if len(kept_dev) else float("nan"),
        spacing=spacing,
        unit=cloud_unit(cloud),
    )
    return mesh, stats
