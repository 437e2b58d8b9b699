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

Memory. Neighbourhoods are queried in chunks, in the KD-tree's leaf order, and the tree shares
the points' memory. The orientation graph is built as a CSR matrix straight from chunked
queries (int32 indices, no COO, no symmetrised copy: scipy's spanning tree reads the k-NN
graph as undirected). Clouds of more than ``max_points`` (default
:data:`PROPAGATION_POINTS`) points are oriented on a random subset of that many points; every
other point then takes the sign that agrees with its 3 nearest oriented subset points (their
summed dot products). Measured peak resident memory of estimation plus consistent orientation
of a synthetic bumpy sphere (``k=20``, graph ``k=10``, in a fresh process, 2 cores) before ->
after this layout: 1M points 1.08 -> 0.47 GiB, 3M 2.91 -> 0.93 GiB, 10M 1.35 GiB (the
``cloud normals`` command with reading and writing PLY: 1M 1.13 -> 0.49 GiB, 10M 9.7 GB as
reported -> 1.9 GiB). On 3M points the subset orientation (2M or 1M of them) gave the
same signs as the full graph on all but 1 point. :func:`normals_memory` estimates the peak
from the options (the command refuses what exceeds the budget).

Degenerate neighbourhoods (fewer than 3 points within ``radius``, or all of them identical or
collinear) have no PCA normal: they get the normal of the nearest point with a valid one (or
``(0, 0, 1)`` when there is none), curvature NaN and ``normal_valid`` 0, so the output holds no
NaN and the caller can tell them apart.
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
#: Clouds with more points are oriented consistently on a random subset of this many points
#: (the other points follow their nearest subset points): keeps the spanning tree's graph
#: below about 0.7 GB.
PROPAGATION_POINTS = 2_000_000
_TRANSFER_K = 3


#: Bytes per point the estimation keeps for the whole cloud (points shared with the KD-tree,
#: its index, coordinate copies, normals, curvature, validity, the output copies) and per
#: neighbour entry of a chunk (distances, indices, gathered coordinates, temporaries).
_BYTES_PER_POINT = 160
_BYTES_PER_NEIGHBOUR = 120


