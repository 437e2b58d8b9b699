"""Selecting parts of a point cloud: box, plane slab, sphere, and a polygon drawn in a view.

- :func:`crop_box` is seed 001's "isolation from the environment" (3.4.1): keep the points
  inside an axis-aligned box ``[min, max]`` (bounds inclusive).
- :func:`crop_slab` keeps the points within ``thickness / 2`` of a plane.
- :func:`crop_sphere` keeps the points within ``radius`` of a centre.
- :func:`select_polygon_in_view` is seed 000's volumetric selection (section 2): a contour
  drawn in a 2D view (a virtual camera) is extruded along the viewing direction, so every
  point that projects inside the contour (optionally within a depth range) is selected.

Every function returns the selected cloud (colours, normals and attributes follow the points)
and the boolean mask over the input, so the caller can also keep the complement.

Written by hand: the point-in-polygon test (even-odd crossing number, vectorised over points
with numpy) because matplotlib is not a dependency and OpenCV's ``pointPolygonTest`` works one
point at a time.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.linalg import rows_times
from meshwright.core.pointcloud import PointCloud


def _check_cloud(cloud: Any) -> PointCloud:
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    return cloud


def crop_box(cloud: PointCloud, min_corner: Any, max_corner: Any) -> tuple[PointCloud, np.ndarray]:
    """Keep the points inside the axis-aligned box ``min_corner <= p <= max_corner``.

    Seed 001, 3.4.1 (isolation from the environment). Bounds are inclusive.

    Args:
        cloud: input cloud, points (n, 3) float64 in ``cloud.unit``.
        min_corner: (3,) float64 lower corner (x, y, z), same unit.
        max_corner: (3,) float64 upper corner, same unit; every component >= ``min_corner``'s.

    Returns:
        (selected cloud, mask (n,) bool of the kept points).

    Example:
        >>> pc = PointCloud(np.array([[0.0, 0, 0], [2.0, 0, 0]]))
        >>> crop_box(pc, [-1, -1, -1], [1, 1, 1])[1].tolist()
        [True, False]
    """
    cloud = _check_cloud(cloud)
    lo = check_array(min_corner, "min_corner", shape=(3,), dtype=np.float64)
    hi = check_array(max_corner, "max_corner", shape=(3,), dtype=np.float64)
    if np.any(hi < lo):
        raise ValidationError(
            f"`max_corner` {hi.tolist()} must be >= `min_corner` {lo.tolist()} on every axis"
        )
    p = cloud.points
    mask = np.all((p >= lo) & (p <= hi), axis=1)
    return cloud.select(mask), mask


def crop_slab(cloud: PointCloud, plane: Any, thickness: float) -> tuple[PointCloud, np.ndarray]:
    """Keep the points whose distance to a plane is at most ``thickness / 2``.

    Args:
        cloud: input cloud, points (n, 3) float64.
        plane: (4,) float64 ``(a, b, c, d)`` of ``a x + b y + c z + d = 0``; ``(a, b, c)`` need
            not be unit length (the distance is normalised).
        thickness: full slab thickness, > 0, in the cloud's unit.

    Returns:
        (selected cloud, mask (n,) bool).
    """
    cloud = _check_cloud(cloud)
    abcd = check_array(plane, "plane", shape=(4,), dtype=np.float64)
    norm = float(np.linalg.norm(abcd[:3]))
    if norm == 0.0:
        raise ValidationError("`plane` normal (a, b, c) must not be zero")
    half = check_positive(thickness, "thickness") / 2.0
    dist = (rows_times(cloud.points, abcd[:3]) + abcd[3]) / norm
    mask = np.abs(dist) <= half
    return cloud.select(mask), mask


def crop_sphere(cloud: PointCloud, center: Any, radius: float) -> tuple[PointCloud, np.ndarray]:
    """Keep the points within ``radius`` of ``center`` (inclusive).

    Args:
        cloud: input cloud, points (n, 3) float64.
        center: (3,) float64 sphere centre, cloud unit.
        radius: > 0, cloud unit.

    Returns:
        (selected cloud, mask (n,) bool).
    """
    cloud = _check_cloud(cloud)
    c = check_array(center, "center", shape=(3,), dtype=np.float64)
    r = check_positive(radius, "radius")
    d2 = np.einsum("ij,ij->i", cloud.points - c, cloud.points - c)
    mask = d2 <= r * r
    return cloud.select(mask), mask


def points_in_polygon(points_2d: Any, polygon: Any) -> np.ndarray:
    """Even-odd (crossing number) test of (n, 2) points against a closed (k, 2) polygon.

    The polygon is closed implicitly (last vertex joins the first); self-intersecting polygons
    follow the even-odd rule. Points exactly on an edge may fall either side.

    Args:
        points_2d: (n, 2) float64 coordinates (pixels, say); NaN rows count as outside.
        polygon: (k, 2) float64 vertices, k >= 3, same coordinates.

    Returns:
        (n,) bool, True inside.

    Example:
        >>> square = [[0, 0], [2, 0], [2, 2], [0, 2]]
        >>> points_in_polygon([[1.0, 1.0], [3.0, 1.0]], square).tolist()
        [True, False]
    """
    pts = check_array(points_2d, "points_2d", shape=(None, 2), dtype=np.float64, finite=False)
    poly = check_array(polygon, "polygon", shape=(None, 2), dtype=np.float64)
    if len(poly) < 3:
        raise ValidationError(f"`polygon` needs at least 3 vertices, got {len(poly)}")
    x, y = pts[:, 0], pts[:, 1]
    inside = np.zeros(len(pts), dtype=bool)
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        for xa, ya, xb, yb in zip(x0, y0, x1, y1, strict=True):
            if ya == yb:
                continue  # horizontal edges never cross a horizontal ray
            straddles = (ya > y) != (yb > y)
            # t in [0, 1] wherever the edge straddles the ray (elsewhere it is not used)
            t = (y - ya) / (yb - ya)
            inside ^= straddles & (x < xa + t * (xb - xa))
    return inside


def select_polygon_in_view(
    cloud: PointCloud,
    camera: Camera,
    polygon_px: Any,
    *,
    depth_range: tuple[float, float] | None = None,
) -> tuple[PointCloud, np.ndarray]:
    """Seed 000's volumetric selection: a contour drawn in a view, extruded along the view ray.

    A point is selected when it lies in front of the camera, its projection falls inside the
    polygon, and (if given) its depth along the optical axis is within ``depth_range``. The
    selected volume is the polygon's cone (a prism for a far, narrow view) through the scene.

    Args:
        cloud: input cloud, points (n, 3) float64 in the world frame of ``camera``.
        camera: the virtual view (OpenCV convention; distortion applied when projecting).
        polygon_px: (k, 2) float64 contour vertices in pixels (u right, v down), k >= 3.
        depth_range: optional ``(near, far)`` camera-z limits in the cloud's unit,
            ``0 <= near < far``.

    Returns:
        (selected cloud, mask (n,) bool).
    """
    cloud = _check_cloud(cloud)
    if not isinstance(camera, Camera):
        raise ValidationError(f"`camera` must be a Camera, got {type(camera).__name__}")
    poly = check_array(polygon_px, "polygon_px", shape=(None, 2), dtype=np.float64)
    if len(poly) < 3:
        raise ValidationError(f"`polygon_px` needs at least 3 vertices, got {len(poly)}")
    if cloud.is_empty:
        mask = np.zeros(0, dtype=bool)
        return cloud.select(mask), mask
    uv, z = camera.project(cloud.points, return_depth=True)
    mask = (z > 0) & points_in_polygon(uv, poly)
    if depth_range is not None:
        near, far = (float(v) for v in depth_range)
        if not (np.isfinite(near) and np.isfinite(far)) or near < 0 or far <= near:
            raise ValidationError(
                f"`depth_range` must be (near, far) with 0 <= near < far, got {depth_range!r}"
            )
        mask &= (z >= near) & (z <= far)
    return cloud.select(mask), mask
