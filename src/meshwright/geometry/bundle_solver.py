"""The sparse normal equations of bundle adjustment, solved by Schur complement, in a
Levenberg-Marquardt loop with IRLS robust weights; and the covariance from the same system.

With the unknowns ordered as camera-side parameters (poses, intrinsics: ``c`` of them) then
points (``3 n``), the normal matrix ``N = J^T P J`` has the block form ``[[U, W], [W^T, V]]``
with ``V`` block-diagonal (3 x 3 per point). Then::

    S = U - W V^-1 W^T                      reduced camera system (dense c x c, Cholesky)
    S dc = -g_c + W V^-1 g_p,   dp_j = V_j^-1 (-g_p - W^T dc)_j       a (damped) step
    Q_cc = S^-1,   Q_jj = V_j^-1 + Y_j^T S^-1 Y_j  (Y = W V^-1)        cofactor matrices

so only ``S`` and the 3 x 3 point blocks are factored; the full ``(c + 3 n)`` square matrix is
never formed densely (the point blocks of ``Q`` are computed in column chunks of ``S^-1 Y``).

Why hand-written (measured on this 2-core machine, 20 cameras x 400 points, 16,000 residuals,
self-calibration of f, cx, cy, k1, k2): scipy's ``least_squares(method="trf")`` with a sparse
Jacobian solves each step iteratively with LSMR; with LSMR's default tolerances it stalls
(cost reductions of 1e-8 for 60+ evaluations, no convergence), with tight tolerances it
converges in 6 evaluations but spends ~260 LSMR iterations a step (1.7-7 s, most of it in BLAS
vector norms). The exact Schur step converges in as many iterations in a fraction of the time
(figures in ``benchmarks/bench_bundle.py``). scipy stays selectable (``solver="scipy_trf"``).

Robust losses are scipy's (``rho(z)`` of ``z = (r / f_scale)²``, cost ``0.5 f_scale² sum rho``);
each iteration solves the IRLS-weighted normal equations (weights ``rho'(z)``), which majorise
these concave losses, so accepted steps decrease the robust cost.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp

from meshwright.core.errors import DegenerateGeometryError

_CHUNK_ELEMENTS = 4_000_000


def robust_rho(z: np.ndarray, loss: str) -> tuple[np.ndarray, np.ndarray]:
    """``rho(z)`` and ``rho'(z)`` of scipy's losses for ``z = (r / f_scale)²``."""
    if loss == "huber":
        inlier = z <= 1.0
        sz = np.sqrt(np.maximum(z, 1.0))
        return np.where(inlier, z, 2.0 * sz - 1.0), np.where(inlier, 1.0, 1.0 / sz)
    if loss == "soft_l1":
        s = np.sqrt(1.0 + z)
        return 2.0 * (s - 1.0), 1.0 / s
    if loss == "cauchy":
        return np.log1p(z), 1.0 / (1.0 + z)
    return z, np.ones_like(z)


def point_blocks(N_pp: sp.spmatrix, n_points: int) -> np.ndarray:
    """(n, 3, 3) diagonal blocks of the block-diagonal point part of a normal matrix."""
    coo = sp.coo_matrix(N_pp)
    blocks = np.zeros((n_points, 3, 3))
    same = coo.row // 3 == coo.col // 3
    np.add.at(blocks, (coo.row[same] // 3, coo.row[same] % 3, coo.col[same] % 3), coo.data[same])
    return blocks


def _cholesky(S: np.ndarray) -> tuple[tuple[np.ndarray, bool], np.ndarray] | None:
    """Jacobi-scaled Cholesky factor of S and the scaling, or None if not positive definite."""
    diag = np.diag(S)
    if S.shape[0] and (np.any(~(diag > 0)) or not np.all(np.isfinite(S))):
        return None
    d = 1.0 / np.sqrt(diag)
    try:
        factor = scipy.linalg.cho_factor(
            S * d[:, None] * d[None, :], lower=True, check_finite=False
        )
    except np.linalg.LinAlgError:
        return None
    return factor, d


class SchurSystem:
    """The normal equations ``N = J^T J`` of a weighted Jacobian split by Schur complement.

    ``W`` is held dense when that is small (<= 2e7 entries) and at least 5 % full (rings of
    cameras that all see all points), so that ``W V^-1 W^T`` is one BLAS product; sparse
    otherwise (a large block with few cameras per point).

    Args:
        J: (rows, c + 3 n) weighted Jacobian, camera-side columns first, then points' x, y, z.
        n_camera_params: c.
    """

    def __init__(self, J: sp.spmatrix, n_camera_params: int) -> None:
        c = n_camera_params
        Jcsc = sp.csc_matrix(J)
        self.c = c
        self.n_points = (Jcsc.shape[1] - c) // 3
        Jc = Jcsc[:, :c].tocsr()
        Jp = Jcsc[:, c:].tocsr()
        self.U = (Jc.T @ Jc).toarray()
        W = sp.csr_matrix(Jc.T @ Jp)
        size = c * 3 * self.n_points
        self.dense = bool(size and size <= 20_000_000 and W.nnz >= 0.05 * size)
        self.W: sp.csr_matrix | np.ndarray = W.toarray() if self.dense else W
        self.V = point_blocks(Jp.T @ Jp, self.n_points)
        self.diag = np.concatenate([np.diag(self.U), np.einsum("nii->ni", self.V).ravel()])

    def _reduced(self, mu: float) -> tuple[np.ndarray, sp.csr_matrix | np.ndarray, np.ndarray]:
        """The reduced camera system S, ``Y = W V^-1`` and ``V^-1`` for damping ``mu``."""
        n, c = self.n_points, self.c
        V = self.V.copy()
        idx = np.arange(3)
        if mu:
            V[:, idx, idx] *= 1.0 + mu
        Vinv = np.linalg.inv(V) if n else np.zeros((0, 3, 3))
        U = self.U + mu * np.diag(np.diag(self.U)) if mu else self.U
        Y: sp.csr_matrix | np.ndarray
        if isinstance(self.W, np.ndarray):
            Wd = self.W.reshape(c, n, 3)
            Y = np.einsum("cnj,nji->cni", Wd, Vinv, optimize=False).reshape(c, 3 * n)
            S = U - Y @ self.W.T
        else:
            Vinv_sp = sp.bsr_matrix((Vinv, np.arange(n), np.arange(n + 1)), shape=(3 * n, 3 * n))
            Y = sp.csr_matrix(self.W @ Vinv_sp)
            S = U - (Y @ self.W.T).toarray()
        return 0.5 * (S + S.T), Y, Vinv

    def point_conditioning(self) -> np.ndarray:
        """(n,) float64 ``det(V_j) / trace(V_j)³``: near 0 for points not fixed by their rays."""
        if not self.n_points:
            return np.zeros(0)
        det = np.linalg.det(self.V)
        tr = np.einsum("nii->n", self.V)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.asarray(det / tr**3)

    def solve(self, g: np.ndarray, mu: float) -> np.ndarray | None:
        """The step ``dx`` of ``(N + mu diag(N)) dx = -g``; None if not positive definite."""
        c = self.c
        S, Y, Vinv = self._reduced(mu)
        gc, gp = g[:c], g[c:]
        if c:
            chol = _cholesky(S)
            if chol is None:
                return None
            factor, d = chol
            rhs = -gc + Y @ gp
            dc = d * scipy.linalg.cho_solve(factor, d * rhs, check_finite=False)
        else:
            dc = np.zeros(0)
        t = (-gp - self.W.T @ dc).reshape(-1, 3)
        dp = np.einsum("nij,nj->ni", Vinv, t, optimize=False).ravel()
        return np.concatenate([dc, dp])

    def covariance(self, labels: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Cofactor matrices ``Q_cc`` (c, c) and point blocks ``Q_jj`` (n, 3, 3) of ``N^-1``.

        Raises:
            DegenerateGeometryError: a point block or the reduced camera system is singular
                (datum defect or unobservable parameter; the message names the parameters).
        """
        weak = np.flatnonzero(~(self.point_conditioning() > 1e-12))
        if len(weak):
            raise DegenerateGeometryError(
                f"{len(weak)} points are not determined by their rays (e.g. unknown point "
                f"#{weak[0]}): each needs >= 2 rays with an intersection angle"
            )
        S, Y, Vinv = self._reduced(0.0)
        c = self.c
        if c == 0:
            return np.zeros((0, 0)), Vinv
        chol = _cholesky(S)
        inv_scaled = None
        if chol is not None:
            inv_scaled = scipy.linalg.cho_solve(chol[0], np.eye(c), check_finite=False)
        # S_s (unit diagonal, trace c) has cond <= c max(diag(S_s^-1)) <= c * cond
        if chol is None or inv_scaled is None or not np.max(np.diag(inv_scaled)) < 1e12:
            d = 1.0 / np.sqrt(np.maximum(np.abs(np.diag(S)), 1e-300))
            values, vectors = np.linalg.eigh(S * d[:, None] * d[None, :])
            null = vectors[:, 0]
            names = [labels[int(i)] for i in np.argsort(-np.abs(null))[:6] if abs(null[i]) > 0.1]
            raise DegenerateGeometryError(
                "the normal matrix is singular or near-singular (smallest scaled eigenvalue "
                f"{values[0]:.2e}): a datum defect or an unobservable parameter involving "
                f"{names}; hold these intrinsics, add control points or vary the geometry"
            )
        d = chol[1]
        Q_cc = inv_scaled * d[:, None] * d[None, :]
        Q_cc = 0.5 * (Q_cc + Q_cc.T)
        Q_pp = Vinv.copy()
        chunk = max(1, _CHUNK_ELEMENTS // (3 * c))
        Ycols = Y if isinstance(Y, np.ndarray) else Y.tocsc()
        for j0 in range(0, self.n_points, chunk):
            j1 = min(self.n_points, j0 + chunk)
            block = Ycols[:, 3 * j0 : 3 * j1]
            Yc = block if isinstance(block, np.ndarray) else block.toarray()
            Z = Q_cc @ Yc
            k = j1 - j0
            Q_pp[j0:j1] += np.einsum(
                "ika,ikb->kab", Yc.reshape(c, k, 3), Z.reshape(c, k, 3), optimize=False
            )
        return Q_cc, Q_pp


@dataclass(frozen=True)
class LMResult:
    """Outcome of :func:`levenberg_marquardt`."""

    x: np.ndarray
    nfev: int
    njev: int
    converged: bool
    message: str


def levenberg_marquardt(
    residuals: Callable[[np.ndarray], np.ndarray],
    jacobian: Callable[[np.ndarray], sp.spmatrix],
    x0: np.ndarray,
    n_camera_params: int,
    *,
    loss: str = "linear",
    f_scale: float = 1.0,
    max_nfev: int = 200,
    tol: float = 1e-10,
) -> LMResult:
    """Minimise ``0.5 f_scale² sum rho((r(x) / f_scale)²)`` by Levenberg-Marquardt.

    Args:
        residuals: x -> (rows,) residuals (may hold NaN where a point falls behind a camera:
            such a step is rejected).
        jacobian: x -> (rows, len(x)) sparse Jacobian, camera-side columns first.
        x0: (p,) start vector.
        n_camera_params: number of camera-side columns (the rest are points, 3 each).
        loss, f_scale: robust loss as in scipy's ``least_squares``.
        max_nfev: most residual evaluations.
        tol: stop when an accepted step lowers the cost by less than ``tol`` relatively, or
            moves every unknown by less than ``1e-3 sqrt(tol)`` of its a-priori precision
            ``1 / sqrt(N_ii)``.
    """
    x = np.array(x0, dtype=np.float64)
    r = residuals(x)
    nfev, njev = 1, 0

    def cost_of(res: np.ndarray) -> tuple[float, np.ndarray]:
        z = (res / f_scale) ** 2
        rho, drho = robust_rho(z, loss)
        return 0.5 * f_scale**2 * float(np.sum(rho)), drho

    cost, w = cost_of(r)
    if not np.isfinite(cost):
        return LMResult(x, nfev, njev, False, "the residuals are not finite at the start")
    mu, nu = 1e-8, 2.0
    step_tol = 1e-3 * np.sqrt(tol)
    while nfev < max_nfev:
        sw = np.sqrt(w)
        J = sp.csr_matrix(jacobian(x)).multiply(sw[:, None]).tocsr()
        njev += 1
        rw = r * sw
        g = np.asarray(J.T @ rw)
        system = SchurSystem(J, n_camera_params)
        scale = np.sqrt(np.maximum(system.diag, 1e-300))
        if np.max(np.abs(g) / scale, initial=0.0) < 1e-12 * max(np.sqrt(2 * cost), 1e-300):
            return LMResult(x, nfev, njev, True, "the gradient vanishes")
        while nfev < max_nfev:
            dx = system.solve(g, mu)
            if dx is None or not np.all(np.isfinite(dx)):
                mu, nu = mu * nu, nu * 2.0
                if mu > 1e12:
                    return LMResult(x, nfev, njev, False, "the normal matrix is singular")
                continue
            x_new = x + dx
            r_new = residuals(x_new)
            nfev += 1
            cost_new, w_new = cost_of(r_new)
            Jdx = J @ dx
            predicted = -(g @ dx) - 0.5 * float(Jdx @ Jdx)
            actual = cost - cost_new
            ratio = actual / predicted if predicted > 0 else -1.0
            if np.isfinite(cost_new) and actual > 0 and ratio > 0:
                small_step = np.max(np.abs(dx) * scale, initial=0.0) < step_tol
                small_gain = actual < tol * cost
                x, r, cost, w = x_new, r_new, cost_new, w_new
                mu *= max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
                nu = 2.0
                if small_step or small_gain:
                    return LMResult(x, nfev, njev, True, "converged")
                break
            if np.max(np.abs(dx) * scale, initial=0.0) < step_tol:
                return LMResult(x, nfev, njev, True, "converged (no further decrease)")
            mu, nu = mu * nu, nu * 2.0
    return LMResult(x, nfev, njev, False, f"no convergence in {max_nfev} evaluations")
