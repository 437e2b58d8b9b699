"""Constrained 2.5D Delaunay meshing with breaklines (seed 000, section 3: meshing strategies).

Seed 000: a surface triangulated from scattered points smooths ridges, edges and kerbs away,
because Delaunay triangles straddle them; "breaklines" (3D polylines measured along such
edges, e.g. seed 000's ``.edg`` edge lists) are forced into the triangulation so triangle edges
run along them. Here the polyline vertices are added to the cloud, its segments are passed to
Shewchuk's Triangle as constraints (``p`` mode, with ``c`` to keep the convex hull), the
result is lifted back to 3D and filtered like :func:`meshwright.surface.delaunay.delaunay_25d`.

Cloud points closer than ``clearance`` (in the plane) to a breakline are dropped, so no sliver
triangle joins a point a hair's width from the line to the line. Breaklines that cross each
other in the projection plane would need a new vertex whose height is ambiguous: that raises,
asking the user to split them at the crossing. Written here: the bookkeeping of the added
vertices and the clearance test (a KD-tree preselection, then exact point-segment distances).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Literal

import numpy as np
from scipy.spatial import cKDTree

from meshwright.cloud.fitting import as_points
from meshwright.core.checks import check_array
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.delaunay import (
    PlaneSpec,
    check_projected,
    projection_plane,
    triangulate_2d,
)
from meshwright.surface.triangle_filters import combined_mask, keep_faces

__all__ = ["constrained_delaunay_25d", "polylines_from_cloud"]


def polylines_from_cloud(cloud: PointCloud) -> list[np.ndarray]:
    """Split an edge-list cloud into polylines.

    Args:
        cloud: points with an integer ``track_id`` attribute (one id per polyline, as
            :func:`meshwright.io.seedlists.read_edges` reads seed 000's ``.edg`` files); points
            of one polyline in file order.

    Returns:
        one (k, 3) float64 array per track id, in order of first appearance.

    Raises:
        ValidationError: no ``track_id`` attribute.
    """
    if "track_id" not in cloud.attributes:
        raise ValidationError(
            "breaklines need a `track_id` attribute naming each point's polyline (an .edg file)"
        )
    ids = np.asarray(cloud.attributes["track_id"]).astype(np.int64)
    _, first = np.unique(ids, return_index=True)
    return [cloud.points[ids == ids[i]] for i in np.sort(first)]


def _check_breaklines(breaklines: Sequence[np.ndarray]) -> list[np.ndarray]:
    if isinstance(breaklines, np.ndarray):
        raise ValidationError("`breaklines` must be a list of (k, 3) arrays, one per polyline")
    lines = []
    for i, line in enumerate(breaklines):
        arr = np.array(check_array(line, f"breaklines[{i}]", shape=(None, 3), dtype=np.float64))
        if len(arr) < 2:
            raise ValidationError(f"`breaklines[{i}]` needs at least 2 vertices, got {len(arr)}")
        lines.append(arr)
    return lines


def _segments(lines: list[np.ndarray], uv_of: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique breakline vertices (b, 3) and segments (s, 2) between them; vertices with the
    same plane position are merged (a shared end point), unless their heights differ."""
    allpts = np.concatenate(lines)
    # merge vertices within 1e-9 of the extent (shared end points that differ by rounding)
    step = 1e-9 * max(float(np.ptp(uv_of, axis=0).max()), 1e-300)
    cells = np.round((uv_of - uv_of.min(axis=0)) / step).astype(np.int64)
    keys, first, inverse = np.unique(cells, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    spread = np.zeros(len(keys))
    np.maximum.at(spread, inverse, np.linalg.norm(allpts - allpts[first][inverse], axis=1))
    scale = max(float(np.abs(allpts).max()), 1.0)
    if (spread > 1e-9 * scale).any():
        k = int(np.flatnonzero(spread > 1e-9 * scale)[0])
        raise DegenerateGeometryError(
            f"two breakline vertices share the plane position {uv_of[first[k]].tolist()} at "
            "different "
            "heights (a vertical step): a 2.5D mesh cannot hold both; offset one of them"
        )
    starts = np.cumsum([0] + [len(line) for line in lines])
    seg = np.concatenate(
        [
            np.column_stack([inverse[a : b - 1], inverse[a + 1 : b]])
            for a, b in itertools.pairwise(starts)
        ]
    )
    seg = seg[seg[:, 0] != seg[:, 1]]
    if len(seg) == 0:
        raise ValidationError("the breaklines have no segment of non-zero length in the plane")
    return allpts[first], np.unique(np.sort(seg, axis=1), axis=0)


def _near_segments(uv: np.ndarray, a: np.ndarray, b: np.ndarray, clearance: float) -> np.ndarray:
    """(n,) bool: 2D points within ``clearance`` of any segment a[i]-b[i] (each (s, 2))."""
    near = np.zeros(len(uv), dtype=bool)
    if clearance <= 0 or len(uv) == 0:
        return near
    tree = cKDTree(uv)
    mid = 0.5 * (a + b)
    radius = 0.5 * np.linalg.norm(b - a, axis=1) + clearance
    for i, cand in enumerate(tree.query_ball_point(mid, radius)):
        if not cand:
            continue
        idx = np.asarray(cand)
        d = b[i] - a[i]
        t = np.clip((uv[idx] - a[i]) @ d / max(float(d @ d), 1e-300), 0.0, 1.0)
        dist = np.linalg.norm(uv[idx] - (a[i] + t[:, None] * d), axis=1)
        near[idx[dist <= clearance]] = True
    return near


def constrained_delaunay_25d(
    cloud: PointCloud | np.ndarray,
    breaklines: Sequence[np.ndarray],
    *,
    plane: PlaneSpec = "fit",
    clearance: float = 0.0,
    max_edge: float | None = None,
    max_normal_angle: float | None = None,
    viewpoint: np.ndarray | None = None,
    max_view_angle: float | None = None,
    on_duplicate: Literal["drop", "raise"] = "drop",
) -> Mesh:
    """2.5D Delaunay triangulation with breaklines forced in as triangle edges (seed 000).

    Args:
        cloud: ``PointCloud`` or (n, 3) float64 points, any unit.
        breaklines: list of (k, 3) float64 polylines (k >= 2), cloud unit; consecutive vertices
            are joined by forced edges. Polylines may share end points.
        plane: projection plane (see :func:`meshwright.surface.delaunay.projection_plane`);
            ``"fit"`` fits the cloud's points.
        clearance: cloud points closer than this to a breakline, in the plane (cloud unit), are
            dropped; 0 keeps all.
        max_edge, max_normal_angle, viewpoint, max_view_angle, on_duplicate: as in
            :func:`meshwright.surface.delaunay.delaunay_25d` (cloud unit, degrees).

    Returns:
        Mesh: the used cloud points and the breakline vertices (vertices (k, 3) float64,
        faces (m, 3) int64, normals on the plane normal's side). Vertex attributes:
        ``point_index`` (k,) int64 (the cloud index, -1 for breakline vertices) and
        ``breakline_vertex`` (k,) bool. Breakline vertices take colour, normal and attributes
        of their nearest cloud point. ``meta`` as ``delaunay_25d``'s plus ``n_breaklines``,
        ``n_breakline_vertices``, ``n_segments``, ``removed_near_breakline``.

    Raises:
        ValidationError: bad breaklines (fewer than 2 vertices, NaN, not a list), bad options.
        DegenerateGeometryError: breaklines cross or touch in the plane, breakline vertices at
            the same plane position with different heights, degenerate points.
        TooFewPointsError: fewer than 3 points, or nothing left after the filters.
    """
    points = as_points(cloud)
    lines = _check_breaklines(breaklines)
    if len(points) < 3:
        raise TooFewPointsError(f"a triangulation needs at least 3 points, got {len(points)}")
    if not np.isfinite(clearance) or clearance < 0:
        raise ValidationError(f"`clearance` must be a finite number >= 0, got {clearance!r}")
    if on_duplicate not in ("drop", "raise"):
        raise ValidationError(f"`on_duplicate` must be 'drop' or 'raise', got {on_duplicate!r}")
    frame = projection_plane(points, plane, viewpoint=viewpoint)
    uv_cloud = frame.to_2d(points)
    check_projected(uv_cloud)
    line_pts, seg = _segments(lines, frame.to_2d(np.concatenate(lines)))
    uv_line = frame.to_2d(line_pts)
    # points on a breakline (to rounding) are always dropped: Triangle would merge duplicates
    tiny = 1e-9 * float(np.ptp(uv_cloud, axis=0).max())
    near = _near_segments(uv_cloud, uv_line[seg[:, 0]], uv_line[seg[:, 1]], max(clearance, tiny))
    keep = np.flatnonzero(~near)
    if len(keep) < 3:
        raise TooFewPointsError(
            f"only {len(keep)} cloud points are farther than `clearance` from the breaklines"
        )
    n_cloud = len(keep)
    uv = np.concatenate([uv_cloud[keep], uv_line])
    faces = triangulate_2d(uv, seg + n_cloud)
    used = np.zeros(len(uv), dtype=bool)
    used[faces.ravel()] = True
    n_dup = int(len(uv) - used.sum())
    if n_dup and on_duplicate == "raise":
        raise DegenerateGeometryError(
            f"{n_dup} points project onto the same plane position as another point; remove "
            "them first or pass on_duplicate='drop'"
        )
    mesh = _lift(cloud, points, keep, line_pts, faces)
    kept, removed = combined_mask(
        mesh,
        max_edge=max_edge,
        direction=frame.normal if max_normal_angle is not None else None,
        max_normal_angle=max_normal_angle,
        viewpoint=viewpoint if max_view_angle is not None else None,
        max_view_angle=max_view_angle,
        drop_degenerate=True,
    )
    if not kept.any():
        raise TooFewPointsError(
            f"all {len(faces)} triangles were removed by the filters ({removed}); relax them"
        )
    out = keep_faces(mesh, kept)
    meta = {
        "plane_origin": frame.origin.tolist(),
        "plane_normal": frame.normal.tolist(),
        "n_points": len(points),
        "n_duplicate_points": n_dup,
        "n_delaunay_triangles": len(faces),
        "n_breaklines": len(lines),
        "n_breakline_vertices": len(line_pts),
        "n_segments": len(seg),
        "removed_near_breakline": int(near.sum()),
        **removed,
    }
    return out.replace(meta={**out.meta, **meta})


def _lift(
    cloud: PointCloud | np.ndarray,
    points: np.ndarray,
    keep: np.ndarray,
    line_pts: np.ndarray,
    faces: np.ndarray,
) -> Mesh:
    """Kept cloud points then breakline vertices; per-vertex data of breakline vertices from
    their nearest cloud point."""
    vertices = np.concatenate([points[keep], line_pts])
    source = np.concatenate([keep, cKDTree(points).query(line_pts)[1].astype(np.int64)])
    attrs = {
        "point_index": np.concatenate([keep, np.full(len(line_pts), -1)]).astype(np.int64),
        "breakline_vertex": np.concatenate(
            [np.zeros(len(keep), bool), np.ones(len(line_pts), bool)]
        ),
    }
    if not isinstance(cloud, PointCloud):
        return Mesh(vertices, faces, vertex_attributes=attrs)
    extra = {k: v[source] for k, v in cloud.attributes.items() if k not in attrs}
    return Mesh(
        vertices,
        faces,
        vertex_colors=None if cloud.colors is None else cloud.colors[source],
        vertex_normals=None if cloud.normals is None else cloud.normals[source],
        vertex_attributes={**extra, **attrs},
        unit=cloud.unit,
    )
