"""NURBS surface fitting (seed 004, section 4, eq. 9-15).

The surface class, evaluation, foot-point projection, sampling and JSON live in
:mod:`meshwright.surface.bspline` and are re-exported here; the whole fit from data is
:func:`meshwright.surface.nurbs_fit.fit_nurbs`. It has three steps:

1. **Parameterisation**: a grid ``(r, c, 3)`` (or a complete grid mesh of
   ``surface.grid_mesh``: ``grid_index`` + ``meta["grid_shape"]``) gets averaged chord-length
   parameters (Piegl & Tiller, The NURBS Book, alg. 9.3); an incomplete grid mesh its (row, col)
   scaled to [0, 1]²; any other cloud is projected onto its PCA plane, along the smallest
   rectangle around it there, scaled to [0, 1]².
2. **Linear least squares** for the control points, weights 1 (a B-spline), knots by averaging
   (every span holds data, Piegl & Tiller eq. 9.68-9.69) or uniform; sparse normal equations
   solved by ``scipy.sparse.linalg.splu``. Control points whose basis lies where there is no
   data (the corners of a silhouette, a patch on a tilted plane) are held by a thin-plate
   penalty on the control net (:func:`regularization`, the P-spline / thin-plate smoothing of
   surface-fitting libraries), weighted by each control point's lack of data
   (:func:`net_coverage`) so that well-covered regions are not biased; without it the bun000
   grid's net went hundreds of metres away.
3. **Levenberg-Marquardt** (``scipy.optimize.least_squares``, bounded ``trf``, sparse Jacobian,
   ``lsmr``) over eq. 9: control points D, weights W (W_00 fixed: a gauge) and interior knots T,
   with parameter correction inside every evaluation: each (u_k, v_k) moves to its foot point
   (vectorised Gauss-Newton) and the Jacobian rows are projected by ``n nᵀ + 0.1 (I - n nᵀ)``
   there. Pure tangent-distance minimisation (weight 0) let the surface slide and stalled at
   twice the noise on a weld-bead plate; 0.03-0.3 gave the same RMS; 1.0 (point distance only)
   converged slowly. A joint LM with two unknowns per point needed thousands of ``lsmr``
   iterations a step; alternating fits and corrections (Hoschek) converged linearly (NURBS arc:
   RMS 2e-3 R after 100 iterations, 4e-8 R here). Foot points are searched from fixed starting
   parameters in a round (deterministic residuals); up to ``max_rounds`` rounds. Jacobian:
   analytic for D and W, forward differences for the knots. As in the seed, knots stay ordered
   by the penalty of eq. 13-15, ``alpha R(x)``, ``R(x) = -x³`` for ``x <= 0``, ``alpha = 1e10``
   (one extra residual row per knot gap, ``x`` = gap minus a minimum gap). Weights stay in
   hard bounds (0.01 .. 100; better conditioned than the seed's penalty), parameters inside the
   domain; the thin-plate rows of step 2 (recomputed each round) hold the control points (and
   the weights) without data, and penalty rows keep the control points inside the data's
   bounding box grown by its size (hard bounds there slowed ``trf`` down).

LM runs with OpenBLAS limited to one thread (``threadpoolctl``): on this shared 2-core machine
its worker threads made the trust-region solves 10-25x slower. Residuals are the distances
``|S(u_k, v_k) - M_k|`` of eq. 9; after parameter correction, orthogonal distances.

Hand-written: parameterisations, knot placement, the sparse Jacobian and the penalty rows (no
maintained library fits NURBS so; geomdl's ``approximate_surface`` is a pure-Python B-spline
least squares on full grids, without weights, knots or LM).

CAD exchange: IGES/STEP are not written. geomdl exports json/obj/stl/off/vtk only, pythonocc is
not on PyPI, steputils is unmaintained; the maintained writer, ``cadquery-ocp`` (OpenCASCADE,
several hundred MB), is too heavy for one export. Control net, weights and knots go to JSON
(:func:`surface_to_json`), the shape to a sampled mesh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.optimize import least_squares
from scipy.sparse.linalg import splu
from threadpoolctl import threadpool_limits

from meshwright.core import progress
from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import (
    DegenerateGeometryError,
    TooFewPointsError,
    ValidationError,
)
from meshwright.surface.bspline import (
    JSON_FORMAT,
    NurbsSurface,
    averaging_knots,
    basis_matrix,
    check_degree,
    clamped_uniform_knots,
    evaluate,
    evaluate_derivatives,
    parameterize_grid,
    parameterize_plane,
    project_points,
    read_surface_json,
    sample_mesh,
    surface_from_dict,
    surface_from_json,
    surface_to_dict,
    surface_to_json,
    tensor_basis,
    write_surface_json,
)

__all__ = [
    "JSON_FORMAT",
    "NurbsOptimization",
    "fit_bspline",
    "net_coverage",
    "optimize_nurbs",
    "parameterize_grid",
    "parameterize_plane",
    "project_points",
    "read_surface_json",
    "regularization",
    "sample_mesh",
    "surface_from_dict",
    "surface_from_json",
    "surface_residuals",
    "surface_to_dict",
    "surface_to_json",
    "thin_plate_operator",
    "write_surface_json",
]

# Seed 004, eq. 14: "alpha is a very large positive number (~1e10)".
KNOT_PENALTY = 1e10
# Relative regularisation tried when the plain least squares is singular (empty knot spans).
AUTO_SMOOTHING = 1e-6
# Default thin-plate weight where control points lack data (relative to the data term): enough
# to hold them (the bun000 grid's net stayed within 0.4 m of the 0.16 m bunny, against 570 m
# without), small enough to leave the surface its freedom at the data's border (Levenberg-
# Marquardt on that grid: RMS 0.81 mm, against 1.45 mm with a weight of 1).
SUPPORT_SMOOTHING = 0.01
# Default bounds on the weights (W_00 = 1 is the gauge) and on the control points (the data's
# bounding box grown by this share of its largest side on every side).
MIN_WEIGHT = 1e-2
MAX_WEIGHT = 1e2
POINT_MARGIN = 1.0
# Share of the tangential Jacobian kept beside the normal one (see the module docstring).
TANGENT_WEIGHT = 0.1
# A coverage cell holding less than this share of the points expected there (from the u and v
# marginals, i.e. were u and v independent) counts as without data, in proportion.
COVERAGE_SHARE = 0.25
# Points expected per coverage cell (sets how finely the knot spans are divided).
COVERAGE_POINTS = 32


# --------------------------------------------------------------------------- linear fit


def _design(surface_or_knots: tuple[np.ndarray, int, np.ndarray, int], uv: np.ndarray) -> Any:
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
    A = _design(surface_or_knots, uv) if design is None else design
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


def _degrees(degree: int | tuple[int, int]) -> tuple[int, int]:
    if isinstance(degree, tuple | list):
        if len(degree) != 2:
            raise ValidationError(f"`degree` must be an int or a pair (p, q), got {degree!r}")
        return check_degree(degree[0], "degree"), check_degree(degree[1], "degree")
    p = check_degree(degree, "degree")
    return p, p


def _pair(value: int | tuple[int, int], name: str) -> tuple[int, int]:
    pair = tuple(value) if isinstance(value, tuple | list) else (value, value)
    if len(pair) != 2 or any(
        isinstance(v, bool) or not isinstance(v, int | np.integer) for v in pair
    ):
        raise ValidationError(f"`{name}` must be an int or a pair of ints, got {value!r}")
    return int(pair[0]), int(pair[1])


def fit_bspline(
    points: Any,
    uv: Any,
    *,
    degree: int | tuple[int, int] = 3,
    n_control: int | tuple[int, int] = 8,
    knots: str | tuple[Any, Any] = "averaging",
    smoothing: float = 0.0,
    support_smoothing: float = 0.0,
    unit: str | None = None,
) -> NurbsSurface:
    """Linear least-squares B-spline surface (weights 1) through points with given parameters.

    Minimises ``sum_k |S(u_k, v_k) - M_k|² + |R P|²``, ``R`` the weighted thin-plate rows of
    :func:`regularization`: ``smoothing`` everywhere and ``support_smoothing`` where the
    control points' basis functions lie over parameter regions without data (both relative to
    the mean diagonal of the normal matrix).

    Args:
        points: (n, 3) float64 data points M_k, in ``unit``.
        uv: (n, 2) float64 data parameters (u_k, v_k).
        degree: p or (p, q), each 1 .. MAX_DEGREE.
        n_control: control points per direction, nu or (nu, nv), each >= degree + 1.
        knots: ``"averaging"`` (data-driven, Piegl & Tiller 9.68), ``"uniform"`` (clamped on the
            parameter range) or a pair of knot vectors.
        smoothing: relative weight (>= 0, unitless) of the thin-plate penalty everywhere.
        support_smoothing: relative weight (>= 0, unitless) of the thin-plate penalty on the
            control points in proportion to their lack of data (:func:`net_coverage`); 1 makes
            a control point without data as stiff as a typical one with data.
        unit: length unit stored on the surface.

    Returns:
        the fitted :class:`NurbsSurface` (all weights 1).

    Raises:
        TooFewPointsError: fewer points than control points.
        DegenerateGeometryError: the system is singular (knot spans without data).
    """
    M = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    uvk = check_array(uv, "uv", shape=(len(M), 2), dtype=np.float64)
    p, q = _degrees(degree)
    nu, nv = _pair(n_control, "n_control")
    for n, d in ((nu, p), (nv, q)):
        if n < d + 1:
            raise ValidationError(f"degree {d} needs at least {d + 1} control points, got {n}")
    if len(M) < nu * nv:
        raise TooFewPointsError(
            f"a {nu} x {nv} control net needs at least {nu * nv} points, got {len(M)}"
        )
    for name, value in (("smoothing", smoothing), ("support_smoothing", support_smoothing)):
        if not (math.isfinite(value) and value >= 0):
            raise ValidationError(f"`{name}` must be a finite number >= 0, got {value!r}")
    if isinstance(knots, str):
        if knots == "averaging":
            ku, kv = averaging_knots(uvk[:, 0], nu, p), averaging_knots(uvk[:, 1], nv, q)
        elif knots == "uniform":
            lo, hi = uvk.min(axis=0), uvk.max(axis=0)
            if np.any(hi <= lo):
                raise DegenerateGeometryError("the parameters span no area (all u or v equal)")
            ku = lo[0] + (hi[0] - lo[0]) * clamped_uniform_knots(nu, p)
            kv = lo[1] + (hi[1] - lo[1]) * clamped_uniform_knots(nv, q)
        else:
            raise ValidationError(
                f"`knots` must be 'averaging', 'uniform' or a pair of vectors, got {knots!r}"
            )
    else:
        ku, kv = (np.asarray(k, dtype=np.float64) for k in knots)
    # validate the knots through a provisional surface (also checks the domain)
    NurbsSurface(np.zeros((nu, nv, 3)), np.ones((nu, nv)), ku, kv, p, q)
    A = _design((ku, p, kv, q), uvk)
    N = (A.T @ A).tocsc()
    rhs = A.T @ M
    R = regularization(
        (ku, p, kv, q), uvk, smoothing=smoothing, support_smoothing=support_smoothing, design=A
    )
    if R is not None:
        N = (N + R.T @ R).tocsc()
    try:
        lu = splu(N)
        ctrl = lu.solve(np.asarray(rhs))
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise DegenerateGeometryError(
            f"the least-squares system for the {nu} x {nv} control net is singular ({exc}): "
            "some knot spans hold no data; use fewer control points, 'averaging' knots, "
            "smoothing > 0 or support_smoothing > 0"
        ) from None
    if not np.all(np.isfinite(ctrl)):
        raise DegenerateGeometryError(
            "the least-squares system is numerically singular; use fewer control points"
        )
    return NurbsSurface(ctrl.reshape(nu, nv, 3), np.ones((nu, nv)), ku, kv, p, q, unit)


def surface_residuals(surface: NurbsSurface, points: Any, uv: Any) -> np.ndarray:
    """(n,) float64 distances ``|S(u_k, v_k) - M_k|`` (eq. 9), in the points' unit."""
    M = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    uvk = check_array(uv, "uv", shape=(len(M), 2), dtype=np.float64)
    return np.linalg.norm(evaluate(surface, uvk) - M, axis=1)


