"""B-spline knots and basis functions: knot checks and placement, basis values and first
derivatives, their row-wise tensor product.

The basis of the NURBS surfaces of :mod:`meshwright.surface.bspline` (seed 004, section 4,
eq. 6-8). The basis values come from :meth:`scipy.interpolate.BSpline.design_matrix` (sparse,
``p + 1`` non-zeros a row), never from Cox-de Boor loops in Python. Hand-written here, because
no library offers them on scipy's sparse basis: the first-derivative basis (the standard
recurrence ``N'_i,p = p/(t_i+p - t_i) N_i,p-1 - p/(t_i+p+1 - t_i+1) N_i+1,p-1``, vectorised on
the degree ``p - 1`` design matrix) and the row-wise tensor product of the two directions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import BSpline

from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import ValidationError

__all__ = [
    "MAX_DEGREE",
    "TensorBasis",
    "averaging_knots",
    "basis_functions",
    "basis_matrix",
    "check_degree",
    "check_knots",
    "clamped_uniform_knots",
    "tensor_basis",
]

# Highest supported degree in each direction (CAD systems stop at 7-11; 9 keeps the basis dense
# rows small and the design matrices well conditioned).
MAX_DEGREE = 9


def check_degree(degree: Any, name: str = "degree") -> int:
    """Check a spline degree: an integer in ``1 .. MAX_DEGREE``; return it as ``int``."""
    if isinstance(degree, bool) or not isinstance(degree, int | np.integer):
        raise ValidationError(f"`{name}` must be an integer 1..{MAX_DEGREE}, got {degree!r}")
    if not 1 <= int(degree) <= MAX_DEGREE:
        raise ValidationError(f"`{name}` must be in 1..{MAX_DEGREE}, got {int(degree)}")
    return int(degree)


def check_knots(knots: Any, degree: int, n_control: int, name: str = "knots") -> np.ndarray:
    """Validate a knot vector for ``n_control`` basis functions of degree ``degree``.

    Args:
        knots: (n_control + degree + 1,) float64, non-decreasing, finite (parameter units).
        degree: spline degree p (already checked).
        n_control: number of control points in this direction, >= p + 1.

    Returns:
        read-only (n_control + degree + 1,) float64 knots.

    Raises:
        ValidationError: wrong length, decreasing knots, an empty domain, or an interior knot
            repeated more than p times (the basis would be discontinuous there).
    """
    if n_control < degree + 1:
        raise ValidationError(
            f"degree {degree} needs at least {degree + 1} control points in a direction, "
            f"got {n_control}"
        )
    t = check_array(knots, name, shape=(n_control + degree + 1,), dtype=np.float64)
    if np.any(np.diff(t) < 0):
        raise ValidationError(f"`{name}` must be non-decreasing, got {t.tolist()}")
    lo, hi = t[degree], t[n_control]
    if not hi > lo:
        raise ValidationError(f"`{name}` gives an empty domain [{lo}, {hi}]")
    interior = t[degree + 1 : n_control]
    if interior.size:
        _, counts = np.unique(interior, return_counts=True)
        if counts.max() > degree:
            raise ValidationError(
                f"`{name}` repeats an interior knot {counts.max()} times; at most {degree} "
                "(the degree) keeps the surface continuous"
            )
    return t


def clamped_uniform_knots(n_control: int, degree: int) -> np.ndarray:
    """Clamped knot vector on [0, 1] with uniformly spaced interior knots.

    Args:
        n_control: number of control points n >= degree + 1.
        degree: spline degree p.

    Returns:
        (n + p + 1,) float64: p + 1 zeros, n - p - 1 uniform interior knots, p + 1 ones.

    Example:
        >>> clamped_uniform_knots(5, 2).tolist()
        [0.0, 0.0, 0.0, 0.3333333333333333, 0.6666666666666666, 1.0, 1.0, 1.0]
    """
    p = check_degree(degree)
    if n_control < p + 1:
        raise ValidationError(f"degree {p} needs at least {p + 1} control points, got {n_control}")
    inner = np.linspace(0.0, 1.0, n_control - p + 1)[1:-1]
    return np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)])


def averaging_knots(params: Any, n_control: int, degree: int) -> np.ndarray:
    """Clamped knots placed by the data parameters (Piegl & Tiller, The NURBS Book, eq. 9.68-9.69).

    Every knot span then holds data, so the least-squares system is non-singular (the
    Schoenberg-Whitney condition) whenever there are at least ``n_control`` distinct parameters.

    Args:
        params: (m,) float64 data parameters in [0, 1] (any order; duplicates allowed).
        n_control: number of control points n, 1 + degree <= n <= number of distinct params.
        degree: spline degree p.

    Returns:
        (n + p + 1,) float64 knots on [0, 1].
    """
    p = check_degree(degree)
    u = np.unique(check_array(params, "params", shape=(None,), dtype=np.float64))
    if n_control < p + 1:
        raise ValidationError(f"degree {p} needs at least {p + 1} control points, got {n_control}")
    if len(u) < n_control:
        raise ValidationError(
            f"{n_control} control points need at least {n_control} distinct parameters, "
            f"got {len(u)}"
        )
    m = len(u) - 1
    n = n_control - 1
    d = (m + 1) / (n - p + 1)
    j = np.arange(1, n - p + 1)
    i = np.floor(j * d).astype(np.int64)
    alpha = j * d - i
    inner = (1.0 - alpha) * u[i - 1] + alpha * u[i]
    return np.concatenate([np.full(p + 1, u[0]), inner, np.full(p + 1, u[-1])])


def _span_basis(knots: np.ndarray, degree: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, p + 1) values and (N,) first column index, from scipy's sparse design matrix."""
    B = BSpline.design_matrix(x, knots, degree)
    k1 = degree + 1
    if B.nnz != len(x) * k1:  # pragma: no cover - scipy always stores p + 1 entries a row
        raise ValidationError("unexpected sparsity pattern from scipy's design_matrix")
    return B.data.reshape(-1, k1), B.indices.reshape(-1, k1)[:, 0].astype(np.int64)


