"""Local shape descriptors for global registration: FPFH (Rusu et al. 2009).

Open3D's ``compute_fpfh_feature`` does the work (no hand-written descriptor code here); this
module validates the input, estimates normals when the cloud has none, and returns a plain
numpy array.
"""

from __future__ import annotations

import numpy as np

from meshwright.core.checks import check_positive
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud


def fpfh(cloud: PointCloud, *, radius: float, max_nn: int = 100) -> np.ndarray:
    """Fast Point Feature Histograms of every point.

    Args:
        cloud: points (n, 3) float64 in ``cloud.unit``, with normals (n, 3); if it has none
            they are estimated by :func:`meshwright.cloud.normals.estimate_normals` within
            ``radius / 2`` (at most 30 neighbours) and oriented consistently.
        radius: feature support radius, ``cloud.unit`` (typically 5 x the point spacing).
        max_nn: at most this many neighbours within ``radius`` (count >= 1).

    Returns:
        (n, 33) float64 histograms (3 angle features x 11 bins; each block of 11 sums to 200
        for a point with neighbours: its own SPFH (100) plus the distance-weighted mean of its
        neighbours' (100); all zeros for an isolated point). Invariant to rigid motions of
        the cloud when the normals move with it.

    Raises:
        TooFewPointsError: fewer than 3 points.
        ValidationError: bad ``radius`` or ``max_nn``.
    """
    import open3d as o3d

    r = check_positive(radius, "radius")
    if isinstance(max_nn, bool) or not isinstance(max_nn, int | np.integer) or max_nn < 1:
        raise ValidationError(f"`max_nn` must be an integer >= 1, got {max_nn!r}")
    if len(cloud) < 3:
        raise TooFewPointsError(f"FPFH needs at least 3 points, got {len(cloud)}")
    if cloud.normals is None:
        from meshwright.cloud.normals import estimate_normals, orient_normals_consistent

        cloud = orient_normals_consistent(estimate_normals(cloud, k=30, radius=r / 2))
    pcd = cloud.to_open3d()
    feature = o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=r, max_nn=int(max_nn))
    )
    return np.asarray(feature.data, dtype=np.float64).T.copy()