def _chunk_rows(k: int) -> int:
    """Points per query chunk: ``_CHUNK`` at k = 20, fewer for larger k (same memory)."""
    return max(256, _CHUNK * 20 // max(k, 20))


def normals_memory(n: int, k: int) -> int:
    """Estimated peak memory (bytes) of :func:`estimate_normals` plus consistent orientation
    of ``n`` points with ``k`` neighbours (measured 1.35 GiB for 10M points, k = 20)."""
    kk = min(int(k), max(int(n), 1))
    graph = min(int(n), PROPAGATION_POINTS) * 10 * 32  # the spanning tree's k-NN graph
    rows = min(int(n), _chunk_rows(kk))
    return int(n) * _BYTES_PER_POINT + rows * kk * _BYTES_PER_NEIGHBOUR + graph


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
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normals (m, 3), curvature (m,) and validity (m,) bool for one chunk of neighbour lists
    (m, k): a neighbourhood is valid with at least 3 points that span a plane."""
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
    ok = (count >= 3) & (total > 0) & (evals[:, 1] > _REL_EPS * evals[:, 2])
    curvature = np.where(ok, np.clip(evals[:, 0], 0.0, None) / np.where(ok, total, 1.0), np.nan)
    return evecs[:, :, 0], curvature, ok


def estimate_normals(
    cloud: PointCloud, *, k: int = 20, radius: float | None = None, workers: int = -1
) -> PointCloud:
    """Estimate unit normals and surface variation by PCA of each point's neighbourhood.

    Args:
        cloud: the input; its points (n, 3) float64 are in ``cloud.unit``.
        k: neighbours per point, the point itself included (count >= 3).
        radius: if given, only those of the ``k`` nearest within ``radius`` (``cloud.unit``)
            are used (Open3D's hybrid search).
        workers: threads for the KD-tree queries (-1: all cores).

    Returns:
        a new PointCloud with ``normals`` (n, 3) float64 unit vectors, not oriented (sign as
        PCA gives it: use :func:`orient_normals_towards` or :func:`orient_normals_consistent`),
        attribute ``curvature`` (n,) float64 in [0, 1/3] and attribute ``normal_valid`` (n,)
        uint8: 0 where the neighbourhood was degenerate (fewer than 3 points, e.g. within a
        too small ``radius``, or collinear points). Those get curvature NaN and the normal of
        the nearest valid point (``(0, 0, 1)`` if none is valid); their count is
        ``meta["normals_degenerate"]``. No normal is NaN.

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
    tree = cKDTree(np.ascontiguousarray(pts), copy_data=False)
    normals = np.empty((n, 3))
    curvature = np.empty(n)
    valid = np.empty(n, dtype=bool)
    bound = np.inf if radius is None else float(radius) * (1 + 1e-12)
    coords = (pts[:, 0].copy(), pts[:, 1].copy(), pts[:, 2].copy())
    # querying in the tree's leaf order keeps neighbouring queries in cache (3x faster)
    order = tree.indices
    chunk = _chunk_rows(kk)
    for start in range(0, n, chunk):
        idx = order[start : start + chunk]
        dist, nbr = tree.query(pts[idx], k=kk, distance_upper_bound=bound, workers=workers)
        nrm, curv, ok = _pca_chunk(coords, nbr, np.isfinite(dist))
        normals[idx] = nrm
        curvature[idx] = curv
        valid[idx] = ok
    del coords, tree
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    n_bad = int(n - np.count_nonzero(valid))
    if n_bad:
        _fill_degenerate(pts, normals, valid, workers)
    meta = {**cloud.meta, "normals_degenerate": n_bad} if n_bad else dict(cloud.meta)
    out = cloud.replace(normals=normals, meta=meta)
    return out.replace(
        attributes={
            **out.attributes,
            "curvature": curvature,
            "normal_valid": valid.astype(np.uint8),
        }
    )


def _fill_degenerate(pts: np.ndarray, normals: np.ndarray, valid: np.ndarray, workers: int) -> None:
    """Give the points without a PCA normal the normal of their nearest valid point (in place);
    ``(0, 0, 1)`` when no point has one."""
    bad = np.flatnonzero(~valid)
    good = np.flatnonzero(valid)
    if len(good) == 0:
        normals[:] = (0.0, 0.0, 1.0)
        return
    tree = cKDTree(pts[good])
    for start in range(0, len(bad), _CHUNK):
        part = bad[start : start + _CHUNK]
        _, nearest = tree.query(pts[part], k=1, workers=workers)
        normals[part] = normals[good[nearest]]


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


def orient_normals_consistent(
    cloud: PointCloud, *, k: int = 10, max_points: int = PROPAGATION_POINTS, seed: int = 0
) -> PointCloud:
    """Orient normals consistently by propagation along a minimum spanning tree (Hoppe 1992).

    The k-NN graph is weighted by ``1 - |n_i . n_j|`` so that propagation prefers neighbours of
    similar direction. In each connected component, the root is the point farthest from the
    component's centroid, and its normal is made to point away from the centroid; so closed
    surfaces come out pointing outwards. Clouds of more than ``max_points`` points are
    propagated on a random subset of ``max_points`` points, the others then agree with their
    3 nearest subset points (module docstring: this bounds the memory).

    Args:
        cloud: a cloud with normals (n, 3) float64 (any signs).
        k: neighbours per point in the graph (count >= 3).
        max_points: largest number of points propagated over one graph (count >= 1000).
        seed: random seed of the subset (only used above ``max_points``).

    Returns:
        a new PointCloud with the re-signed normals; attribute ``orientation_component``
        (n,) int64 tells which connected component of the k-NN graph each point is in (signs
        are only consistent within a component).

    Raises:
        ValidationError: no normals or a bad ``k`` / ``max_points``.
        TooFewPointsError: fewer than 2 points.
    """
    normals = _need_normals(cloud)
    k = _check_k(k)
    if isinstance(max_points, bool) or not isinstance(max_points, int | np.integer):
        raise ValidationError(f"`max_points` must be an integer >= 1000, got {max_points!r}")
    if max_points < 1000:
        raise ValidationError(f"`max_points` must be an integer >= 1000, got {max_points}")
    pts = cloud.points
    n = len(pts)
    if n < 2:
        raise TooFewPointsError(f"orientation needs at least 2 points, got {n}")
    if n <= max_points:
        sign, comp = _propagate(pts, normals, k)
    else:
        subset = np.sort(np.random.default_rng(seed).choice(n, size=int(max_points), replace=False))
        sub_pts = np.ascontiguousarray(pts[subset])
        sub_sign, sub_comp = _propagate(sub_pts, normals[subset], k)
        oriented = normals[subset] * sub_sign[:, None]
        sign, comp = _transfer_signs(pts, normals, sub_pts, oriented, sub_comp)
    out = cloud.replace(normals=normals * sign[:, None])
    return out.with_attribute("orientation_component", comp.astype(np.int64))


def _knn_graph(pts: np.ndarray, normals: np.ndarray, k: int) -> tuple[sp.csr_matrix, cKDTree]:
    """The k-NN graph (self excluded) as CSR, weights ``1 - |n_i . n_j| + 1e-6``, built chunk
    by chunk with int32 indices; also the KD-tree."""
    n = len(pts)
    kk = min(k + 1, n)
    tree = cKDTree(pts, copy_data=False)
    width = kk - 1
    index_type = np.int32 if n * width < 2**31 - 1 else np.int64
    cols = np.empty((n, width), dtype=index_type)
    data = np.empty((n, width), dtype=np.float64)
    order = tree.indices  # leaf order: neighbouring queries stay in cache
    for start in range(0, n, _CHUNK):
        idx = order[start : start + _CHUNK]
        _, nbr = tree.query(pts[idx], k=kk, workers=-1)
        nbr = nbr[:, 1:]
        dots = np.einsum("mkj,mj->mk", normals[nbr], normals[idx], optimize=False)
        data[idx] = 1.0 - np.abs(dots) + 1e-6
        cols[idx] = nbr
    indptr = np.arange(0, n * width + 1, width, dtype=index_type)
    graph = sp.csr_matrix((data.reshape(-1), cols.reshape(-1), indptr), shape=(n, n))
    return graph, tree


def _propagate(pts: np.ndarray, normals: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Signs (n,) float64 and component labels (n,) of the spanning-tree propagation."""
    n = len(pts)
    graph, _ = _knn_graph(pts, normals, k)
    # scipy reads the graph as undirected (an edge in either direction connects i and j)
    tree = csgraph.minimum_spanning_tree(graph, overwrite=True)
    del graph
    n_comp, comp = csgraph.connected_components(tree, directed=False)
    # roots: per component, the point farthest from the component centroid
    counts = np.bincount(comp, minlength=n_comp).astype(np.float64)
    centroid = (
        np.stack([np.bincount(comp, weights=pts[:, i], minlength=n_comp) for i in range(3)], axis=1)
        / counts[:, None]
    )
    offset = pts - centroid[comp]
    d2 = np.einsum("ij,ij->i", offset, offset, optimize=False)
    del offset
    order = np.lexsort((-d2, comp))
    first = np.r_[True, comp[order][1:] != comp[order][:-1]]
    roots = order[first]
    del order, d2
    # edge weights: ~1 for a flip edge, ~0 for an agreeing one; tree path sums count flips
    t = tree.tocoo()
    del tree
    flip = np.einsum("ij,ij->i", normals[t.row], normals[t.col], optimize=False) < 0
    eps = 0.25 / max(n, 1)
    flips = sp.csr_matrix((np.where(flip, 1.0, eps), (t.row, t.col)), shape=(n, n))
    del t, flip
    dist = csgraph.dijkstra(flips, directed=False, indices=roots, min_only=True)
    parity = np.floor(dist + 0.5).astype(np.int64) % 2
    sign = np.where(parity == 1, -1.0, 1.0)
    # root sign: away from centroid
    root_out = np.einsum(
        "ij,ij->i", normals[roots], pts[roots] - centroid[comp[roots]], optimize=False
    )
    root_sign = np.where(root_out < 0, -1.0, 1.0)
    sign *= root_sign[comp] * sign[roots][comp]
    return sign, comp


def _transfer_signs(
    pts: np.ndarray,
    normals: np.ndarray,
    sub_pts: np.ndarray,
    oriented: np.ndarray,
    sub_comp: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Signs (n,) making each normal agree with its nearest oriented subset normals (the sum
    of the dot products with the 3 nearest), and the component of the nearest one."""
    n = len(pts)
    tree = cKDTree(sub_pts, copy_data=False)
    kk = min(_TRANSFER_K, len(sub_pts))
    sign = np.empty(n)
    comp = np.empty(n, dtype=np.int64)
    for start in range(0, n, _CHUNK):
        stop = min(n, start + _CHUNK)
        _, nbr = tree.query(pts[start:stop], k=kk, workers=-1)
        nbr = nbr.reshape(stop - start, kk)
        vote = np.einsum("mkj,mj->m", oriented[nbr], normals[start:stop], optimize=False)
        sign[start:stop] = np.where(vote < 0, -1.0, 1.0)
        comp[start:stop] = sub_comp[nbr[:, 0]]
    return sign, comp
