"""Levenberg-Marquardt refinement of a NURBS surface fit (seed 004, section 4, eq. 9-15).

**Levenberg-Marquardt** (``scipy.optimize.least_squares``, bounded ``trf``, sparse Jacobian,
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
domain; the thin-plate rows of the linear fit (:mod:`meshwright.surface.nurbs_support`,
recomputed each round) hold the control points (and the weights) without data, and penalty
rows keep the control points inside the data's bounding box grown by its size (hard bounds
there slowed ``trf`` down).

LM runs with OpenBLAS limited to one thread (``threadpoolctl``): on this shared 2-core machine
its worker threads made the trust-region solves 10-25x slower. Residuals are the distances
``|S(u_k, v_k) - M_k|`` of eq. 9; after parameter correction, orthogonal distances.

Hand-written: the sparse Jacobian and the penalty rows (no maintained library refines NURBS
so). The starting surface comes from the linear fit, :func:`meshwright.surface.nurbs.fit_bspline`;
the whole fit from data is :func:`meshwright.surface.nurbs_fit.fit_nurbs`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.optimize import least_squares
from threadpoolctl import threadpool_limits

from meshwright.core import progress
from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import ValidationError
from meshwright.surface.bspline import (
    NurbsSurface,
    evaluate,
    evaluate_derivatives,
    project_points,
    tensor_basis,
)
from meshwright.surface.nurbs_support import SUPPORT_SMOOTHING, regularization

__all__ = [
    "KNOT_PENALTY",
    "MAX_WEIGHT",
    "MIN_WEIGHT",
    "POINT_MARGIN",
    "TANGENT_WEIGHT",
    "NurbsOptimization",
    "optimize_nurbs",
]

# Seed 004, eq. 14: "alpha is a very large positive number (~1e10)".
KNOT_PENALTY = 1e10
# Default bounds on the weights (W_00 = 1 is the gauge) and on the control points (the data's
# bounding box grown by this share of its largest side on every side).
MIN_WEIGHT = 1e-2
MAX_WEIGHT = 1e2
POINT_MARGIN = 1.0
# Share of the tangential Jacobian kept beside the normal one (see the module docstring).
TANGENT_WEIGHT = 0.1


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