def _check_params(x: Any, knots: np.ndarray, degree: int, name: str) -> np.ndarray:
    xs = check_array(x, name, shape=(None,), dtype=np.float64)
    lo, hi = knots[degree], knots[len(knots) - degree - 1]
    if xs.size and (xs.min() < lo or xs.max() > hi):
        raise ValidationError(
            f"`{name}` must lie in the knot domain [{lo}, {hi}], got [{xs.min()}, {xs.max()}]"
        )
    return xs


def basis_functions(
    knots: Any, degree: int, x: Any, *, derivative: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Non-zero B-spline basis values (and first derivatives) at parameters ``x``.

    Args:
        knots: (n + p + 1,) float64 non-decreasing knot vector.
        degree: spline degree p (1 .. MAX_DEGREE).
        x: (N,) float64 parameters inside the domain ``[knots[p], knots[n]]``.
        derivative: also return dN/dx.

    Returns:
        ``(values, first, d_values)``: (N, p + 1) float64 basis values of the functions
        ``first[k] .. first[k] + p`` at ``x[k]``; (N,) int64 ``first``; (N, p + 1) float64
        derivatives (per parameter unit) or None.
    """
    p = check_degree(degree)
    t = check_array(knots, "knots", shape=(None,), dtype=np.float64)
    check_knots(t, p, len(t) - p - 1)
    xs = _check_params(x, t, p, "x")
    values, first = _span_basis(t, p, xs)
    if not derivative:
        return values, first, None
    # Degree p - 1 basis on t[1:-1]: its function m is N_(m+1),p-1 on t; in span s its non-zero
    # columns are s - p .. s - 1, i.e. the value row's columns shifted by one.
    low, first_low = _span_basis(t[1:-1], p - 1, xs)
    if not np.array_equal(first_low, first):  # pragma: no cover - same spans by construction
        raise ValidationError("inconsistent knot spans between degrees p and p - 1")
    j = first[:, None] + np.arange(p + 1)[None, :]  # global index of each value column
    den1 = t[j + p] - t[j]
    den2 = t[j + p + 1] - t[j + 1]
    c1 = np.divide(p, den1, out=np.zeros_like(den1), where=den1 > 0)
    c2 = np.divide(p, den2, out=np.zeros_like(den2), where=den2 > 0)
    d = np.zeros_like(values)
    d[:, 1:] += c1[:, 1:] * low
    d[:, :-1] -= c2[:, :-1] * low
    return values, first, d


def basis_matrix(knots: Any, degree: int, x: Any, *, derivative: int = 0) -> Any:
    """Sparse (N, n) basis matrix ``B[k, i] = N_i,p(x_k)`` (or its first derivative).

    Args:
        knots: (n + p + 1,) float64 knot vector. degree: p. x: (N,) float64 parameters.
        derivative: 0 for values, 1 for first derivatives.

    Returns:
        ``scipy.sparse.csr_array`` of shape (N, n), float64.
    """
    import scipy.sparse as sp

    if derivative not in (0, 1):
        raise ValidationError(f"`derivative` must be 0 or 1, got {derivative!r}")
    t = check_array(knots, "knots", shape=(None,), dtype=np.float64)
    values, first, d = basis_functions(t, degree, x, derivative=derivative == 1)
    data = values if d is None else d
    n, k1 = len(t) - degree - 1, data.shape[1]
    rows = np.repeat(np.arange(len(first)), k1)
    cols = (first[:, None] + np.arange(k1)).ravel()
    return sp.csr_array((data.ravel(), (rows, cols)), shape=(len(first), n))


@dataclass(frozen=True)
class TensorBasis:
    """Non-zero tensor-product basis terms at N parameter pairs (K = (p + 1)(q + 1) a point).

    Attributes:
        index: (N, K) int64 flat control point index ``i * nv + j``.
        values: (N, K) float64 ``N_i(u) N_j(v)``.
        du, dv: (N, K) float64 partial derivatives of ``values``, or None.
    """

    index: np.ndarray
    values: np.ndarray
    du: np.ndarray | None = None
    dv: np.ndarray | None = None


def tensor_basis(
    knots_u: Any,
    degree_u: int,
    knots_v: Any,
    degree_v: int,
    uv: Any,
    *,
    derivatives: bool = False,
) -> TensorBasis:
    """Row-wise tensor product of the u and v bases at the parameter pairs ``uv``.

    Args:
        knots_u, knots_v: knot vectors; degree_u, degree_v: degrees.
        uv: (N, 2) float64 parameter pairs inside the domain.
        derivatives: also return the u and v partial derivatives.

    Returns:
        :class:`TensorBasis`; flat indices use ``nv = len(knots_v) - degree_v - 1``.
    """
    pts = check_array(uv, "uv", shape=(None, 2), dtype=np.float64)
    bu, fu, dbu = basis_functions(knots_u, degree_u, pts[:, 0], derivative=derivatives)
    bv, fv, dbv = basis_functions(knots_v, degree_v, pts[:, 1], derivative=derivatives)
    nv = len(np.asarray(knots_v)) - degree_v - 1
    iu = fu[:, None] + np.arange(degree_u + 1)
    iv = fv[:, None] + np.arange(degree_v + 1)
    n = len(pts)
    index = (iu[:, :, None] * nv + iv[:, None, :]).reshape(n, -1)
    values = (bu[:, :, None] * bv[:, None, :]).reshape(n, -1)
    if not derivatives or dbu is None or dbv is None:
        return TensorBasis(frozen(index), frozen(values))
    du = (dbu[:, :, None] * bv[:, None, :]).reshape(n, -1)
    dv = (bu[:, :, None] * dbv[:, None, :]).reshape(n, -1)
    return TensorBasis(frozen(index), frozen(values), frozen(du), frozen(dv))
