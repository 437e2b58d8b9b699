"""Mesh smoothing (seed 000 section 3, "smoothing"): Laplacian and Taubin, limited by a tolerance.

Each step moves every vertex towards the weighted mean of its neighbours,
``x <- x + f (W x - x)`` with ``W`` row-normalised (uniform or cotangent weights). Laplacian
smoothing uses ``f = lambda`` every step and shrinks the surface; Taubin's lambda/mu scheme
(G. Taubin, "A signal processing approach to fair surface design", SIGGRAPH 1995) alternates
``f = lambda > 0`` and ``f = mu < -lambda`` and keeps its volume.

Seed 000 asks for smoothing that does not change the measured shape: with ``max_deviation`` no
vertex ever ends farther than that from its original position (after every step displacements
longer than the tolerance are shortened onto it). Open3D's ``filter_smooth_laplacian`` and
``filter_smooth_taubin`` do the same iterations without a tolerance or boundary handling, so the
loop is hand-written with scipy sparse matrices (the tests compare it with Open3D's Taubin).

Boundary vertices of open meshes are smoothed along the boundary only (their neighbours on the
boundary), so borders do not pull inwards; ``fix_boundary=True`` keeps them still. Cotangent
weights come from the input mesh (fixed during the iterations) and are clipped at zero for
obtuse pairs, which keeps every step a convex combination.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.sparse as sp

from meshwright.core.checks import check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.topology import boundary_edges, require_edit_mesh, vertex_adjacency

__all__ = ["SmoothingReport", "smooth_mesh", "smoothing_weights"]


@dataclass(frozen=True, eq=False)
class SmoothingReport:
    """What :func:`smooth_mesh` did.

    Attributes:
        method: ``"laplacian"`` or ``"taubin"``.
        weights: ``"uniform"`` or ``"cotangent"``.
        iterations: steps run (a Taubin iteration is one lambda and one mu step).
        displacement: (n,) float64 distance of every vertex from its input position, mesh unit.
        n_clamped: vertices held at ``max_deviation`` at the end (0 without a tolerance).
        max_deviation: the tolerance used, mesh unit, or None.
    """

    method: str
    weights: str
    iterations: int
    displacement: np.ndarray
    n_clamped: int
    max_deviation: float | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        d = self.displacement
        return {
            "method": self.method,
            "weights": self.weights,
            "iterations": self.iterations,
            "max_displacement": float(d.max()) if d.size else 0.0,
            "rms_displacement": float(np.sqrt(np.mean(d * d))) if d.size else 0.0,
            "n_clamped": self.n_clamped,
            "max_deviation": self.max_deviation,
        }


def _cotangent_matrix(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    n = vertices.shape[0]
    tri = vertices[faces]
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j, o = k, (k + 1) % 3, (k + 2) % 3  # edge (i, j), opposite corner o
        a = tri[:, i] - tri[:, o]
        b = tri[:, j] - tri[:, o]
        cross = np.linalg.norm(np.cross(a, b), axis=1)
        dot = np.einsum("ij,ij->i", a, b, optimize=False)
        cot = np.divide(dot, cross, out=np.zeros_like(dot), where=cross > 0)
        rows += [faces[:, i], faces[:, j]]
        cols += [faces[:, j], faces[:, i]]
        vals += [0.5 * cot, 0.5 * cot]
    w = sp.coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    ).tocsr()
    w.data = np.maximum(w.data, 0.0)
    w.eliminate_zeros()
    return w


def smoothing_weights(
    mesh: Mesh,
    *,
    weights: Literal["uniform", "cotangent"] = "uniform",
    fix_boundary: bool = False,
) -> sp.csr_matrix:
    """The row-stochastic neighbour-averaging matrix ``W`` used by :func:`smooth_mesh`.

    Args:
        mesh: triangle mesh with n vertices.
        weights: ``"uniform"`` (every neighbour alike) or ``"cotangent"`` (clipped at zero).
        fix_boundary: rows of boundary vertices are the identity (they do not move); otherwise
            they average their boundary neighbours only.

    Returns:
        (n, n) ``scipy.sparse.csr_matrix`` float64, rows summing to 1 (identity rows for
        isolated vertices).
    """
    n = mesh.n_vertices
    faces = np.asarray(mesh.faces)
    if weights == "uniform":
        w = vertex_adjacency(faces, n)
    elif weights == "cotangent":
        w = _cotangent_matrix(np.asarray(mesh.vertices), faces)
    else:
        raise ValidationError(f"`weights` must be 'uniform' or 'cotangent', got {weights!r}")
    border = boundary_edges(faces)
    on_border = np.zeros(n, dtype=bool)
    on_border[border.ravel()] = True
    if border.size:
        w = (sp.diags((~on_border).astype(np.float64)) @ w).tocsr()
        w.eliminate_zeros()
        if not fix_boundary:
            bw = sp.coo_matrix(
                (np.ones(2 * border.shape[0]), (border.ravel(), border[:, ::-1].ravel())),
                shape=(n, n),
            ).tocsr()
            bw.data[:] = 1.0
            w = (w + bw).tocsr()
    sums = np.asarray(w.sum(axis=1)).ravel()
    alone = sums <= 0
    inv = np.divide(1.0, sums, out=np.zeros_like(sums), where=~alone)
    out: sp.csr_matrix = (sp.diags(inv) @ w + sp.diags(alone.astype(np.float64))).tocsr()
    return out


def smooth_mesh(
    mesh: Mesh,
    *,
    method: Literal["taubin", "laplacian"] = "taubin",
    iterations: int = 10,
    weights: Literal["uniform", "cotangent"] = "uniform",
    lambda_: float = 0.5,
    mu: float = -0.53,
    max_deviation: float | None = None,
    fix_boundary: bool = False,
) -> tuple[Mesh, SmoothingReport]:
    """Smooth the vertex positions, optionally never moving a vertex more than a tolerance.

    Args:
        mesh: edge-manifold triangle mesh; vertices (n, 3) float64 in the mesh unit.
        method: ``"taubin"`` (lambda/mu, no shrinkage) or ``"laplacian"`` (lambda only).
        iterations: number of iterations (>= 1); a Taubin iteration is a lambda and a mu step.
        weights: ``"uniform"`` or ``"cotangent"`` neighbour weights.
        lambda_: step factor in (0, 1].
        mu: Taubin's negative step factor, ``mu < -lambda_`` (ignored by Laplacian).
        max_deviation: largest allowed distance of a vertex from its input position, mesh unit
            (None: no limit).
        fix_boundary: keep boundary vertices still (otherwise they move along the boundary).

    Returns:
        (mesh, report): a new Mesh with the same faces, colours and attributes (stored vertex
        normals are recomputed) and a :class:`SmoothingReport`.

    Raises:
        ValidationError: empty mesh or bad parameters.
        DegenerateGeometryError: non-manifold edges.
    """
    require_edit_mesh(mesh.faces, operation="smooth_mesh")
    if method not in ("taubin", "laplacian"):
        raise ValidationError(f"`method` must be 'taubin' or 'laplacian', got {method!r}")
    if int(iterations) != iterations or iterations < 1:
        raise ValidationError(f"`iterations` must be an integer >= 1, got {iterations!r}")
    lam = check_positive(lambda_, "lambda_")
    if lam > 1:
        raise ValidationError(f"`lambda_` must be in (0, 1], got {lambda_!r}")
    if method == "taubin" and not (np.isfinite(mu) and mu < -lam):
        raise ValidationError(f"`mu` must be < -lambda_ = {-lam} for Taubin smoothing, got {mu!r}")
    tol = None if max_deviation is None else check_positive(max_deviation, "max_deviation")
    w = smoothing_weights(mesh, weights=weights, fix_boundary=fix_boundary)
    steps = [lam] if method == "laplacian" else [lam, float(mu)]
    x0 = np.asarray(mesh.vertices)
    x = x0.copy()
    n_clamped = 0
    for _ in range(int(iterations)):
        for f in steps:
            x = x + f * (w @ x - x)
            if tol is not None:
                d = x - x0
                length = np.linalg.norm(d, axis=1)
                over = length > tol
                n_clamped = int(np.count_nonzero(over))
                x[over] = x0[over] + d[over] * (tol / length[over])[:, None]
    out = mesh.replace(vertices=x)
    if mesh.vertex_normals is not None:
        out = out.replace(vertex_normals=out.replace(vertex_normals=None).computed_vertex_normals())
    report = SmoothingReport(
        method, weights, int(iterations), np.linalg.norm(x - x0, axis=1), n_clamped, tol
    )
    return out, report
