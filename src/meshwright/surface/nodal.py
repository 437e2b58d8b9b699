"""Seed 004's nodal grid mesh: equilateral grid, nodal point repositioning, lift back to 3D.

Seed 004, section 3 (after Chui et al. 2008), step by step:

3.1 The cloud is projected onto a plane (``"xy"``, a given normal, or the least-squares plane)
    and enclosed in a parallelogram with a 60 degree angle, divided into equilateral triangles
    of side ``t`` (``spacing``): node ``(r, c)`` sits at ``(u0 + c t + r t / 2, v0 + r t √3/2)``.
    The seed's text speaks of "horizontal and vertical lines separated by t" plus diagonals;
    lines t apart both ways cannot form equilateral triangles, so rows here are ``t √3/2``
    apart and the triangle side is ``t``.
3.2 Nodal point repositioning: around each node a circle through its adjacent nodes (radius
    ``t``) encloses candidate points; the one closest to the node becomes the node's new
    position. Ties (distances equal within ``tie_tolerance`` t) follow the seed's criteria:

    - **A**: the candidate with the higher ``y`` (the in-plane ``v``) wins;
    - **B**: on the same horizontal line (equal ``y``), a candidate inside a grid triangle wins
      over one lying on a grid line (an edge of the triangles);
    - **C**: on the same horizontal line and in the same triangle, the higher ``x`` (``u``) wins.

    The seed repeats the selection node after node and deletes the unselected points; here a
    point serves at most one node: when two nodes pick the same point, the closer node keeps it
    (then the lower node index) and the other takes its next candidate. Nodes whose circle holds
    no free point are left out.
3.3 The 2D grid mesh with the displaced nodes is lifted to 3D with the depths of the selected
    points: every vertex is an original cloud point. A triangle is kept when its three nodes
    were placed and the displacement did not fold it over (its signed area in the plane stays
    positive); folded triangles are counted in the statistics.

The seed's weak spot is noise: every vertex is a raw measurement. ``depth="fit"`` is the better
method beside it: the vertex keeps the selected point's place in the plane but takes the height
of a local least-squares quadric (:func:`meshwright.surface.resample.local_heights`) through the
points within ``t / 2``; the resampling mesh of :mod:`meshwright.surface.resample` (with deviation
rejection) goes further for noisy clouds. Library use: scipy's ``cKDTree`` for the circle
queries, Open3D (via :func:`meshwright.evaluate.distances.point_to_mesh_distances`) for the
cloud-to-mesh RMS. Hand-written: the grid and the criteria (no library implements them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from meshwright.core.checks import check_positive
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.resample import cloud_points, cloud_unit, local_heights, projection_frame

_ROW = np.sqrt(3.0) / 2.0
# A point counts as on a grid line within this fraction of the spacing.
_LINE_TOL = 1e-9


@dataclass(frozen=True)
class NodalStats:
    """What :func:`nodal_grid_mesh` did.

    Attributes:
        n_points: points in the cloud. n_grid_nodes: nodes of the parallelogram grid.
        n_nodes: placed nodes at corners of kept triangles (the mesh vertices) = points used.
        n_faces: triangles kept. n_folded: triangles dropped because displacement folded them.
        n_refitted: vertices whose depth came from a local fit (``depth="fit"``), else 0.
        rms, max_distance: of the distances of every cloud point to the mesh, cloud unit.
        spacing: triangle side t, cloud unit. unit: the cloud's unit.
    """

    n_points: int
    n_grid_nodes: int
    n_nodes: int
    n_faces: int
    n_folded: int
    n_refitted: int
    rms: float
    max_distance: float
    spacing: float
    unit: str | None

    @property
    def n_points_used(self) -> int:
        """Points that became vertices (one per placed node)."""
        return self.n_nodes

    def as_metrics(self) -> dict[str, Any]:
        """Plain dict for ``metrics.json`` (lengths as quantities in the cloud unit)."""
        from meshwright.report.metrics import quantity

        unit = self.unit or ""
        return {
            "n_points": self.n_points,
            "n_grid_nodes": self.n_grid_nodes,
            "n_nodes": self.n_nodes,
            "n_points_used": self.n_points_used,
            "n_faces": self.n_faces,
            "n_folded": self.n_folded,
            "n_refitted": self.n_refitted,
            "rms": quantity(self.rms, unit, note="all cloud points against the mesh"),
            "max_distance": quantity(self.max_distance, unit),
            "spacing": quantity(self.spacing, unit),
        }


def equilateral_grid(
    lo: np.ndarray, hi: np.ndarray, spacing: float
) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """The seed's 60 degree parallelogram of equilateral triangles enclosing a rectangle.

    Args:
        lo, hi: (2,) float64 corners of the rectangle to enclose, (u, v), cloud unit.
        spacing: triangle side t, cloud unit.

    Returns:
        nodes (k, 2) float64 (node ``r * cols + c`` at ``(u0 + c t + r t / 2, v0 + r h)``,
        ``h = t √3/2``), origin (2,) float64 ``(u0, v0)``, and ``(rows, cols)``.
    """
    h = spacing * _ROW
    rows = int(np.ceil((hi[1] - lo[1]) / h - 1e-9)) + 1
    shift = (rows - 1) * spacing / 2.0
    u0 = lo[0] - shift
    cols = int(np.ceil((hi[0] - u0) / spacing - 1e-9)) + 1
    if rows * cols > 20_000_000:
        raise ValidationError(f"`spacing` {spacing} gives {rows} x {cols} nodes; use a larger one")
    r, c = np.divmod(np.arange(rows * cols), cols)
    nodes = np.column_stack([u0 + c * spacing + r * spacing / 2.0, lo[1] + r * h])
    return nodes, np.array([u0, lo[1]]), (rows, cols)


def equilateral_faces(rows: int, cols: int) -> np.ndarray:
    """(m, 3) int64 counter-clockwise triangles of the ``rows x cols`` equilateral grid."""
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    return np.concatenate([np.column_stack([a, b, c]), np.column_stack([b, d, c])]).astype(np.int64)


def on_grid_line(uv: np.ndarray, origin: np.ndarray, spacing: float, tol: float) -> np.ndarray:
    """(n,) bool: the point lies on a line of the equilateral grid (an edge of its triangles).

    Lattice coordinates ``b = (v - v0) / h`` and ``a = (u - u0) / t - b / 2``: the three line
    families are ``b``, ``a`` and ``a + b`` integer. ``tol`` is in units of ``t``.
    """
    b = (uv[:, 1] - origin[1]) / (spacing * _ROW)
    a = (uv[:, 0] - origin[0]) / spacing - b / 2.0

    def near_int(x: np.ndarray) -> np.ndarray:
        return np.abs(x - np.round(x)) <= tol

    return near_int(b) | near_int(a) | near_int(a + b)


def select_nodal_points(
    uv: np.ndarray,
    nodes: np.ndarray,
    *,
    spacing: float,
    origin: np.ndarray,
    tie_tolerance: float = 1e-9,
) -> np.ndarray:
    """Seed 004's nodal point repositioning: one point per node, criteria A/B/C on ties.

    Args:
        uv: (n, 2) float64 projected points, cloud unit.
        nodes: (k, 2) float64 grid nodes; origin: (2,) float64 node (0, 0); spacing: t.
        tie_tolerance: distances, heights and abscissae equal within ``tie_tolerance * t``
            tie (measured coordinates are often quantised: raise it to make such ties count).

    Returns:
        (k,) int64 index of the point chosen for each node, -1 where none is free.

    Example:
        >>> nodes = np.array([[0.0, 0.0]])
        >>> pts = np.array([[0.3, 0.0], [0.0, 0.3], [-0.3, 0.0]])  # equal distances
        >>> select_nodal_points(pts, nodes, spacing=1.0, origin=np.zeros(2)).tolist()  # A
        [1]
    """
    k = len(nodes)
    chosen = np.full(k, -1, dtype=np.int64)
    tol = tie_tolerance * spacing
    lists = cKDTree(uv).query_ball_point(nodes, r=spacing * (1.0 + 1e-12))
    counts = np.fromiter((len(x) for x in lists), dtype=np.int64, count=k)
    if counts.sum() == 0:
        return chosen
    node_of = np.repeat(np.arange(k), counts)
    point_of = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists if len(x)])
    dist = np.hypot(*(uv[point_of] - nodes[node_of]).T)
    x, y = uv[point_of, 0], uv[point_of, 1]
    interior = ~on_grid_line(uv[point_of], origin, spacing, _LINE_TOL)
    alive = np.ones(len(node_of), dtype=bool)
    taken = np.zeros(len(uv), dtype=bool)
    while True:
        live = np.flatnonzero(alive)
        if len(live) == 0:
            break
        prop = _best_candidates(node_of[live], dist[live], x[live], y[live], interior[live], tol)
        prop = live[prop]  # each open node's best free candidate
        # a point wanted by several nodes goes to the closest one (then the lower node index)
        by_point = prop[np.lexsort((node_of[prop], dist[prop], point_of[prop]))]
        _, win_at = np.unique(point_of[by_point], return_index=True)
        winners = by_point[win_at]
        chosen[node_of[winners]] = point_of[winners]
        taken[point_of[winners]] = True
        done = np.zeros(k, dtype=bool)
        done[node_of[winners]] = True
        alive &= ~done[node_of] & ~taken[point_of]
    return chosen


def _best_candidates(
    node: np.ndarray,
    dist: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    interior: np.ndarray,
    tol: float,
) -> np.ndarray:
    """Index (into the arrays) of each node's pick: nearest, then criteria A, B, C.

    ``node`` is sorted (non-decreasing); all arrays are (p,). Values within ``tol`` tie.
    """
    starts = np.flatnonzero(np.r_[True, node[1:] != node[:-1]])
    group = np.cumsum(np.r_[True, node[1:] != node[:-1]]) - 1
    best = np.minimum.reduceat(dist, starts)
    tied = dist <= best[group] + tol
    top = np.maximum.reduceat(np.where(tied, y, -np.inf), starts)
    tied &= y >= top[group] - tol  # criterion A: the higher y
    has_inner = np.maximum.reduceat(tied & interior, starts)
    tied &= interior | ~has_inner[group]  # criterion B: inside a triangle, not on a line
    right = np.maximum.reduceat(np.where(tied, x, -np.inf), starts)
    tied &= x >= right[group] - tol  # criterion C: the higher x
    at = np.flatnonzero(tied)
    _, first = np.unique(group[at], return_index=True)
    return at[first]


def nodal_grid_mesh(
    cloud: PointCloud | Mesh | Any,
    *,
    spacing: float,
    plane: str | Any = "xy",
    depth: str = "point",
    tie_tolerance: float = 1e-9,
) -> tuple[Mesh, NodalStats]:
    """Seed 004's mesh: equilateral grid of side ``spacing``, nodes moved onto cloud points.

    Args:
        cloud: ``PointCloud`` (or ``Mesh`` vertices, or (n, 3) float64 array), n >= 3, any
            length unit (called "cloud unit" below).
        spacing: triangle side t, cloud unit, > 0 (the seed used 4 mm).
        plane: projection plane ``"xy"`` (the seed's plane sigma for a scanner looking down),
            ``"fit"`` (least-squares plane) or a (3,) normal vector.
        depth: ``"point"`` (the seed: each vertex is the selected point, depth included) or
            ``"fit"`` (the better choice for noisy clouds: the selected point's position in the
            plane with the height of a least-squares quadric through the points within
            ``spacing / 2`` of it; the point's own depth where fewer than 10 support it).
        tie_tolerance: relative tolerance (of ``spacing``) under which distances tie and the
            criteria A/B/C decide.

    Returns:
        the mesh (vertices: the selected original points (``depth="point"``), (k, 3)
        float64, cloud unit; colours and normals follow the points; faces
        (m, 3) int64; vertex attributes ``point_index`` (k,) int64 and ``grid_node`` (k,)
        int64 = ``r * cols + c``) and :class:`NodalStats` (node count, RMS of the cloud
        against the mesh, ...).

    Raises:
        TooFewPointsError: n < 3, or no triangle gets three nodes (spacing too small or large).
        DegenerateGeometryError: collinear or identical points. ValidationError: bad options.

    Example:
        >>> x, y = np.meshgrid(np.arange(0, 20, 0.5), np.arange(0, 20, 0.5))
        >>> pts = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
        >>> mesh, stats = nodal_grid_mesh(pts, spacing=4.0)
        >>> stats.n_faces > 0, stats.rms < 1e-6
        (True, True)
    """
    pts = cloud_points(cloud)
    spacing = check_positive(spacing, "spacing")
    tol = check_positive(tie_tolerance, "tie_tolerance")
    if depth not in ("point", "fit"):
        raise ValidationError(f"`depth` must be 'point' or 'fit', got {depth!r}")
    frame = projection_frame(pts, plane)
    uvw = frame.to_local(pts)
    uv = np.ascontiguousarray(uvw[:, :2])
    lo = np.array([uv[:, 0].min(), uv[:, 1].min()])
    hi = np.array([uv[:, 0].max(), uv[:, 1].max()])
    nodes, origin, (rows, cols) = equilateral_grid(lo, hi, spacing)
    chosen = select_nodal_points(uv, nodes, spacing=spacing, origin=origin, tie_tolerance=tol)
    faces = equilateral_faces(rows, cols)
    faces = faces[(chosen[faces] >= 0).all(axis=1)]
    corner = uv[chosen[faces]]
    e1, e2 = corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]
    area2 = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    folded = area2 <= (tol * spacing) ** 2
    faces = faces[~folded]
    if len(faces) == 0:
        raise TooFewPointsError(
            f"no grid triangle of side {spacing} got points at all three nodes: "
            "choose a `spacing` between the point spacing and the cloud's extent"
        )
    used = np.unique(faces)
    remap = np.full(rows * cols, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    index = chosen[used]
    vertices = pts[index]
    n_refitted = 0
    if depth == "fit":
        heights, _ = local_heights(uv, uvw[:, 2], uv[index], radius=spacing / 2, min_points=10)
        ok = ~np.isnan(heights)
        local = uvw[index].copy()
        local[ok, 2] = heights[ok]
        vertices = frame.to_world(local)
        vertices[~ok] = pts[index[~ok]]
        n_refitted = int(ok.sum())
    mesh = Mesh(
        vertices,
        remap[faces],
        vertex_colors=None if not isinstance(cloud, PointCloud) else _take(cloud.colors, index),
        vertex_normals=None if not isinstance(cloud, PointCloud) else _take(cloud.normals, index),
        vertex_attributes={"point_index": index, "grid_node": used.astype(np.int64)},
        unit=cloud_unit(cloud),
        meta={"method": "nodal", "spacing": spacing, "depth": depth},
    )
    from meshwright.evaluate.distances import point_to_mesh_distances

    dist = point_to_mesh_distances(pts, mesh)
    stats = NodalStats(
        n_points=len(pts),
        n_grid_nodes=rows * cols,
        n_nodes=len(used),
        n_faces=mesh.n_faces,
        n_folded=int(folded.sum()),
        n_refitted=n_refitted,
        rms=float(np.sqrt(np.mean(dist * dist))),
        max_distance=float(dist.max()),
        spacing=spacing,
        unit=cloud_unit(cloud),
    )
    return mesh, stats


def _take(values: np.ndarray | None, index: np.ndarray) -> np.ndarray | None:
    return None if values is None else np.asarray(values)[index]
