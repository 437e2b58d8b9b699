"""Ball pivoting surface reconstruction (Bernardini et al. 1999, doi:10.1109/2945.817351).

A ball of radius r rolls over the oriented points; every three points it touches without
containing another become a triangle. Unlike Poisson, the mesh interpolates the points (no
smoothing, no invented surface) but leaves holes where the sampling is sparser than the ball.
Several radii, from small to large, close gaps of increasing size. The pivoting is Open3D's
``create_from_point_cloud_ball_pivoting``; hand-written here only the default radii (multiples of
the mean neighbour spacing: 1, 2 and 4 closed a randomly sampled sphere in tests) and the
boundary/unused-point counts reported in ``mesh.meta["ball_pivoting"]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.poisson import check_surface_cloud, mean_spacing, oriented_normals
from meshwright.surface.topology import edge_face_counts

DEFAULT_RADIUS_FACTORS: tuple[float, ...] = (1.0, 2.0, 4.0)


def _check_radii(radii: Any) -> list[float]:
    try:
        values = [float(r) for r in np.atleast_1d(np.asarray(radii, dtype=np.float64))]
    except (TypeError, ValueError):
        raise ValidationError(f"`radii` must be a list of numbers, got {radii!r}") from None
    if not values or any(not np.isfinite(r) or r <= 0 for r in values):
        raise ValidationError(f"`radii` must be one or more finite numbers > 0, got {radii!r}")
    return sorted(values)


def boundary_edge_count(faces: np.ndarray) -> int:
    """Number of edges used by exactly one face.

    Args:
        faces: (m, 3) int64 vertex indices.

    Returns:
        the count (0 for a closed surface).
    """
    _, counts = edge_face_counts(np.asarray(faces, dtype=np.int64).reshape(-1, 3))
    return int(np.count_nonzero(counts == 1))


def ball_pivoting_mesh(
    cloud: PointCloud,
    *,
    radii: Any = None,
    viewpoint: Any = None,
    normal_k: int = 20,
) -> Mesh:
    """Triangulate the points by ball pivoting; the vertices are the input points.

    Args:
        cloud: points (n, 3) float64 in ``cloud.unit``, n >= 10; normals (n, 3) float64 used if
            present (estimated and oriented otherwise, towards ``viewpoint`` if given).
        radii: ball radii in cloud unit (any order; used smallest first). Default: the mean
            neighbour spacing times 1, 2 and 4.
        viewpoint: (3,) float64 sensor position in cloud unit, to orient estimated normals.
        normal_k: neighbours for normal estimation.

    Returns:
        a new Mesh over all n input points (vertices (n, 3) float64, same order, with the
        cloud's colours, oriented normals and attributes; faces (m, 3) int64).
        ``meta["ball_pivoting"]`` holds ``radii`` (cloud unit), ``spacing``,
        ``n_boundary_edges`` and ``n_unused_points`` (points no triangle uses).

    Raises:
        TooFewPointsError: fewer than 10 points.
        DegenerateGeometryError: points on a line, no normals and none can be estimated, or no
            triangle was formed (radii far too small).
        ValidationError: bad ``radii``.

    Example:
        >>> rng = np.random.default_rng(0)
        >>> p = rng.normal(size=(2000, 3)); p /= np.linalg.norm(p, axis=1, keepdims=True)
        >>> mesh = ball_pivoting_mesh(PointCloud(p, normals=p))
        >>> mesh.meta["ball_pivoting"]["n_boundary_edges"]
        0
    """
    import open3d as o3d

    check_surface_cloud(cloud, "ball pivoting")
    given = None if radii is None else _check_radii(radii)
    oriented, normals_how = oriented_normals(cloud, viewpoint=viewpoint, k=normal_k)
    spacing = mean_spacing(oriented.points)
    used = given if given is not None else [f * spacing for f in DEFAULT_RADIUS_FACTORS]
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        result = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(
            oriented.to_open3d(), o3d.utility.DoubleVector(used)
        )
    faces = np.asarray(result.triangles).astype(np.int64).reshape(-1, 3)
    if len(faces) == 0:
        raise DegenerateGeometryError(
            f"ball pivoting formed no triangle with radii {used} ({cloud.unit or 'cloud unit'}); "
            f"the mean point spacing is {spacing:.4g}: use radii of 1-4 times that"
        )
    if len(np.asarray(result.vertices)) != len(cloud):
        raise DegenerateGeometryError("ball pivoting changed the vertex set; cannot map it back")
    unused = len(cloud) - len(np.unique(faces))
    return Mesh(
        oriented.points,
        faces,
        cloud.colors,
        oriented.normals,
        vertex_attributes=dict(cloud.attributes),
        unit=cloud.unit,
        meta={
            "source": "ball_pivoting",
            "ball_pivoting": {
                "radii": used,
                "spacing": spacing,
                "normals": normals_how,
                "n_boundary_edges": boundary_edge_count(faces),
                "n_unused_points": int(unused),
            },
        },
    )
