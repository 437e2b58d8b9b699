"""Segmentation: seed 000's "explosion" into distance clusters, and RANSAC planes.

- :func:`explode`: seed 000 splits a cloud into the parts that are separated by gaps larger
  than a distance and drops parts below a minimum size. Here: connected components of the graph
  joining points at most ``distance`` apart, i.e. single-linkage clustering as in PCL's
  Euclidean cluster extraction, by union-find over a uniform grid whose cells (diagonal =
  ``distance``) are cliques (:mod:`meshwright.cloud._grid`, numba). Memory is O(n) whatever
  the distance; the KD-tree pair list it replaces grew with the square of the distance.
- :func:`segment_plane_ransac`: hand-written, vectorised RANSAC (batches of hypotheses scored
  at once) with a seeded generator, so results are reproducible, followed by a least-squares
  refit on the inliers (Open3D's ``segment_plane`` neither takes a seed nor refits).
- :func:`segment_planes`: repeated RANSAC for floors, tables and backgrounds.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from meshwright.cloud import _grid
from meshwright.core.checks import check_positive
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud

_BATCH_ELEMENTS = 4_000_000


def _check_count(value: object, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValidationError(f"`{name}` must be an integer >= {minimum}, got {value!r}")
    return int(value)


def explode(cloud: PointCloud, distance: float, *, min_size: int = 1) -> np.ndarray:
    """Split a cloud into clusters separated by gaps wider than ``distance`` (seed 000).

    Args:
        cloud: points (n, 3) float64 in ``cloud.unit``.
        distance: largest gap bridged inside one cluster, ``cloud.unit`` (> 0).
        min_size: clusters with fewer points are dropped (count >= 1).

    Returns:
        labels (n,) int64: 0 for the largest kept cluster, 1 for the next, ... (ties by first
        point), and -1 for points of dropped clusters. ``cloud.select(labels == i)`` gives a
        part.

    Raises:
        ValidationError: bad ``distance`` or ``min_size``, or a distance below the resolution
            of the coordinates.
        ResourceError: the cloud is too large for the memory budget.

    Example:
        >>> pts = np.array([[0, 0, 0], [0.1, 0, 0], [5, 0, 0]], float)
        >>> explode(PointCloud(pts), 0.5, min_size=2).tolist()
        [0, 0, -1]
    """
    d = check_positive(distance, "distance")
    min_size = _check_count(min_size, "min_size", 1)
    n = len(cloud)
    if n == 0:
        return np.zeros(0, np.int64)
    from meshwright.core.resources import check_memory

    check_memory(
        _grid.BYTES_PER_POINT * n,
        option=f"clustering {n:,} points",
        what="the distance-cluster grid",
        advice="crop or down-sample the cloud first",
    )
    roots = _grid.components(np.ascontiguousarray(cloud.points), d)
    _, comp = np.unique(roots, return_inverse=True)
    comp = comp.ravel().astype(np.int64)
    n_comp = int(comp.max()) + 1
    size = np.bincount(comp, minlength=n_comp)
    first = np.full(n_comp, n, np.int64)
    np.minimum.at(first, comp, np.arange(n))
    order = np.lexsort((first, -size))
    new = np.full(n_comp, -1, np.int64)
    kept = order[size[order] >= min_size]
    new[kept] = np.arange(len(kept))
    return new[comp]


class PlaneSegment(NamedTuple):
    """Outcome of :func:`segment_plane_ransac`.

    Attributes:
        plane: (4,) float64 ``(a, b, c, d)`` with unit normal ``(a, b, c)`` and
            ``a x + b y + c z + d = 0``; ``d`` in ``cloud.unit``.
        inliers: (n,) bool, points within the threshold of the refitted plane.
        rms: RMS distance of the inliers to the plane, ``cloud.unit``.
    """

    plane: np.ndarray
    inliers: np.ndarray
    rms: float


def _fit_plane(points: np.ndarray) -> np.ndarray:
    """Least-squares (orthogonal) plane through (m, 3) points: (a, b, c, d)."""
    c = points.mean(axis=0)
    centred = points - c
    _, evecs = np.linalg.eigh(np.einsum("ni,nj->ij", centred, centred, optimize=False))
    normal = evecs[:, 0]
    return np.r_[normal, -normal @ c]


def _distances(points: np.ndarray, plane: np.ndarray) -> np.ndarray:
    return np.abs(np.einsum("ij,j->i", points, plane[:3], optimize=False) + plane[3])


def segment_plane_ransac(
    cloud: PointCloud,
    threshold: float,
    *,
    iterations: int = 1000,
    seed: int = 0,
) -> PlaneSegment:
    """Find the plane with the most points within ``threshold`` (RANSAC + least-squares refit).

    Args:
        cloud: points (n, 3) float64 in ``cloud.unit``.
        threshold: inlier distance to the plane, ``cloud.unit`` (> 0).
        iterations: random 3-point hypotheses (count >= 1).
        seed: seed of the random generator (same seed, same result).

    Returns:
        PlaneSegment(plane, inliers, rms); the normal's sign is chosen so that ``c >= 0``
        (ties: ``b``, then ``a``).

    Raises:
        TooFewPointsError: fewer than 3 points.
        DegenerateGeometryError: all points collinear or identical (no plane is defined).
        ValidationError: bad ``threshold`` or ``iterations``.
    """
    t = check_positive(threshold, "threshold")
    iterations = _check_count(iterations, "iterations", 1)
    pts = cloud.points
    n = len(pts)
    if n < 3:
        raise TooFewPointsError(f"a plane needs at least 3 points, got {n}")
    rng = np.random.default_rng(seed)
    centre = pts.mean(axis=0)
    local = pts - centre
    best_count, best_plane = -1, None
    batch = max(1, min(iterations, _BATCH_ELEMENTS // n))
    done = 0
    while done < iterations:
        b = min(batch, iterations - done)
        done += b
        sample = rng.integers(0, n, size=(b, 3))
        p0, p1, p2 = local[sample[:, 0]], local[sample[:, 1]], local[sample[:, 2]]
        normal = np.cross(p1 - p0, p2 - p0)
        length = np.linalg.norm(normal, axis=1)
        good = length > 1e-12 * max(1.0, float(np.abs(local).max())) ** 2
        if not np.any(good):
            continue
        normal = normal[good] / length[good, None]
        offset = -np.einsum("ij,ij->i", normal, p0[good], optimize=False)
        dist = np.abs(np.einsum("nj,bj->bn", local, normal, optimize=False) + offset[:, None])
        counts = np.count_nonzero(dist <= t, axis=1)
        i = int(np.argmax(counts))
        if counts[i] > best_count:
            best_count, best_plane = int(counts[i]), np.r_[normal[i], offset[i]]
    if best_plane is None:
        raise DegenerateGeometryError(
            f"all {n} points are collinear or identical: no plane is defined"
        )
    plane = best_plane
    for _ in range(3):
        inliers = _distances(local, plane) <= t
        if np.count_nonzero(inliers) < 3:
            break
        refit = _fit_plane(local[inliers])
        if np.count_nonzero(_distances(local, refit) <= t) < np.count_nonzero(inliers):
            break
        plane = refit
    inliers = _distances(local, plane) <= t
    plane = np.r_[plane[:3], plane[3] - plane[:3] @ centre]
    for axis in (2, 1, 0):
        if plane[axis] != 0:
            if plane[axis] < 0:
                plane = -plane
            break
    dist = _distances(pts, plane)[inliers]
    rms = float(np.sqrt(np.mean(dist**2))) if len(dist) else float("nan")
    return PlaneSegment(plane, inliers, rms)


class PlanesSegmentation(NamedTuple):
    """Outcome of :func:`segment_planes`.

    Attributes:
        labels: (n,) int64, index of the plane each point belongs to, -1 for the rest.
        planes: list of (4,) float64 ``(a, b, c, d)`` planes, in the order found (largest
            first).
        rms: list of the inliers' RMS distances, ``cloud.unit``, one per plane.
    """

    labels: np.ndarray
    planes: list[np.ndarray]
    rms: list[float]


def segment_planes(
    cloud: PointCloud,
    threshold: float,
    *,
    max_planes: int = 3,
    min_inliers: int = 100,
    iterations: int = 1000,
    seed: int = 0,
) -> PlanesSegmentation:
    """Peel off planes one after another (floor, table top, walls, background).

    Each round runs :func:`segment_plane_ransac` on the points not yet assigned and stops
    when ``max_planes`` are found, fewer than ``min_inliers`` points fit, or too few remain.

    Args:
        cloud: points (n, 3) float64 in ``cloud.unit``.
        threshold: inlier distance, ``cloud.unit`` (> 0).
        max_planes: most planes to extract (count >= 1).
        min_inliers: smallest accepted plane (count >= 3).
        iterations: RANSAC hypotheses per plane (count >= 1).
        seed: seed of the random generator; plane ``i`` uses ``seed + i``.

    Returns:
        PlanesSegmentation(labels, planes, rms).

    Raises:
        ValidationError: bad parameters.
    """
    check_positive(threshold, "threshold")
    max_planes = _check_count(max_planes, "max_planes", 1)
    min_inliers = _check_count(min_inliers, "min_inliers", 3)
    labels = np.full(len(cloud), -1, np.int64)
    planes: list[np.ndarray] = []
    rms: list[float] = []
    for i in range(max_planes):
        rest = np.flatnonzero(labels < 0)
        if len(rest) < max(3, min_inliers):
            break
        try:
            found = segment_plane_ransac(
                cloud.select(rest), threshold, iterations=iterations, seed=seed + i
            )
        except DegenerateGeometryError:
            break
        if np.count_nonzero(found.inliers) < min_inliers:
            break
        labels[rest[found.inliers]] = i
        planes.append(found.plane)
        rms.append(found.rms)
    return PlanesSegmentation(labels, planes, rms)
