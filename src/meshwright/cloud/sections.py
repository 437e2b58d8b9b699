"""Cross-sections of a point cloud by a plane (seed 000, section 2: "sections").

The points within ``thickness / 2`` of the plane are projected onto it and expressed in a 2D
basis of the plane; optionally they are ordered into a polyline, either by angle about their
centroid (closed, star-shaped sections such as a sphere's or a pipe's) or by greedy
nearest-neighbour chaining from an end (open profiles). The ordering is hand-written (a few
lines over scipy's cKDTree); no library orders section points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.spatial import cKDTree

from meshwright.cloud.fitting import PlaneFit, as_points, tangent_basis
from meshwright.core.checks import check_array, check_positive, frozen
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud


@dataclass(frozen=True, eq=False)
class CrossSection:
    """Points of a cloud near a plane, projected onto it.

    Attributes:
        points: (k, 3) float64 projections onto the plane (unit of the input).
        uv: (k, 2) float64 coordinates in the plane basis: ``points = origin + uv @ basis``.
        indices: (k,) int64 indices of the section's points in the input cloud.
        distances: (k,) float64 signed distances of the original points from the plane.
        origin: (3,) float64 plane point; normal: (3,) unit; basis: (2, 3) orthonormal
            in-plane axes (``basis[0] × basis[1] = normal``).
        order: 'none', 'angle' or 'chain', how the rows are ordered.
    """

    points: np.ndarray
    uv: np.ndarray
    indices: np.ndarray
    distances: np.ndarray
    origin: np.ndarray
    normal: np.ndarray
    basis: np.ndarray
    order: str

    def __len__(self) -> int:
        return int(self.points.shape[0])


def _chain(uv: np.ndarray) -> np.ndarray:
    """Greedy nearest-neighbour ordering starting from an extreme point of the first axis."""
    k = len(uv)
    if k < 3:
        return np.arange(k)
    tree = cKDTree(uv)
    centred = uv - uv.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    start = int(np.argmin(centred @ vt[0]))
    visited = np.zeros(k, bool)
    order = [start]
    visited[start] = True
    current = start
    for _ in range(k - 1):
        nn = min(8, k)
        while True:
            _, idx = tree.query(uv[current], k=nn)
            free = [int(i) for i in np.atleast_1d(idx) if not visited[i]]
            if free or nn >= k:
                break
            nn = min(nn * 4, k)
        current = free[0]
        visited[current] = True
        order.append(current)
    return np.asarray(order, dtype=np.int64)


def cross_section(
    cloud: PointCloud | Any,
    plane: PlaneFit | tuple[Any, Any],
    thickness: float,
    *,
    order: Literal["none", "angle", "chain"] = "none",
) -> CrossSection:
    """Section of a cloud by a plane: the points within ``thickness / 2`` of it, projected.

    Args:
        cloud: ``PointCloud`` or (n, 3) float64 points, any length unit.
        plane: a :class:`PlaneFit`, or ``(point, normal)``: (3,) float64 each (normal need not
            be unit length).
        thickness: full slab width, unit of the input (> 0).
        order: 'none' (input order), 'angle' (by angle about the section's centroid, for closed
            sections) or 'chain' (greedy nearest-neighbour polyline from one end).

    Returns:
        :class:`CrossSection` (possibly empty: k = 0).

    Raises:
        ValidationError: bad plane, thickness or order.

    Example:
        >>> pts = np.array([[0.0, 0, 0], [1, 0, 0.001], [0, 0, 5]])
        >>> sec = cross_section(pts, ((0, 0, 0), (0, 0, 1)), 0.01)
        >>> sec.indices.tolist(), np.round(sec.points[:, 2], 6).tolist()
        ([0, 1], [0.0, 0.0])
    """
    pts = as_points(cloud)
    t = check_positive(thickness, "thickness")
    if order not in ("none", "angle", "chain"):
        raise ValidationError(f"`order` must be 'none', 'angle' or 'chain', got {order!r}")
    if isinstance(plane, PlaneFit):
        origin, normal = np.asarray(plane.centroid), np.asarray(plane.normal)
    else:
        try:
            point, nvec = plane
        except (TypeError, ValueError):
            raise ValidationError("`plane` must be a PlaneFit or a (point, normal) pair") from None
        origin = check_array(point, "plane point", shape=(3,), dtype=np.float64)
        normal = check_array(nvec, "plane normal", shape=(3,), dtype=np.float64)
        ln = float(np.linalg.norm(normal))
        if ln == 0:
            raise ValidationError("the plane `normal` must be a non-zero vector")
        normal = normal / ln
    basis = tangent_basis(normal)
    dist = (pts - origin) @ normal
    idx = np.flatnonzero(np.abs(dist) <= t / 2)
    q = pts[idx] - origin
    uv = q @ basis.T
    if order == "angle" and len(idx):
        c = uv.mean(axis=0)
        perm = np.argsort(np.arctan2(uv[:, 1] - c[1], uv[:, 0] - c[0]), kind="stable")
    elif order == "chain":
        perm = _chain(uv)
    else:
        perm = np.arange(len(idx))
    idx, uv = idx[perm], uv[perm]
    proj = origin + uv @ basis
    return CrossSection(
        frozen(proj),
        frozen(uv),
        frozen(idx.astype(np.int64)),
        frozen(dist[idx]),
        frozen(origin.copy()),
        frozen(normal.copy()),
        frozen(basis),
        order,
    )
