"""Normals and curvature of point clouds: PCA of local neighbourhoods, and their orientation.

- :func:`estimate_normals`: the normal of each point is the eigenvector of the smallest eigenvalue
  of its neighbourhood covariance (k nearest neighbours, optionally limited to a radius); the
  surface variation ``lambda0 / (lambda0 + lambda1 + lambda2)`` (Pauly et al. 2002) is stored as
  the ``curvature`` attribute. Hand-written on top of scipy's cKDTree and numpy's batched
  ``eigh`` (chunked, so 1M points stay within a few hundred MB) so that degenerate
  neighbourhoods are detected and the curvature comes out with the normals; benchmarked against
  Open3D's ``estimate_normals`` in ``benchmarks/bench_normals.py``.
- :func:`orient_normals_towards`: flip normals to face a viewpoint (a scanner position).
- :func:`orient_normals_consistent`: Hoppe et al. (1992) propagation over a minimum spanning tree
  of the k-NN graph weighted by ``1 - |n_i . n_j|`` (scipy.sparse.csgraph); the sign of every
  point follows from the parity of "flip" edges on its tree path to the component's root,
  computed with one Dijkstra pass instead of a Python loop.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from meshwright.core.checks import check_array
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud

_CHUNK = 131072
_REL_EPS = 1e-12


def _check_k(k: object, name: str = "k") -> int:
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or int(k) < 3:
        raise ValidationError(f"`{name}` must be an integer >= 3, got {k!r}")
    return int(k)


def _check_not_degenerate(points: np.ndarray) -> None:
    """Raise unless the points span at least a plane (normals are undefined otherwise)."""
    if len(points) < 3:
        raise TooFewPointsError(f"normals need at least 3 points, got {len(points)}")
    centred = points - points.mean(axis=0)
    ev = np.linalg.eigvalsh(np.einsum("ni,nj->ij", centred, centred, optimize=False))
    if ev[2] <= 0 or ev[1] <= _REL_EPS * ev[2]:
        what = "identical" if ev[2] <= 0 else "collinear"
        raise DegenerateGeometryError(
            f"all {len(points)} points are {what}: surface normals are undefined"
        )


def _pca_chunk(
    coords: tuple[np.ndarray, np.ndarray, np.ndarray], nbr: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Normals (m, 3) and curvature (m,) for one chunk of neighbour lists (m, k)."""
    safe = np.where(valid, nbr, 0)
    w = valid.astype(np.float64)
    count = w.sum(axis=1)
    inv = 1.0 / np.maximum(count, 1.0)
    d = []
    for c in coords:
        g = c[safe]
        g -= ((g * w).sum(axis=1) * inv)[:, None]
        g *= w
        d.append(g)
    x, y, z = d
    cov = np.empty((len(nbr), 3, 3))
    for (i, j), (a, b) in zip(
        ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
        ((x, x), (x, y), (x, z), (y, y), (y, z), (z, z)),
        strict=True,
    ):
        cov[:, i, j] = cov[:, j, i] = np.einsum("mk,mk->m", a, b, optimize=False) * inv
    evals, evecs = np.linalg.eigh(cov)
    total = evals.sum(axis=1)
    ok = (count >= 3) & (total > 0)
    curvature = np.where(ok, np.clip(evals[:, 0], 0.0, None) / np.where(ok, total, 1.0), np.nan)
    return evecs[:, :, 0], curvature


def estimate_normals(
    cloud: PointCloud, *, k: int = 20, radius: float | None = None, workers: int = -1
) -> PointCloud:
    """Estimate unit normals and surface variation by PCA of each point's neighbourhood.

    Args:
        cloud: the input; its points (n, 3) float64 are in ``cloud.unit``.
        k: neighbours per point, the point itself included (count >= 3).
        radius: if given, only those of the ``k`` nearest within ``radius`` (``cloud.unit``)
            are used (Open3D's hybrid search); neighbourhoods left with fewer than 3 points get
            curvature NaN and an arbitrary normal (their count is ``meta["normals_degenerate"]``).
        workers: threads for the KD-tree queries (-1: all cores).

    Returns:
        a new PointCloud with ``normals`` (n, 3) float64 unit vectors, not oriented (sign as
        PCA gives it: use :func:`orient_normals_towards` or :func:`orient_normals_consistent`),
        and attribute ``curvature`` (n,) float64 in [0, 1/3].

    Raises:
        TooFewPointsError: fewer than 3 points.
        DegenerateGeometryError: all points identical or collinear.
        ValidationError: bad ``k`` or ``radius``.

    Example:
        >>> rng = np.random.default_rng(0)
        >>> pts = np.c_[rng.uniform(size=(200, 2)), np.zeros(200)]
        >>> out = estimate_normals(PointCloud(pts), k=10)
        >>> bool(np.allclose(np.abs(out.normals[:, 2]), 1.0))
        True
    """
    k = _check_k(k)
    if radius is not None:
        r = float(radius)
        if not np.isfinite(r) or r <= 0:
            raise ValidationError(f"`radius` must be a finite number > 0, got {radius!r}")
    pts = cloud.points
    n = len(pts)
    _check_not_degenerate(pts)
    kk = min(k, n)  # >= 3 after the degeneracy check
    tree = cKDTree(pts)
    normals = np.empty((n, 3))
    curvature = np.empty(n)
    bound = np.inf if radius is None else float(radius) * (1 + 1e-12)
    coords = (pts[:, 0].copy(), pts[:, 1].copy(), pts[:, 2].copy())
    # querying in the tree's leaf order keeps neighbouring queries in cache (3x faster)
    order = tree.indices
    for start in range(0, n, _CHUNK):
        idx = order[start : start + _CHUNK]
        dist, nbr = tree.query(pts[idx], k=kk, distance_upper_bound=bound, workers=workers)
        nrm, curv = _pca_chunk(coords, nbr, np.isfinite(dist))
        normals[idx] = nrm
        curvature[idx] = curv
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    n_bad = int(np.count_nonzero(np.isnan(curvature)))
    meta = {**cloud.meta, "normals_degenerate": n_bad} if n_bad else dict(cloud.meta)
    out = cloud.replace(normals=normals, meta=meta)
    return out.with_attribute("curvature", curvature)


