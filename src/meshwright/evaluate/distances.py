"""Distances from points to a reference surface and their summary statistics.

Uses Open3D's ``RaycastingScene`` (exact closest-point queries on the triangles, BVH in C++);
LIBRARIES.md measured trimesh's ``closest_point`` 4 s per 1000 points, far too slow.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meshwright.core.checks import check_array
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh


def point_to_mesh_distances(points: Any, mesh: Mesh, *, signed: bool = False) -> np.ndarray:
    """Distance of every point to the closest point of ``mesh``'s surface.

    Args:
        points: (n, 3) float64, in the mesh's unit.
        mesh: reference triangle mesh (at least one face).
        signed: negative inside a closed mesh (Open3D's winding-number test); needs a
            watertight mesh to be meaningful.

    Returns:
        (n,) float64 distances, in the mesh's unit.
    """
    import open3d as o3d

    pts = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    if mesh.n_faces == 0:
        raise ValidationError("the reference `mesh` has no faces")
    if len(pts) == 0:
        return np.zeros(0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
    )
    query = o3d.core.Tensor(pts.astype(np.float32))
    # float32 queries: exact to ~1e-7 relative, ample for accuracy statistics
    result = scene.compute_signed_distance(query) if signed else scene.compute_distance(query)
    return result.numpy().astype(np.float64)


def distance_statistics(distances: Any) -> dict[str, float]:
    """Mean, RMS, median, 95th percentile and maximum of absolute distances.

    Args:
        distances: (n,) float64, any unit (the statistics keep it).

    Returns:
        dict with keys ``count``, ``mean``, ``rms``, ``median``, ``p95``, ``max``.
    """
    d = np.abs(check_array(distances, "distances", shape=(None,), dtype=np.float64))
    if len(d) == 0:
        raise TooFewPointsError("no distances to summarise")
    return {
        "count": float(len(d)),
        "mean": float(d.mean()),
        "rms": float(np.sqrt(np.mean(d * d))),
        "median": float(np.median(d)),
        "p95": float(np.percentile(d, 95)),
        "max": float(d.max()),
    }
