"""The scale of a point set: its extent and typical point spacing, for sanity checks of length
parameters (a voxel larger than the scan, a radius far below the spacing) and defaults."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def extent(points: np.ndarray) -> float:
    """Bounding-box diagonal of ``points`` (n, 3), in their unit (0 for fewer than 2 points)."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 2:
        return 0.0
    return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))


def point_spacing(points: np.ndarray, *, sample: int = 2000, seed: int = 0) -> float:
    """Median nearest-neighbour distance of up to ``sample`` points of ``points`` (n, 3).

    Exact duplicates are ignored (a point's nearest *distinct* neighbour counts), so a cloud
    with repeated points still gets its real spacing. Returns 0 for fewer than 2 distinct
    points. The neighbours are searched among all points; only the queries are sampled.
    """
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 2:
        return 0.0
    rng = np.random.default_rng(seed)
    queries = pts if len(pts) <= sample else pts[rng.choice(len(pts), sample, replace=False)]
    dist, _ = cKDTree(pts).query(queries, k=min(len(pts), 8))
    dist = np.where(dist > 0, dist, np.inf)
    nearest = dist.min(axis=1)
    nearest = nearest[np.isfinite(nearest)]
    return float(np.median(nearest)) if len(nearest) else 0.0