# --------------------------------------------------------------------------- Levenberg-Marquardt


@dataclass(frozen=True)
class NurbsOptimization:
    """Result of :func:`optimize_nurbs`.

    Attributes:
        surface: optimised surface. uv: (n, 2) float64 corrected parameters.
        history: cost ``0.5 * sum r²`` (unit²) at the starting parameters, after the first
            parameter correction, and after every LM iteration.
        n_iterations: LM iterations.
        success: whether the last LM call reported convergence. message: its status text.
    """

    surface: NurbsSurface
    uv: np.ndarray
    history: tuple[float, ...]
    n_iterations: int
    success: bool
    message: str


class _Problem:
    """Eq. 9 over control points, weights and interior knots (fixed data parameters), with the
    knot-ordering penalty rows of eq. 13-15 and the thin-plate rows of :func:`regularization`
    (on the control points, and on the weights times ``weight_length``)."""

    def __init__(
        self,
        surface: NurbsSurface,
        points: np.ndarray,
        uv: np.ndarray,
        *,
        weights: bool,
        parameters: bool,
        knots: bool,
        min_weight: float,
        min_knot_gap: float,
        penalty: float,
        weight_penalty: bool = False,
        max_weight: float = np.inf,
        reg: Any = None,
        weight_length: float = 1.0,
        point_bounds: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.s0, self.M, self.uv, self.uv_start = surface, points, uv, uv
        self.parameters = parameters
        self._cache: tuple[bytes, np.ndarray, np.ndarray | None] | None = None
        self.n = len(points)
        self.nu, self.nv = surface.shape
        self.nc = self.nu * self.nv
        self.p, self.q = surface.degree_u, surface.degree_v
        self.weights, self.knots = weights, knots
        self.gap, self.alpha, self.min_weight = min_knot_gap, penalty, min_weight
        self.weight_penalty = weights and weight_penalty
        self.dom = surface.domain
        iu = surface.knots_u[self.p + 1 : self.nu]
        iv = surface.knots_v[self.q + 1 : self.nv]
        self.n_ku, self.n_kv = (len(iu), len(iv)) if knots else (0, 0)
        parts: list[np.ndarray] = [surface.control_points.ravel()]
        lo: list[np.ndarray] = [np.full(3 * self.nc, -np.inf)]
        hi: list[np.ndarray] = [np.full(3 * self.nc, np.inf)]
        # a box around the data, as penalty rows (zero inside): hard bounds on the control
        # points slowed trf down (its scaling by the distance to the bounds), the NURBS arc
        # ended at 1e-6 R instead of 1e-7 R
        self.box = None
        if point_bounds is not None:
            beta = math.sqrt(len(points))  # leaving by d costs as much as all points moving by d
            box_lo, box_hi = (np.tile(b, self.nc) for b in point_bounds)
            self.box = (box_lo, box_hi, beta)
        if weights:  # W_00 stays fixed: scaling all weights leaves S unchanged (a gauge)
            parts.append(surface.weights.ravel()[1:])
            lo.append(np.full(self.nc - 1, -np.inf if weight_penalty else min_weight))
            hi.append(np.full(self.nc - 1, max_weight))
        for c, inner, count in ((0, iu, self.n_ku), (1, iv, self.n_kv)):
            if count:
                eps = 1e-9 * (self.dom[c, 1] - self.dom[c, 0])
                parts.append(inner)
                lo.append(np.full(count, self.dom[c, 0] + eps))
                hi.append(np.full(count, self.dom[c, 1] - eps))
        self.lower, self.upper = np.concatenate(lo), np.concatenate(hi)
        self.x0 = np.clip(np.concatenate(parts), self.lower, self.upper)
        self.off_w = 3 * self.nc
        self.off_k = self.off_w + (self.nc - 1 if weights else 0)
        self.n_kpen = (self.n_ku + 1 if self.n_ku else 0) + (self.n_kv + 1 if self.n_kv else 0)
        self.n_pen = self.n_kpen + (self.nc - 1 if self.weight_penalty else 0)
        self.reg, self.weight_length = reg, float(weight_length)
        self.reg_jac: Any = None
        if reg is not None:  # constant rows: (R ⊗ I3) on the control points, R on the weights
            blocks = [sp.kron(reg, sp.eye_array(3)).tocsr()]
            right = sp.csr_array((blocks[0].shape[0], len(self.x0) - 3 * self.nc))
            rows = [sp.hstack([blocks[0], right])]
            if weights:
                left = sp.csr_array((reg.shape[0], self.off_w))
                tail = sp.csr_array((reg.shape[0], len(self.x0) - self.off_k))
                wcols = sp.hstack([left, self.weight_length * reg[:, 1:], tail])
                rows.append(wcols)
            self.reg_jac = sp.vstack(rows).tocsr()

    def unpack(self, x: np.ndarray) -> tuple[NurbsSurface, np.ndarray, np.ndarray]:
        P = x[: 3 * self.nc].reshape(self.nu, self.nv, 3)
        W = (
            np.concatenate([self.s0.weights.ravel()[:1], x[self.off_w : self.off_k]]).reshape(
                self.nu, self.nv
            )
            if self.weights
            else None
        )
        if W is not None and self.weight_penalty:  # evaluated clipped; the penalty sees x
            W = np.maximum(W, 1e-12)
        ku, kv = self.s0.knots_u, self.s0.knots_v
        tu = x[self.off_k : self.off_k + self.n_ku]
        tv = x[self.off_k + self.n_ku : self.off_k + self.n_ku + self.n_kv]
        if self.n_ku:  # sorted for evaluation; the penalty sees the unsorted values
            ku = np.concatenate([ku[: self.p + 1], np.sort(tu), ku[self.nu :]])
        if self.n_kv:
            kv = np.concatenate([kv[: self.q + 1], np.sort(tv), kv[self.nv :]])
        surface = NurbsSurface(
            P, self.s0.weights if W is None else W, ku, kv, self.p, self.q, self.s0.unit
        )
        return surface, tu, tv

    def _gaps(self, inner: np.ndarray, c: int) -> np.ndarray:
        seq = np.concatenate([[self.dom[c, 0]], inner, [self.dom[c, 1]]])
        return np.diff(seq) - self.gap

    def _penalty(self, x: np.ndarray, tu: np.ndarray, tv: np.ndarray) -> np.ndarray:
        out = [np.zeros(0)]
        for inner, c in ((tu, 0), (tv, 1)):
            if len(inner):
                g = self._gaps(inner, c)
                out.append(self.alpha * np.where(g <= 0, -(g**3), 0.0))  # eq. 13-14
        if self.weight_penalty:  # the seed's penalty on the weights: alpha R(w - w_min)
            g = x[self.off_w : self.off_k] - self.min_weight
            out.append(self.alpha * np.where(g <= 0, -(g**3), 0.0))
        return np.concatenate(out)

    def feet(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Foot-point parameters at ``x`` (searched from the round's fixed start, so residuals are
        deterministic) and the (n, 3, 3) Jacobian projectors: ``n nᵀ`` where the foot point is
        inside the domain, identity on its border."""
        key = x.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1], self._cache[2]
        if not self.parameters:
            return self.uv, None
        surface, _, _ = self.unpack(x)
        uv, _ = project_points(surface, self.M, self.uv_start)
        self.uv = np.array(uv)
        _, Su, Sv = evaluate_derivatives(surface, self.uv)
        nrm = np.cross(Su, Sv)
        length = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.divide(nrm, length, out=np.zeros_like(nrm), where=length > 0)
        nn = nrm[:, :, None] * nrm[:, None, :]
        proj = nn + TANGENT_WEIGHT * (np.eye(3) - nn)
        dom = self.dom
        border = np.any((self.uv <= dom[:, 0]) | (self.uv >= dom[:, 1]), axis=1)
        border |= length[:, 0] == 0
        proj[border] = np.eye(3)
        self._cache = (key, self.uv, proj)
        return self.uv, proj

    def reg_residuals(self, x: np.ndarray) -> np.ndarray:
        """The thin-plate rows: ``R P`` (row-major, 3 a row) and ``weight_length R W``."""
        if self.reg is None:
            return np.zeros(0)
        out = [(self.reg @ x[: 3 * self.nc].reshape(self.nc, 3)).ravel()]
        if self.weights:
            W = np.concatenate([self.s0.weights.ravel()[:1], x[self.off_w : self.off_k]])
            out.append(self.weight_length * (self.reg @ W))
        return np.concatenate(out)

    def box_residuals(self, x: np.ndarray) -> np.ndarray:
        """``beta`` times how far each control point coordinate lies outside the box."""
        if self.box is None:
            return np.zeros(0)
        lo, hi, beta = self.box
        P = x[: 3 * self.nc]
        return beta * (np.maximum(P - hi, 0.0) + np.maximum(lo - P, 0.0))

    def _box_jacobian(self, x: np.ndarray) -> Any:
        lo, hi, beta = self.box  # type: ignore[misc]
        P = x[: 3 * self.nc]
        slope = beta * (np.greater(P, hi).astype(float) - np.less(P, lo).astype(float))
        cols = np.arange(3 * self.nc)
        return sp.csr_array((slope, (cols, cols)), shape=(3 * self.nc, len(x)))

    def residuals(self, x: np.ndarray) -> np.ndarray:
        surface, tu, tv = self.unpack(x)
        uv, _ = self.feet(x)
        d = evaluate(surface, uv) - self.M  # full vector: near-normal at converged foot points
        return np.concatenate(
            [d.ravel(), self._penalty(x, tu, tv), self.reg_residuals(x), self.box_residuals(x)]
        )

    def _extra_rows(self, x: np.ndarray) -> list[Any]:
        rows = [] if self.reg_jac is None else [self.reg_jac]
        if self.box is not None:
            rows.append(self._box_jacobian(x))
        return rows

    def jacobian(self, x: np.ndarray) -> Any:
        """Sparse (3n + penalties, variables) Jacobian: analytic for D and W, knots numeric."""
        surface, tu, tv = self.unpack(x)
        uv, proj = self.feet(x)
        tb = tensor_basis(surface.knots_u, self.p, surface.knots_v, self.q, uv)
        Pw = surface.homogeneous()
        H = np.einsum("nk,nkc->nc", tb.values, Pw[tb.index], optimize=False)
        Wsum = H[:, 3]
        S = H[:, :3] / Wsum[:, None]
        n, k = tb.index.shape
        rows = np.broadcast_to(3 * np.arange(n)[:, None, None] + np.arange(3), (n, k, 3))
        R = tb.values * Pw[tb.index, 3] / Wsum[:, None]  # rational basis (n, k)
        rr = [rows.ravel()]
        cc = [(3 * tb.index[:, :, None] + np.arange(3)).ravel()]
        vv = [np.broadcast_to(R[:, :, None], (n, k, 3)).ravel()]
        if self.weights:
            P = surface.control_points.reshape(-1, 3)
            dW = tb.values[:, :, None] * (P[tb.index] - S[:, None, :]) / Wsum[:, None, None]
            free = np.broadcast_to(tb.index[:, :, None] > 0, (n, k, 3)).ravel()
            rr.append(rows.ravel()[free])
            cc.append(
                np.broadcast_to(self.off_w - 1 + tb.index[:, :, None], (n, k, 3)).ravel()[free]
            )
            vv.append(dW.ravel()[free])
        if self.n_ku or self.n_kv:
            kr, kc, kv = self._knot_columns(x, S, tu, tv, uv)
            rr.append(kr)
            cc.append(kc)
            vv.append(kv)
        if self.weight_penalty:
            g = x[self.off_w : self.off_k] - self.min_weight
            rr.append(3 * n + self.n_kpen + np.arange(len(g)))
            cc.append(self.off_w + np.arange(len(g)))
            vv.append(np.where(g <= 0, -3.0 * self.alpha * g**2, 0.0))
        shape = (3 * n + self.n_pen, len(x))
        J = sp.csr_array(
            (np.concatenate(vv), (np.concatenate(rr), np.concatenate(cc))), shape=shape
        )
        extra = self._extra_rows(x)
        if proj is None:
            return sp.vstack([J, *extra]).tocsr() if extra else J
        # the foot point moves along the surface: only the projected change counts (Gauss-Newton
        # of the orthogonal distance, the envelope theorem)
        prow = np.broadcast_to(3 * np.arange(n)[:, None, None] + np.arange(3)[:, None], (n, 3, 3))
        pcol = np.broadcast_to(3 * np.arange(n)[:, None, None] + np.arange(3)[None, :], (n, 3, 3))
        pen = np.arange(3 * n, shape[0])
        block = sp.csr_array(
            (
                np.concatenate([proj.ravel(), np.ones(len(pen))]),
                (np.concatenate([prow.ravel(), pen]), np.concatenate([pcol.ravel(), pen])),
            ),
            shape=(shape[0], shape[0]),
        )
        return sp.vstack([block @ J, *extra]).tocsr() if extra else (block @ J).tocsr()

    def _knot_columns(
        self, x: np.ndarray, S: np.ndarray, tu: np.ndarray, tv: np.ndarray, uv: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """COO entries for the knot variables: forward differences of the data rows (only the
        points in the spans a knot touches change), analytic penalty rows (eq. 13-14)."""
        base = S.ravel()
        n_k = self.n_ku + self.n_kv
        rr: list[np.ndarray] = []
        cc: list[np.ndarray] = []
        vv: list[np.ndarray] = []
        for j in range(n_k):
            col = self.off_k + j
            c = 0 if j < self.n_ku else 1
            h = 1e-7 * (self.dom[c, 1] - self.dom[c, 0])
            step = -h if x[col] + h > self.upper[col] else h
            xj = x.copy()
            xj[col] += step
            surface, _, _ = self.unpack(xj)
            d = (evaluate(surface, uv).ravel() - base) / step
            nz = np.flatnonzero(d)
            rr.append(nz)
            cc.append(np.full(len(nz), col))
            vv.append(d[nz])
        row = 3 * self.n
        for inner, c, start in ((tu, 0, self.off_k), (tv, 1, self.off_k + self.n_ku)):
            if not len(inner):
                continue
            g = self._gaps(inner, c)
            dg = np.where(g <= 0, -3.0 * self.alpha * g**2, 0.0)  # d(alpha R(g)) / dg
            m = np.arange(len(g))  # gap m = t_(m+1) - t_m over [lo, inner..., hi]
            up, down = m < len(inner), m >= 1
            rr += [row + m[up], row + m[down]]
            cc += [start + m[up], start + m[down] - 1]
            vv += [dg[up], -dg[down]]
            row += len(g)
        return np.concatenate(rr), np.concatenate(cc), np.concatenate(vv)


def optimize_nurbs(
    surface: NurbsSurface,
    points: Any,
    uv: Any,
    *,
    weights: bool = True,
    parameters: bool = True,
    knots: bool = True,
    max_iterations: int = 50,
    max_rounds: int = 3,
    min_weight: float = MIN_WEIGHT,
    max_weight: float = MAX_WEIGHT,
    min_knot_gap: float = 1e-3,
    penalty: float = KNOT_PENALTY,
    weight_constraint: str = "bound",
    tolerance: float = 1e-10,
    smoothing: float = 0.0,
    support_smoothing: float = SUPPORT_SMOOTHING,
    point_margin: float | None = POINT_MARGIN,
) -> NurbsOptimization:
    """Levenberg-Marquardt refinement of eq. 9 over control points, weights, knots and parameters.

    One bounded trust-region LM (scipy ``least_squares``, ``trf``, sparse Jacobian, ``lsmr``)
    over the control points, the weights (W_00 fixed: scaling all weights is a gauge) and the
    interior knots. With ``parameters`` every residual evaluation first corrects the data
    parameters to the foot points (:func:`project_points`, warm-started), and the Jacobian is
    projected mostly onto the surface normal there (``n nᵀ + 0.1 (I - n nᵀ)``): LM then
    minimises the orthogonal distances, converging much faster than alternating fits and
    corrections.

    What keeps it inside the data's domain: the trust region of ``trf`` (its steps are bounded
    and accepted only when they lower the cost: the damping), the thin-plate rows of
    :func:`regularization` (recomputed on the points each round; the same objective as
    :func:`fit_bspline` with the same weights, so control points over parameter regions without
    data follow their neighbours instead of drifting), bounds on the weights
    (``min_weight .. max_weight``), on the knots (inside the domain, ordered by eq. 13-15), a
    penalty box on the control points (the data's bounding box grown by ``point_margin`` times
    its largest side), and parameters clipped to the domain.

    Args:
        surface: starting surface (usually from :func:`fit_bspline`).
        points: (n, 3) float64 data points, in the surface's unit.
        uv: (n, 2) float64 starting parameters inside ``surface.domain``.
        weights: optimise the weights W (kept >= ``min_weight``, unitless).
        parameters: correct the data parameters (u_k, v_k) (kept inside the domain).
        knots: optimise the interior knots, kept ordered by the penalty of eq. 13-15.
        max_iterations: at most this many residual evaluations a round (>= 1).
        max_rounds: LM runs, each restarting the foot-point search from the last foot points;
            stops early when a run lowers the cost by less than 0.1 %.
        min_weight, max_weight: bounds on every weight (0 < min_weight < 1 < max_weight).
        min_knot_gap: knot gap below which the penalty acts (parameter units, > 0).
        penalty: alpha of eq. 14 (seed: ~1e10).
        weight_constraint: ``"bound"`` (hard lower bound ``min_weight``, default) or
            ``"penalty"`` (the seed's ``alpha R(w - min_weight)`` rows, unbounded weights).
        tolerance: relative tolerance on cost, step and gradient (scipy's ftol/xtol/gtol).
        smoothing, support_smoothing: weights of the thin-plate rows (see
            :func:`regularization`; unitless, >= 0).
        point_margin: control points are kept inside the data's bounding box grown on every
            side by this share of its largest side, by penalty rows ``sqrt(n)`` times the
            distance outside (None: no box).

    Returns:
        :class:`NurbsOptimization` with the surface, corrected parameters and the cost history
        (the first entry is the cost at the starting parameters, before any correction).
    """
    M = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    uvk = check_array(uv, "uv", shape=(len(M), 2), dtype=np.float64)
    for name, count in (("max_iterations", max_iterations), ("max_rounds", max_rounds)):
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise ValidationError(f"`{name}` must be an int >= 1, got {count!r}")
    for name, value in (("min_weight", min_weight), ("min_knot_gap", min_knot_gap)):
        if not (math.isfinite(value) and value > 0):
            raise ValidationError(f"`{name}` must be a finite number > 0, got {value!r}")
    if not (min_weight < 1.0 < max_weight):
        raise ValidationError(
            f"the weight bounds must hold 1: min_weight {min_weight} < 1 < max_weight {max_weight}"
        )
    if point_margin is not None and not (math.isfinite(point_margin) and point_margin >= 0):
        raise ValidationError(f"`point_margin` must be a number >= 0 or None, got {point_margin!r}")
    dom = surface.domain
    if np.any(uvk < dom[:, 0] - 1e-12) or np.any(uvk > dom[:, 1] + 1e-12):
        raise ValidationError("`uv` must lie inside the surface's parameter domain")
    if weight_constraint not in ("bound", "penalty"):
        raise ValidationError(
            f"`weight_constraint` must be 'bound' or 'penalty', got {weight_constraint!r}"
        )
    if weights and (surface.weights.min() < min_weight or surface.weights.max() > max_weight):
        raise ValidationError(
            f"the starting weights must lie in `min_weight` .. `max_weight` ({min_weight} .. "
            f"{max_weight})"
        )
    start_uv = np.clip(uvk, dom[:, 0], dom[:, 1])
    lo_box, hi_box = M.min(axis=0), M.max(axis=0)
    size = float(np.max(hi_box - lo_box))
    bounds = (
        None
        if point_margin is None
        else (lo_box - point_margin * size, hi_box + point_margin * size)
    )
    weight_length = size / max(surface.shape)  # a weight change of 1 costs one net spacing
    history: list[float] = []
    costs: list[float] = []

    def callback(intermediate_result: Any) -> None:
        costs.append(float(intermediate_result.cost))

    current, cur_uv, success, message, n_iter = surface, start_uv, False, "not run", 0
    for round_ in range(max_rounds):
        reg = regularization(
            (current.knots_u, current.degree_u, current.knots_v, current.degree_v),
            cur_uv,
            smoothing=smoothing,
            support_smoothing=support_smoothing,
        )
        prob = _Problem(
            current,
            M,
            cur_uv,
            weights=weights,
            parameters=parameters,
            knots=knots,
            min_weight=min_weight,
            min_knot_gap=min_knot_gap,
            penalty=penalty,
            weight_penalty=weight_constraint == "penalty",
            max_weight=max_weight,
            reg=reg,
            weight_length=weight_length,
            point_bounds=bounds,
        )
        if round_ == 0:  # at the starting parameters, before any correction
            r0 = (evaluate(current, start_uv) - M).ravel()
            rr0 = np.concatenate([prob.reg_residuals(prob.x0), prob.box_residuals(prob.x0)])
            history.append(0.5 * float(r0 @ r0 + rr0 @ rr0))
        r1 = prob.residuals(prob.x0)
        before = 0.5 * float(r1 @ r1)
        history.append(before)
        costs.clear()
        stage = (
            f"Levenberg-Marquardt, round {round_ + 1} of at most {max_rounds} ({len(M):,} points)"
        )
        with progress.status(stage), threadpool_limits(1, user_api="blas"):  # see the docstring
            res = least_squares(
                prob.residuals,
                prob.x0,
                jac=prob.jacobian,
                bounds=(prob.lower, prob.upper),
                method="trf",
                tr_solver="lsmr",
                x_scale="jac",
                max_nfev=max_iterations,
                ftol=tolerance,
                xtol=tolerance,
                gtol=tolerance,
                callback=callback,
            )
        history.extend(costs)
        n_iter += len(costs)
        progress.debug(
            f"Levenberg-Marquardt round {round_ + 1}: cost {before:.6g} -> {float(res.cost):.6g} "
            f"in {len(costs)} iterations ({res.message})"
        )
        current, _, _ = prob.unpack(res.x)
        cur_uv = np.array(prob.feet(res.x)[0])
        success, message = bool(res.success), str(res.message)
        if not parameters or before - float(res.cost) <= 1e-3 * before:
            break
    final = np.array(cur_uv)
    return NurbsOptimization(current, frozen(final), tuple(history), n_iter, success, message)
