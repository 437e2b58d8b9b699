"""Thin-plate support of a NURBS control net: the penalty that holds control points without data.

Control points whose basis lies where there is no data (the corners of a silhouette, a patch on
a tilted plane) are free in a plain least-squares fit: the bun000 grid's net went hundreds of
metres away. :func:`regularization` adds thin-plate rows on the control net
(:func:`thin_plate_operator`, the P-spline / thin-plate smoothing of surface-fitting libraries),
weighted by each control point's lack of data (:func:`net_coverage`) so that well-covered
regions are not biased. Used by the linear fit (:func:`meshwright.surface.nurbs.fit_bspline`)
and, with the same weights, by the Levenberg-Marquardt refinement
(:func:`meshwright.surface.nurbs_lm.optimize_nurbs`). Hand-written (sparse difference operators
and a Gauss-Legendre basis integral; no maintained library weights the penalty by coverage).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.sparse as sp

from meshwright.core.checks import check_array
from meshwright.core.errors import ValidationError
from meshwright.surface.bspline import basis_matrix, tensor_basis

__all__ = [
    "COVERAGE_POINTS",
    "COVERAGE_SHARE",
    "SUPPORT_SMOOTHING",
    "design_matrix",
    "net_coverage",
    "regularization",
    "thin_plate_operator",
]

# Default thin-plate weight where control points lack data (relative to the data term): enough
# to hold them (the bun000 grid's net stayed within 0.4 m of the 0.16 m bunny, against 570 m
# without), small enough to leave the surface its freedom at the data's border (Levenberg-
# Marquardt on that grid: RMS 0.81 mm, against 1.45 mm with a weight of 1).
SUPPORT_SMOOTHING = 0.01
# A coverage cell holding less than this share of the points expected there (from the u and v
# marginals, i.e. were u and v independent) counts as without data, in proportion.
COVERAGE_SHARE = 0.25
# Points expected per coverage cell (sets how finely the knot spans are divided).
COVERAGE_POINTS = 32


def design_matrix(surface_or_knots: tuple[np.ndarray, int, np.ndarray, int], uv: np.ndarray) -> Any:
    """Sparse (n, nu * nv) least-squares design matrix ``A[k, i * nv + j] = N_i(u_k) N_j(v_k)``
    of the knots ``(knots_u, p, knots_v, q)`` at the parameters ``uv`` (n, 2)."""
    ku, p, kv, q = surface_or_knots
    tb = tensor_basis(ku, p, kv, q, uv)
    n, k = tb.index.shape
    nc = (len(ku) - p - 1) * (len(kv) - q - 1)
    rows = np.repeat(np.arange(n), k)
    return sp.csr_array((tb.values.ravel(), (rows, tb.index.ravel())), shape=(n, nc))


def _differences(n: int, order: int) -> Any:
    if n <= order:
        return sp.csr_array((0, n))
    coef = [1.0, -1.0] if order == 1 else [1.0, -2.0, 1.0]
    return sp.diags_array(coef, offsets=list(range(order + 1)), shape=(n - order, n))


def thin_plate_operator(nu: int, nv: int) -> Any:
    """Sparse (rows, nu * nv) discrete thin-plate operator on a control net (flat ``i * nv + j``).

    Rows: second differences along u and v and ``sqrt(2)`` times the mixed difference, so
    ``|L P|²`` is the discrete bending energy ``P_uu² + 2 P_uv² + P_vv²`` (index units); its
    null space is the planes (affine functions of the indices).
    """
    eye_u, eye_v = sp.eye_array(nu), sp.eye_array(nv)
    return sp.vstack(
        [
            sp.kron(_differences(nu, 2), eye_v),
            math.sqrt(2.0) * sp.kron(_differences(nu, 1), _differences(nv, 1)),
            sp.kron(eye_u, _differences(nv, 2)),
        ]
    ).tocsr()


def _basis_mass(knots: np.ndarray, degree: int, edges: np.ndarray) -> np.ndarray:
    """(n, cells) share of each basis function's integral in each cell ``[edges[c], edges[c+1]]``
    (Gauss-Legendre with degree + 1 nodes: exact for the polynomial pieces)."""
    g, w = np.polynomial.legendre.leggauss(degree + 1)
    a, b = edges[:-1, None], edges[1:, None]
    x = ((a + b) / 2 + (b - a) / 2 * g).ravel()
    wt = ((b - a) / 2 * w).ravel()
    B = basis_matrix(knots, degree, np.clip(x, edges[0], edges[-1])).toarray()
    mass = (B * wt[:, None]).reshape(len(edges) - 1, degree + 1, -1).sum(axis=1).T
    total = mass.sum(axis=1, keepdims=True)
    return np.divide(mass, total, out=np.zeros_like(mass), where=total > 0)


def net_coverage(surface_or_knots: tuple[np.ndarray, int, np.ndarray, int], uv: Any) -> np.ndarray:
    """How far each control point is supported by data: (nu, nv) float64 in [0, 1].

    The knot spans are divided into cells holding about ``COVERAGE_POINTS`` points each on
    average; a cell counts as covered in proportion to its point count, up to
    ``COVERAGE_SHARE`` of the count expected there from the u and v marginals of the data.
    A control point's coverage is the share of its basis function's integral over covered
    cells: 1 where data lies everywhere under it, 0 where none does.

    Args:
        surface_or_knots: ``(knots_u, p, knots_v, q)``.
        uv: (n, 2) float64 data parameters inside the knot domain.
    """
    ku, p, kv, q = surface_or_knots
    uvk = check_array(uv, "uv", shape=(None, 2), dtype=np.float64)
    nu, nv = len(ku) - p - 1, len(kv) - q - 1
    bu, bv = np.unique(ku[p : nu + 1]), np.unique(kv[q : nv + 1])
    spans = (len(bu) - 1) * (len(bv) - 1)
    sub = int(np.clip(math.isqrt(max(1, len(uvk) // (COVERAGE_POINTS * spans))), 1, 8))

    def edges(breaks: np.ndarray) -> np.ndarray:
        parts = [
            np.linspace(breaks[k], breaks[k + 1], sub + 1)[:-1] for k in range(len(breaks) - 1)
        ]
        return np.concatenate([*parts, breaks[-1:]])

    eu, ev = edges(bu), edges(bv)
    counts, _, _ = np.histogram2d(uvk[:, 0], uvk[:, 1], bins=[eu, ev])
    n = counts.sum()
    if n == 0:
        return np.zeros((nu, nv))
    expected = np.outer(counts.sum(axis=1), counts.sum(axis=0)) / n
    rho = np.divide(
        counts, COVERAGE_SHARE * expected, out=np.zeros_like(counts), where=expected > 0
    ).clip(0.0, 1.0)
    cov = _basis_mass(ku, p, eu) @ rho @ _basis_mass(kv, q, ev).T
    return np.asarray(cov.clip(0.0, 1.0))


def regularization(
    surface_or_knots: tuple[np.ndarray, int, np.ndarray, int],
    uv: Any,
    *,
    smoothing: float = 0.0,
    support_smoothing: float = 0.0,
    design: Any = None,
) -> Any:
    """Weighted thin-plate rows ``R`` (sparse (rows, nu * nv)) for the penalty ``|R P|²``.

    Row ``r`` of :func:`thin_plate_operator` gets the weight ``sqrt(s (smoothing +
    support_smoothing * d_r))``: ``s`` is the mean data stiffness of a control point (the mean
    diagonal of ``AᵀA``, A the design matrix) over the largest diagonal of ``LᵀL``, so a
    weight of 1 makes a control point as stiff towards its neighbours as a typical one is
    towards the data, whatever the point count and unit; ``d_r`` is the mean over the row's
    control points of ``(1 - coverage)²`` (:func:`net_coverage`; squared, so that control
    points with most of their basis over data are hardly touched). With ``smoothing = 0`` the
    penalty acts only where data is missing: control points over well-covered parameter regions
    stay those of the plain least squares, the others follow their neighbours (the surface is
    continued as smoothly as possible instead of being left free).

    Returns:
        the sparse operator, or None when every weight is zero.
    """
    ku, p, kv, q = surface_or_knots
    nu, nv = len(ku) - p - 1, len(kv) - q - 1
    for name, value in (("smoothing", smoothing), ("support_smoothing", support_smoothing)):
        if not (math.isfinite(value) and value >= 0):
            raise ValidationError(f"`{name}` must be a finite number >= 0, got {value!r}")
    if smoothing == 0 and support_smoothing == 0:
        return None
    L = thin_plate_operator(nu, nv)
    if L.shape[0] == 0:
        return None
    A = design_matrix(surface_or_knots, uv) if design is None else design
    # per control point, rows of weight 1 add up to at most max diag(LᵀL) (20 inside the net)
    stiffness = float(np.asarray(A.multiply(A).sum(axis=0)).mean())
    stiffness /= float(np.asarray(L.multiply(L).sum(axis=0)).max())
    weight = np.full(L.shape[0], float(smoothing))
    if support_smoothing > 0:
        lack = (1.0 - net_coverage(surface_or_knots, uv).ravel()) ** 2
        weight += (
            support_smoothing * np.add.reduceat(lack[L.indices], L.indptr[:-1]) / np.diff(L.indptr)
        )
    keep = weight > 0
    if not keep.any():
        return None
    return (sp.diags_array(np.sqrt(stiffness * weight[keep])) @ L[keep]).tocsr()
