"""2.5D Delaunay meshing: triangulate a cloud in its projection onto a plane (seeds 000/001/003).

The points are projected onto a plane (fitted by PCA, the xy plane, or given), the 2D Delaunay
triangulation of the projections is computed by Shewchuk's Triangle (the ``triangle`` package:
8x faster than scipy's Qhull on 439k points, LIBRARIES.md) and lifted back to the 3D points.
Triangles can then be filtered (:mod:`meshwright.surface.triangle_filters`): by maximum edge
length (seed 003's long-edge threshold), by the angle of their normal to the plane normal (seed
001's chair: walls drawn across depth jumps) and by the view angle from a sensor position.
Only the projection frame and the bookkeeping are written here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import triangle

from meshwright.cloud.fitting import as_points, tangent_basis
from meshwright.core.checks import check_array
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.linalg import rows_times
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.triangle_filters import combined_mask, keep_faces

__all__ = [
    "PlaneSpec",
    "ProjectionPlane",
    "check_projected",
    "delaunay_25d",
    "projection_plane",
    "spatial_order",
    "triangulate_2d",
]

#: ``"fit"`` (PCA plane of the points), ``"xy"`` (z up), or ``(origin (3,), normal (3,))``.
PlaneSpec = Literal["fit", "xy"] | tuple[Any, Any]

# Ratio of the smaller to the larger spread (standard deviation) of the projected points below
# which they count as collinear: float64 rounding of exactly collinear points leaves ~1e-8.
_COLLINEAR_RATIO = 1e-7


@dataclass(frozen=True, eq=False)
class ProjectionPlane:
    """A projection plane with a right-handed frame.

    Attributes:
        origin: (3,) float64 a point on the plane, cloud unit.
        normal: (3,) float64 unit normal; 2.5D meshes have their face normals on this side.
        axes: (2, 3) float64 orthonormal in-plane axes u, v with u x v = normal.
    """

    origin: np.ndarray
    normal: np.ndarray
    axes: np.ndarray

    def to_2d(self, points: np.ndarray) -> np.ndarray:
        """(n, 2) float64 plane coordinates (cloud unit) of points (n, 3)."""
        return rows_times(np.asarray(points, dtype=np.float64) - self.origin, self.axes.T)

    def heights(self, points: np.ndarray) -> np.ndarray:
        """(n,) float64 signed distances of points (n, 3) from the plane along ``normal``."""
        return rows_times(np.asarray(points, dtype=np.float64) - self.origin, self.normal)


def projection_plane(
    points: np.ndarray, plane: PlaneSpec = "fit", *, viewpoint: np.ndarray | None = None
) -> ProjectionPlane:
    """The plane a 2.5D triangulation projects onto.

    Args:
        points: (n, 3) float64, any unit.
        plane: ``"fit"``: through the centroid, normal along the smallest principal axis;
            ``"xy"``: origin 0, normal +z; ``(origin, normal)``: given (3,) vectors.
        viewpoint: (3,) sensor position; a fitted normal is turned towards it. Without it the
            fitted normal's largest component is made positive (``+z`` for a terrain).

    Raises:
        ValidationError: unknown ``plane``, or a zero normal.
    """
    if isinstance(plane, str):
        if plane == "xy":
            return ProjectionPlane(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.eye(3)[:2].copy())
        if plane != "fit":
            raise ValidationError(f"`plane` must be 'fit', 'xy' or (origin, normal), got {plane!r}")
        centroid = points.mean(axis=0)
        q = points - centroid
        _, vecs = np.linalg.eigh(np.einsum("ni,nj->ij", q, q, optimize=False))
        normal = vecs[:, 0]
        if viewpoint is not None:
            eye = check_array(viewpoint, "viewpoint", shape=(3,), dtype=np.float64)
            flip = float((eye - centroid) @ normal) < 0
        else:
            flip = normal[int(np.argmax(np.abs(normal)))] < 0
        normal = -normal if flip else normal
        origin = centroid
    else:
        try:
            origin_in, normal_in = plane
        except (TypeError, ValueError):
            raise ValidationError(
                f"`plane` must be 'fit', 'xy' or (origin, normal), got {plane!r}"
            ) from None
        origin = check_array(origin_in, "plane origin", shape=(3,), dtype=np.float64)
        normal = check_array(normal_in, "plane normal", shape=(3,), dtype=np.float64)
        length = float(np.linalg.norm(normal))
        if length == 0.0:
            raise ValidationError("the plane normal must be a non-zero 3-vector")
        normal = normal / length
    normal = np.asarray(normal, dtype=np.float64)
    return ProjectionPlane(np.array(origin, dtype=np.float64), normal, tangent_basis(normal))


def check_projected(uv: np.ndarray, min_points: int = 3) -> None:
    """Raise if the 2D points (n, 2) cannot be triangulated: too few, identical, collinear."""
    n = len(uv)
    if n < min_points:
        raise TooFewPointsError(f"a triangulation needs at least 3 points, got {n}")
    q = uv - uv.mean(axis=0)
    s = np.sqrt(np.maximum(np.linalg.eigvalsh(np.einsum("ni,nj->ij", q, q, optimize=False)), 0))
    if s[1] == 0.0:
        raise DegenerateGeometryError(f"all {n} points project onto one point of the plane")
    if s[0] <= _COLLINEAR_RATIO * s[1]:
        raise DegenerateGeometryError(
            f"the {n} points project onto a line (spread ratio {s[0] / s[1]:.1e}): a 2.5D "
            "triangulation needs points that span the plane; use plane='fit' or another plane"
        )


def delaunay_25d(
    cloud: PointCloud | np.ndarray,
    *,
    plane: PlaneSpec = "fit",
    max_edge: float | None = None,
    max_normal_angle: float | None = None,
    viewpoint: np.ndarray | None = None,
    max_view_angle: float | None = None,
    on_duplicate: Literal["drop", "raise"] = "drop",
) -> Mesh:
    """Triangulate a cloud by 2D Delaunay in a projection plane, then filter the triangles.

    Args:
        cloud: ``PointCloud`` or (n, 3) float64 points, any unit; colours, normals and
            attributes of a cloud follow its points onto the mesh vertices.
        plane: projection plane, see :func:`projection_plane`.
        max_edge: drop triangles with a 3D edge longer than this (cloud unit); None keeps all.
        max_normal_angle: drop triangles whose normal is more than this many degrees from the
            plane normal (seed 001: 70-80 removes walls across depth jumps); None keeps all.
        viewpoint: (3,) sensor position (cloud unit), for ``max_view_angle`` and to orient a
            fitted plane normal towards the sensor.
        max_view_angle: drop triangles whose normal is more than this many degrees from the
            ray to ``viewpoint`` (winding ignored); needs ``viewpoint``.
        on_duplicate: of points with the same projection (duplicates, overhangs) Triangle
            keeps one; the others are dropped and counted (``"drop"``) or raise (``"raise"``).

    Returns:
        Mesh: vertices (k, 3) float64 = the used points, in a spatially coherent order (rows of
        plane cells, see :func:`spatial_order`), faces (m, 3) int64 with normals on the plane
        normal's side, vertex attribute ``point_index`` (k,) int64: each vertex's index in the
        cloud. ``meta``: ``plane_origin``, ``plane_normal`` (lists), ``n_points``,
        ``n_duplicate_points``, ``n_delaunay_triangles``, then the triangles removed by each
        filter in turn: ``removed_degenerate`` (zero-area slivers from rounding in the
        projection, always on), ``removed_max_edge``, ``removed_normal_angle``,
        ``removed_view_angle``.

    Raises:
        TooFewPointsError: fewer than 3 points, or no triangle left after the filters.
        DegenerateGeometryError: all points project onto a line or a point, or duplicates with
            ``on_duplicate="raise"``.
        ValidationError: NaN/inf or badly shaped points, bad options.

    Example:
        >>> rng = np.random.default_rng(0)
        >>> xy = rng.random((100, 2))
        >>> mesh = delaunay_25d(np.column_stack([xy, xy[:, 0] ** 2]), plane="xy")
        >>> mesh.n_vertices, mesh.meta["removed_max_edge"]
        (100, 0)
    """
    points = as_points(cloud)
    if on_duplicate not in ("drop", "raise"):
        raise ValidationError(f"`on_duplicate` must be 'drop' or 'raise', got {on_duplicate!r}")
    if max_view_angle is not None and viewpoint is None:
        raise ValidationError("`max_view_angle` needs `viewpoint` (the sensor position)")
    if len(points) < 3:
        raise TooFewPointsError(f"a triangulation needs at least 3 points, got {len(points)}")
    frame = projection_plane(points, plane, viewpoint=viewpoint)
    uv = frame.to_2d(points)
    check_projected(uv)
    order = spatial_order(uv)
    faces = triangulate_2d(uv[order])
    used = np.zeros(len(points), dtype=bool)
    used[faces.ravel()] = True
    n_dup = int(len(points) - used.sum())
    if n_dup and on_duplicate == "raise":
        raise DegenerateGeometryError(
            f"{n_dup} points project onto the same plane position as another point (duplicates "
            "or overhangs); remove them first or pass on_duplicate='drop'"
        )
    mesh = _lift(cloud, points, order, faces)
    meta = {
        "plane_origin": frame.origin.tolist(),
        "plane_normal": frame.normal.tolist(),
        "n_points": len(points),
        "n_duplicate_points": n_dup,
        "n_delaunay_triangles": len(faces),
    }
    kept, removed = combined_mask(
        mesh,
        max_edge=max_edge,
        direction=frame.normal if max_normal_angle is not None else None,
        max_normal_angle=max_normal_angle,
        viewpoint=viewpoint if max_view_angle is not None else None,
        max_view_angle=max_view_angle,
        drop_degenerate=True,
    )
    meta.update(removed)
    if not kept.any():
        raise TooFewPointsError(
            f"all {len(faces)} triangles were removed by the filters ({removed}); relax them"
        )
    out = keep_faces(mesh, kept)
    return out.replace(meta={**out.meta, **meta})


def triangulate_2d(uv: np.ndarray, segments: np.ndarray | None = None) -> np.ndarray:
    """(m, 3) int64 counter-clockwise Delaunay triangles of 2D points (n, 2) by Triangle.

    With ``segments`` (s, 2) int vertex-index pairs the triangulation is constrained
    (Triangle's ``p`` + ``c`` modes: segments are forced, the convex hull is kept). Segments
    that cross or touch each other would need new vertices of unknown height: that raises
    DegenerateGeometryError, as do degenerate (collinear, identical) points.
    """
    data: dict[str, np.ndarray] = {"vertices": np.ascontiguousarray(uv, dtype=np.float64)}
    opts = "Q"
    if segments is not None and len(segments):
        data["segments"] = np.ascontiguousarray(segments, dtype=np.int32)
        opts = "pcQ"
    try:
        result = triangle.triangulate(data, opts)
        tris = result["triangles"]
    except KeyError:
        raise DegenerateGeometryError(
            "Triangle found no triangle: the points are degenerate (collinear or identical)"
        ) from None
    if segments is not None and len(result["vertices"]) != len(uv):
        raise DegenerateGeometryError(
            f"breaklines cross or touch each other in the projection plane "
            f"({len(result['vertices']) - len(uv)} new vertices would be needed); split them "
            "at their crossings or drop one"
        )
    return np.asarray(tris, dtype=np.int64)


def spatial_order(uv: np.ndarray, *, per_cell: float = 64.0) -> np.ndarray:
    """(n,) int64 permutation putting 2D points (n, 2) in row-major order of square cells of
    about ``per_cell`` points: the triangles' corners are then near each other in memory, which
    makes the gathers of the filters 1.5-3x faster than on randomly ordered points."""
    lo = uv.min(axis=0)
    extent = np.maximum(uv.max(axis=0) - lo, 1e-300)
    side = float(np.sqrt(extent[0] * extent[1] * per_cell / max(len(uv), 1)))
    side = max(side, float(extent.max()) / 65536.0)
    cells = np.minimum(((uv - lo) / side).astype(np.int64), 65535)
    return np.argsort(cells[:, 1] * 65536 + cells[:, 0], kind="stable")


def _lift(
    cloud: PointCloud | np.ndarray, points: np.ndarray, order: np.ndarray, faces: np.ndarray
) -> Mesh:
    """The full triangulation on the 3D points ``points[order]`` (all of them vertices)."""
    index = {"point_index": order.astype(np.int64, copy=False)}
    if isinstance(cloud, PointCloud):
        attrs = {k: v[order] for k, v in cloud.attributes.items() if k != "point_index"}
        return Mesh(
            points[order],
            faces,
            vertex_colors=None if cloud.colors is None else cloud.colors[order],
            vertex_normals=None if cloud.normals is None else cloud.normals[order],
            vertex_attributes={**attrs, **index},
            unit=cloud.unit,
        )
    return Mesh(points[order], faces, vertex_attributes=index)
