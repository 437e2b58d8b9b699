"""NURBS surface fitting (seed 004, section 4, eq. 9-15).

The surface class, evaluation, foot-point projection, sampling and JSON live in
:mod:`meshwright.surface.bspline` and are re-exported here; the whole fit from data is
:func:`meshwright.surface.nurbs_fit.fit_nurbs`. It has three steps:

1. **Parameterisation**: a grid ``(r, c, 3)`` (or a complete grid mesh of
   ``surface.grid_mesh``: ``grid_index`` + ``meta["grid_shape"]``) gets averaged chord-length
   parameters (Piegl & Tiller, The NURBS Book, alg. 9.3); an incomplete grid mesh its (row, col)
   scaled to [0, 1]²; any other cloud is projected onto its PCA plane, scaled to [0, 1]².
2. **Linear least squares** for the control points, weights 1 (a B-spline), knots by averaging
   (every span holds data, Piegl & Tiller eq. 9.68-9.69) or uniform; sparse normal equations
   solved by ``scipy.sparse.linalg.splu``.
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
   (one extra residual row per knot gap, ``x`` = gap minus a minimum gap). Weights stay positive
   by a hard bound (better conditioned than the seed's penalty), parameters inside the domain.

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
    "optimize_nurbs",
    "parameterize_grid",
    "parameterize_plane",
    "project_points",
    "read_surface_json",
    "sample_mesh",
    "surface_from_dict",
    "surface_from_json",
    "surface_residuals",
    "surface_to_dict",
    "surface_to_json",
    "write_surface_json",
]

# Seed 004, eq. 14: "alpha is a very large positive number (~1e10)".
KNOT_PENALTY = 1e10
# Relative regularisation tried when the plain least squares is singular (empty knot spans).
AUTO_SMOOTHING = 1e-6
# Share of the tangential Jacobian kept beside the normal one (see the module docstring).
TANGENT_WEIGHT = 0.1


# --------------------------------------------------------------------------- linear fit


def _design(surface_or_knots: tuple[np.ndarray, int, np.ndarray, int], uv: np.ndarray) -> Any:
    ku, p, kv, q = surface_or_knots
    tb = tensor_basis(ku, p, kv, q, uv)
    n, k = tb.index.shape
    nc = (len(ku) - p - 1) * (len(kv) - q - 1)
    rows = np.repeat(np.arange(n), k)
    return sp.csr_array((tb.values.ravel(), (rows, tb.index.ravel())), shape=(n, nc))


def _second_differences(nu: int, nv: int) -> Any:
    def d2(n: int) -> Any:
        if n < 3:
            return sp.csr_array((0, n))
        return sp.diags_array([1.0, -2.0, 1.0], offsets=[0, 1, 2], shape=(n - 2, n))

    return sp.vstack([sp.kron(d2(nu), sp.eye_array(nv)), sp.kron(sp.eye_array(nu), d2(nv))]).tocsr()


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
    unit: str | None = None,
) -> NurbsSurface:
    """Linear least-squares B-spline surface (weights 1) through points with given parameters.

    Minimises ``sum_k |S(u_k, v_k) - M_k|²`` (+ ``smoothing`` times the squared second
    differences of the control net, scaled by the mean diagonal of the normal matrix).

    Args:
        points: (n, 3) float64 data points M_k, in ``unit``.
        uv: (n, 2) float64 data parameters (u_k, v_k).
        degree: p or (p, q), each 1 .. MAX_DEGREE.
        n_control: control points per direction, nu or (nu, nv), each >= degree + 1.
        knots: ``"averaging"`` (data-driven, Piegl & Tiller 9.68), ``"uniform"`` (clamped on the
            parameter range) or a pair of knot vectors.
        smoothing: relative weight (>= 0, unitless) of the control-net regularisation.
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
    if not (math.isfinite(smoothing) and smoothing >= 0):
        raise ValidationError(f"`smoothing` must be a finite number >= 0, got {smoothing!r}")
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
    if smoothing > 0:
        L = _second_differences(nu, nv)
        N = (N + smoothing * float(N.diagonal().mean()) * (L.T @ L)).tocsc()
    try:
        lu = splu(N)
        ctrl = lu.solve(np.asarray(rhs))
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise DegenerateGeometryError(
            f"the least-squares system for the {nu} x {nv} control net is singular ({exc}): "
            "some knot spans hold no data; use fewer control points, 'averaging' knots or "
            "smoothing > 0"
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
    knot-ordering penalty rows of eq. 13-15."""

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
        if weights:  # W_00 stays fixed: scaling all weights leaves S unchanged (a gauge)
            parts.append(surface.weights.ravel()[1:])
            lo.append(np.full(self.nc - 1, -np.inf if weight_penalty else min_weight))
            hi.append(np.full(self.nc - 1, np.inf))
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

    def residuals(self, x: np.ndarray) -> np.ndarray:
        surface, tu, tv = self.unpack(x)
        uv, _ = self.feet(x)
        d = evaluate(surface, uv) - self.M  # full vector: near-normal at converged foot points
        return np.concatenate([d.ravel(), self._penalty(x, tu, tv)])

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
        if proj is None:
            return J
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
        return (block @ J).tocsr()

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
    min_weight: float = 1e-3,
    min_knot_gap: float = 1e-3,
    penalty: float = KNOT_PENALTY,
    weight_constraint: str = "bound",
    tolerance: float = 1e-10,
) -> NurbsOptimization:
    """Levenberg-Marquardt refinement of eq. 9 over control points, weights, knots and parameters.

    One bounded trust-region LM (scipy ``least_squares``, ``trf``, sparse Jacobian, ``lsmr``)
    over the control points, the weights (W_00 fixed: scaling all weights is a gauge) and the
    interior knots. With ``parameters`` every residual evaluation first corrects the data
    parameters to the foot points (:func:`project_points`, warm-started), and the Jacobian is
    projected mostly onto the surface normal there (``n nᵀ + 0.1 (I - n nᵀ)``): LM then
    minimises the orthogonal distances, converging much faster than alternating fits and
    corrections.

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
        min_weight: lower bound on every weight (> 0).
        min_knot_gap: knot gap below which the penalty acts (parameter units, > 0).
        penalty: alpha of eq. 14 (seed: ~1e10).
        weight_constraint: ``"bound"`` (hard lower bound ``min_weight``, default) or
            ``"penalty"`` (the seed's ``alpha R(w - min_weight)`` rows, unbounded weights).
        tolerance: relative tolerance on cost, step and gradient (scipy's ftol/xtol/gtol).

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
    dom = surface.domain
    if np.any(uvk < dom[:, 0] - 1e-12) or np.any(uvk > dom[:, 1] + 1e-12):
        raise ValidationError("`uv` must lie inside the surface's parameter domain")
    if weight_constraint not in ("bound", "penalty"):
        raise ValidationError(
            f"`weight_constraint` must be 'bound' or 'penalty', got {weight_constraint!r}"
        )
    if weights and surface.weights.min() < min_weight:
        raise ValidationError(f"the starting weights must be >= `min_weight` ({min_weight})")
    start_uv = np.clip(uvk, dom[:, 0], dom[:, 1])
    r0 = evaluate(surface, start_uv) - M
    history = [0.5 * float(np.sum(r0 * r0))]
    costs: list[float] = []

    def callback(intermediate_result: Any) -> None:
        costs.append(float(intermediate_result.cost))

    current, cur_uv, success, message, n_iter = surface, start_uv, False, "not run", 0
    for _ in range(max_rounds):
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
        )
        r1 = prob.residuals(prob.x0)
        before = 0.5 * float(r1 @ r1)
        history.append(before)
        costs.clear()
        with threadpool_limits(1, user_api="blas"):  # see the module docstring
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
        current, _, _ = prob.unpack(res.x)
        cur_uv = np.array(prob.feet(res.x)[0])
        success, message = bool(res.success), str(res.message)
        if not parameters or before - float(res.cost) <= 1e-3 * before:
            break
    final = np.array(cur_uv)
    return NurbsOptimization(current, frozen(final), tuple(history), n_iter, success, message)