def _need_normals(cloud: PointCloud) -> np.ndarray:
    if cloud.normals is None:
        raise ValidationError("the cloud has no normals: run estimate_normals first")
    return cloud.normals


def orient_normals_towards(cloud: PointCloud, viewpoint: object) -> PointCloud:
    """Flip normals so that each faces ``viewpoint`` (e.g. the scanner position).

    Args:
        cloud: a cloud with normals (n, 3) float64.
        viewpoint: (3,) float64 position in ``cloud.unit``.

    Returns:
        a new PointCloud whose normals satisfy ``n_i . (viewpoint - p_i) >= 0``.

    Raises:
        ValidationError: no normals, or a bad ``viewpoint``.
    """
    normals = _need_normals(cloud)
    vp = check_array(viewpoint, "viewpoint", shape=(3,), dtype=np.float64)
    dots = np.einsum("ij,ij->i", normals, vp[None, :] - cloud.points, optimize=False)
    sign = np.where(dots < 0, -1.0, 1.0)
    return cloud.replace(normals=normals * sign[:, None])


def orient_normals_consistent(cloud: PointCloud, *, k: int = 10) -> PointCloud:
    """Orient normals consistently by propagation along a minimum spanning tree (Hoppe 1992).

    The k-NN graph is weighted by ``1 - |n_i . n_j|`` so that propagation prefers neighbours of
    similar direction. In each connected component, the root is the point farthest from the
    component's centroid, and its normal is made to point away from the centroid; so closed
    surfaces come out pointing outwards.

    Args:
        cloud: a cloud with normals (n, 3) float64 (any signs).
        k: neighbours per point in the graph (count >= 3).

    Returns:
        a new PointCloud with the re-signed normals; attribute ``orientation_component``
        (n,) int64 tells which connected component of the k-NN graph each point is in (signs
        are only consistent within a component).

    Raises:
        ValidationError: no normals or a bad ``k``.
        TooFewPointsError: fewer than 2 points.
    """
    normals = _need_normals(cloud)
    k = _check_k(k)
    pts = cloud.points
    n = len(pts)
    if n < 2:
        raise TooFewPointsError(f"orientation needs at least 2 points, got {n}")
    kk = min(k + 1, n)
    _, nbr = cKDTree(pts).query(pts, k=kk, workers=-1)
    rows = np.repeat(np.arange(n), kk - 1)
    cols = nbr[:, 1:].ravel()
    dots = np.einsum("ij,ij->i", normals[rows], normals[cols], optimize=False)
    weight = 1.0 - np.abs(dots) + 1e-6
    graph = sp.coo_matrix((weight, (rows, cols)), shape=(n, n)).tocsr()
    graph = graph.maximum(graph.T)
    tree = csgraph.minimum_spanning_tree(graph)
    n_comp, comp = csgraph.connected_components(tree, directed=False)
    # roots: per component, the point farthest from the component centroid
    counts = np.bincount(comp, minlength=n_comp).astype(np.float64)
    centroid = (
        np.stack([np.bincount(comp, weights=pts[:, i], minlength=n_comp) for i in range(3)], axis=1)
        / counts[:, None]
    )
    d2 = np.einsum("ij,ij->i", pts - centroid[comp], pts - centroid[comp], optimize=False)
    order = np.lexsort((-d2, comp))
    first = np.r_[True, comp[order][1:] != comp[order][:-1]]
    roots = order[first]
    # edge weights: ~1 for a flip edge, ~0 for an agreeing one; tree path sums count flips
    t = tree.tocoo()
    flip = np.einsum("ij,ij->i", normals[t.row], normals[t.col], optimize=False) < 0
    eps = 0.25 / max(n, 1)
    flips = sp.coo_matrix((np.where(flip, 1.0, eps), (t.row, t.col)), shape=(n, n)).tocsr()
    dist = csgraph.dijkstra(flips, directed=False, indices=roots, min_only=True)
    parity = np.floor(dist + 0.5).astype(np.int64) % 2
    sign = np.where(parity == 1, -1.0, 1.0)
    # root sign: away from centroid
    root_out = np.einsum(
        "ij,ij->i", normals[roots], pts[roots] - centroid[comp[roots]], optimize=False
    )
    root_sign = np.where(root_out < 0, -1.0, 1.0)
    sign *= root_sign[comp] * sign[roots][comp]
    out = cloud.replace(normals=normals * sign[:, None])
    return out.with_attribute("orientation_component", comp.astype(np.int64))
