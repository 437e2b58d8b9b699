"""The batched Gauss-Markov kernel behind :func:`meshwright.geometry.intersection.intersect`.

A chunk holds nc points that all have k rays. Every per-ray quantity is a
``(component, ray, point)`` array, so that each step of the seed-000 iteration (design matrix,
normal equations ``A'A``, ``A'l``, ``v'v``, the 3x3 inverse by cofactors) is one numpy call over
the chunk. When all points of a chunk are seen by the same cameras, the cameras' constants are
``(component, ray, 1)`` arrays and broadcast. Work arrays come from a per-thread
:class:`Workspace`, so that the iteration allocates no large temporaries (fresh large arrays
are page-faulted in on every call and cost more than the arithmetic).

Hand-written: nothing in numpy, scipy or OpenCV solves millions of tiny least-squares problems
with their covariances; the formulas are the seed's (see the intersection module docstring).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

import numpy as np

from meshwright.core.camera import Camera

RAYS_PER_CHUNK = 65536  # rays per chunk: ~8 MB of work arrays, in the L3 cache


class IntersectionFlag(enum.IntFlag):
    """Why a point is not a good intersection (bits of ``IntersectionResult.flags``)."""

    TOO_FEW_RAYS = 1  #: fewer than ``min_rays`` usable rays: not solved (NaN)
    SMALL_ANGLE = 2  #: largest angle between its rays below ``min_angle_deg``
    BEHIND_CAMERA = 4  #: the solution lies behind (or in the plane of) an observing camera
    NOT_CONVERGED = 8  #: coordinate change still above ``tol`` after ``max_iter`` iterations
    SINGULAR = 16  #: normal equations singular (parallel rays): not solved (NaN)
    BAD_OBSERVATION = 32  #: an observation could not be undistorted and was dropped
    NO_BASELINE = 64  #: the point's cameras share one projection centre: depth undetermined


#: Relative tolerance of "the same place": projection centres closer than this times the
#: scene's scale (the largest of |centre| and |X|) share one centre; a point whose depth in
#: a camera is below it lies in that camera's plane.
SAME_PLACE = 1e-9


class Workspace:
    """Reusable work arrays by name (one workspace per thread)."""

    def __init__(self) -> None:
        self._buffers: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """An uninitialised C-contiguous float64 array of ``shape``, reusing ``name``'s memory."""
        size = int(np.prod(shape))
        buf = self._buffers.get(name)
        if buf is None or buf.size < size:
            buf = np.empty(size)
            self._buffers[name] = buf
        return buf[:size].reshape(shape)


def solve_sym3(
    M: np.ndarray, rhs: np.ndarray | None = None, out: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of (3, 3, n) symmetric matrices by cofactors.

    Returns:
        (inverse (3, 3, n), ok (n,) bool), or with ``rhs`` (3, n) the solution (3, n) instead of
        the inverse. Singular matrices (det < 1e-15 (trace / 3)³, or not finite) give NaN.
    """
    a, b, c, d, e, f = M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2]
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    scale = (a + d + f) / 3.0
    with np.errstate(invalid="ignore", over="ignore"):
        ok = np.isfinite(det) & (det > 1e-15 * scale * scale * scale)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_det = np.where(ok, 1.0 / det, np.nan)
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    if rhs is not None:
        r0, r1, r2 = rhs
        x = np.stack(
            [
                (c00 * r0 + c01 * r1 + c02 * r2) * inv_det,
                (c01 * r0 + c11 * r1 + c12 * r2) * inv_det,
                (c02 * r0 + c12 * r1 + c22 * r2) * inv_det,
            ]
        )
        return x, ok
    inv = np.empty((3, 3, len(det))) if out is None else out
    for (i, j), cof in zip(
        ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
        (c00, c01, c02, c11, c12, c22),
        strict=True,
    ):
        np.multiply(cof, inv_det, out=inv[i, j])
        if i != j:
            inv[j, i] = inv[i, j]
    return inv, ok


@dataclass(frozen=True)
class CameraTable:
    """Camera parameters as (component, camera) tables for gathering by camera index."""

    r: np.ndarray  # (9, C) world-to-camera rotations, row major
    t: np.ndarray  # (3, C)
    k: np.ndarray  # (5, C) fx, s, fy, cx, cy
    dist: np.ndarray  # (5, C) k1, k2, p1, p2, k3
    skew: bool

    @classmethod
    def of(cls, cameras: list[Camera]) -> CameraTable:
        K = np.array([c.K for c in cameras])
        return cls(
            r=np.array([c.R.ravel() for c in cameras]).T.copy(),
            t=np.array([c.t for c in cameras]).T.copy(),
            k=np.stack([K[:, 0, 0], K[:, 0, 1], K[:, 1, 1], K[:, 0, 2], K[:, 1, 2]]),
            dist=np.array([c.dist for c in cameras]).T.copy(),
            skew=bool(np.any(K[:, 0, 1] != 0)),
        )

    def take(self, table: np.ndarray, cams: np.ndarray) -> np.ndarray:
        """Rows of a (rows, C) table for the rays' cameras: (rows, k, 1) when ``cams`` is (k,)
        (the same cameras for every point), else (rows, k, nc). Gathered row by row: fancy
        indexing ``table[:, cams]`` puts the row axis innermost in memory, and every later
        einsum over such an array runs ~10x slower."""
        if cams.ndim == 1:
            return np.ascontiguousarray(table[:, cams])[:, :, None]
        return np.stack([row[cams] for row in table])


@dataclass(frozen=True)
class Problem:
    """Per-observation inputs (m,) of the solver and its options."""

    cameras: CameraTable
    uv: np.ndarray  # (m, 2) measured pixels
    x: np.ndarray  # (m,) undistorted normalised coordinates
    y: np.ndarray
    jac: np.ndarray | None  # (3, m) distortion Jacobian dxx, dxy, dyy (exact model), or None
    sw: np.ndarray | None  # (m,) square roots of the weights, or None for unit weights
    model: str
    tol: float
    max_iter: int
    min_angle_deg: float
    apriori: float | None


@dataclass
class Output:
    """Arrays the chunks write into (each chunk: its own points and observations)."""

    points: np.ndarray  # (n, 3)
    covariance: np.ndarray  # (n, 3, 3)
    covariance_apriori: np.ndarray | None
    sigma0: np.ndarray  # (n,)
    residuals: np.ndarray  # (m, 2)
    angle: np.ndarray  # (n,)
    flags: np.ndarray  # (n,) uint8
    iterations: np.ndarray  # (n,)


class RayChunk:
    """The k rays of nc points as (component, ray, point) constants, and the model."""

    def __init__(self, pb: Problem, ob: np.ndarray, cams: np.ndarray, ws: Workspace) -> None:
        k, nc = ob.shape
        self.k, self.nc, self.pb, self.ob, self.cams, self.ws = k, nc, pb, ob, cams, ws
        tab = pb.cameras
        self.x = x = np.take(pb.x, ob, out=ws.get("x", (k, nc)))
        self.y = y = np.take(pb.y, ob, out=ws.get("y", (k, nc)))
        self.r = r = tab.take(tab.r, cams)  # (9, k, nc | 1)
        self.t = t = tab.take(tab.t, cams)
        fx, s, fy = tab.take(tab.k[:3], cams)
        self.K = (fx, s, fy)
        self.sw = sw = None if pb.sw is None else pb.sw[ob]
        R0, R1, R2 = r[0:3], r[3:6], r[6:9]
        # Rows "n . X + e = p_z (x - x̂)" in normalised units, whitened to pixels by G below.
        n1, n2 = ws.get("n1", (3, k, nc)), ws.get("n2", (3, k, nc))
        np.multiply(x, R2, out=n1)
        n1 -= R0
        np.multiply(y, R2, out=n2)
        n2 -= R1
        e1, e2 = x * t[2] - t[0], y * t[2] - t[1]
        g01: Any
        g10: Any
        if pb.jac is not None and pb.model == "exact":
            dxx, dxy, dyy = (np.take(j, ob) for j in pb.jac)
            g00, g01, g10, g11 = fx * dxx + s * dxy, fx * dxy + s * dyy, fy * dxy, fy * dyy
        else:
            g00, g01, g10, g11 = fx, (s if tab.skew else None), None, fy
        if sw is not None:
            g00, g11 = g00 * sw, g11 * sw
            g01 = None if g01 is None else g01 * sw
            g10 = None if g10 is None else g10 * sw
        A, F = ws.get("A", (3, 2 * k, nc)), ws.get("F", (2 * k, nc))
        np.multiply(g00, n1, out=A[:, :k])
        np.multiply(g00, e1, out=F[:k])
        np.multiply(g11, n2, out=A[:, k:])
        np.multiply(g11, e2, out=F[k:])
        if g01 is not None or g10 is not None:
            tmp = ws.get("tmp", (3, k, nc))
            if g01 is not None:
                A[:, :k] += np.multiply(g01, n2, out=tmp)
                F[:k] += g01 * e2
            if g10 is not None:
                A[:, k:] += np.multiply(g10, n1, out=tmp)
                F[k:] += g10 * e1
        self.A, self.F = A, F
        if cams.ndim == 1:
            self.W2 = np.concatenate([R2, R2], axis=1)
        else:
            self.W2 = ws.get("W2", (3, 2 * k, nc))
            self.W2[:, :k] = R2
            self.W2[:, k:] = R2

    def start(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear triangulation (the seed's start value): least squares of the whitened
        algebraic rows ``A X + F = 0``; returns X (3, nc) and an ok mask."""
        M = np.einsum("ajn,bjn->abn", self.A, self.A, optimize=False)
        rhs = -np.einsum("ajn,jn->an", self.A, self.F, optimize=False)
        return solve_sym3(M, rhs)

    def evaluate(
        self, X: np.ndarray, jacobian: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """At the points X (3, nc): the residual rows l (2k, nc) (observed minus computed,
        weighted pixels), the design matrix A (3, 2k, nc) (None unless ``jacobian``) and the
        depths p_z (k, nc). The arrays are work buffers, valid until the next call."""
        if self.pb.model == "linearised":
            return self._evaluate_seed(X, jacobian)
        k, nc, ws = self.k, self.nc, self.ws
        pz = np.einsum("akn,an->kn", self.W2[:, :k], X, optimize=False, out=ws.get("pz", (k, nc)))
        pz += self.t[2]
        inv2 = ws.get("inv2", (2 * k, nc))
        with np.errstate(divide="ignore", invalid="ignore"):
            np.divide(1.0, pz, out=inv2[:k])
        inv2[k:] = inv2[:k]
        res = np.einsum("ajn,an->jn", self.A, X, optimize=False, out=ws.get("res", (2 * k, nc)))
        res += self.F
        res *= inv2
        if not jacobian:
            return res, None, pz
        J = np.multiply(res, self.W2, out=ws.get("J", (3, 2 * k, nc)))
        J -= self.A
        J *= inv2
        return res, J, pz

    def gradient(self, res: np.ndarray) -> np.ndarray:
        """``A'l`` (3, nc) for the residuals of the last :meth:`evaluate` (exact model),
        without forming A: the rows are ``A_j = (l_j W_j - a_j) / p_z``."""
        q = res * self.ws.get("inv2", res.shape)
        b = np.einsum("ajn,jn->an", self.W2, q * res, optimize=False)
        b -= np.einsum("ajn,jn->an", self.A, q, optimize=False)
        return b

    def _evaluate_seed(
        self, X: np.ndarray, jacobian: bool
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """Seed 000 literally: l = measured - projected, the distortion evaluated at the
        estimate; A = derivatives of the undistorted projection only."""
        r, t, tab = self.r, self.t, self.pb.cameras
        p = np.einsum("abkn,bn->akn", r.reshape(3, 3, *r.shape[1:]), X, optimize=False) + t
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / p[2]
        xh, yh = p[0] * inv, p[1] * inv
        k1, k2, p1, p2, k3 = tab.take(tab.dist, self.cams)
        cx, cy = tab.take(tab.k[3:], self.cams)
        r2 = xh * xh + yh * yh
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = xh * radial + 2.0 * p1 * xh * yh + p2 * (r2 + 2.0 * xh * xh)
        yd = yh * radial + p1 * (r2 + 2.0 * yh * yh) + 2.0 * p2 * xh * yh
        fx, s, fy = self.K
        uv = self.pb.uv[self.ob]
        res = np.concatenate([uv[..., 0] - (fx * xd + s * yd + cx), uv[..., 1] - (fy * yd + cy)])
        sw2 = None if self.sw is None else np.concatenate([self.sw, self.sw])
        if sw2 is not None:
            res *= sw2
        if not jacobian:
            return res, None, p[2]
        dx = (r[0:3] - xh * r[6:9]) * inv
        dy = (r[3:6] - yh * r[6:9]) * inv
        J = np.concatenate([fx * dx + s * dy, fy * dy], axis=1)
        if sw2 is not None:
            J *= sw2
        return res, J, p[2]

    def baseline(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nc,) largest distance of a ray's projection centre from the first ray's, and the
        scale it is compared with (the largest of |centre| and |X|), world unit."""
        r, t = self.r, self.t
        c = -np.stack([r[a] * t[0] + r[3 + a] * t[1] + r[6 + a] * t[2] for a in range(3)])
        spread = np.sqrt(np.einsum("akn,akn->kn", c - c[:, :1], c - c[:, :1])).max(axis=0)
        scale = np.sqrt(np.einsum("akn,akn->kn", c, c)).max(axis=0)
        with np.errstate(invalid="ignore"):
            size = np.sqrt(np.einsum("an,an->n", X, X))
        spread = np.broadcast_to(spread, (self.nc,))
        scale = np.fmax(np.broadcast_to(scale, (self.nc,)), size)
        return spread, scale

    def max_angle(self) -> np.ndarray:
        """(nc,) largest angle between two rays of each point, degrees, from the observed rays
        ``R^T (x, y, 1)``."""
        r = self.r
        d = np.multiply(self.x, r[0:3], out=self.ws.get("n1", (3, self.k, self.nc)))
        d += self.y * r[3:6]
        d += r[6:9]
        d /= np.sqrt(np.einsum("akn,akn->kn", d, d, optimize=False))
        cos_min = np.ones(self.nc)
        for i in range(self.k - 1):
            dots = np.einsum("akn,an->kn", d[:, i + 1 :], d[:, i], optimize=False)
            np.minimum(cos_min, dots.min(axis=0), out=cos_min)
        return np.degrees(np.arccos(np.clip(cos_min, -1.0, 1.0)))


def _scaled(target: np.ndarray, at: slice | np.ndarray, value: np.ndarray, factor: Any) -> None:
    """``target[at] = value * factor``, without a temporary when ``at`` is a slice."""
    if isinstance(at, slice):
        np.multiply(value, factor, out=target[at])
    else:
        target[at] = value * factor


def solve_chunk(
    pb: Problem, points: np.ndarray, ob: np.ndarray, cams: np.ndarray, out: Output, ws: Workspace
) -> None:
    """Intersect the points ``points`` (nc,) whose k rays are the observations ``ob`` (k, nc)
    from the cameras ``cams`` ((k,) for all points alike, or (k, nc)); write into ``out``.

    Seed 000 per point: x̂ = (A'A)^-1 A'l, X += x̂, until max |x̂| <= tol; then
    σ0² = v'v / (2k - 3) and Q = σ0² (A'A)^-1. While steps are large A'A is recomputed each
    iteration; once a step moves no point by more than 1e-7 of its coordinates, A'A (changing
    by less than that) is kept and only A'l is recomputed (the fixed point A'l = 0 is the same).
    ``points`` is sorted and unique.
    """
    flag = IntersectionFlag
    ch = RayChunk(pb, ob, cams, ws)
    k, nc = ch.k, len(points)
    X, ok = ch.start()
    flags = np.where(ok, 0, int(flag.SINGULAR)).astype(np.uint8)
    iters = np.zeros(nc, dtype=np.int64)
    done = ~ok
    ninv = ws.get("ninv", (3, 3, nc))
    ninv.fill(np.nan)
    N, Ni = ws.get("N", (3, 3, nc)), ws.get("Ni", (3, 3, nc))
    with np.errstate(invalid="ignore"):
        scale = np.abs(X).max(axis=0)
    threshold = pb.tol + 1e-13 * scale
    refresh = True
    for it in range(1, pb.max_iter + 1):
        if refresh or pb.model == "linearised":
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                res, J, _ = ch.evaluate(X)
            assert J is not None
            np.einsum("ajn,bjn->abn", J, J, optimize=False, out=N)
            b = np.einsum("ajn,jn->an", J, res, optimize=False)
            _, ok = solve_sym3(N, out=Ni)
        else:  # A'A (and its inverse) no longer changes: only A'l is recomputed
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                res, _, _ = ch.evaluate(X, jacobian=False)
                b = ch.gradient(res)
        dX = np.einsum("abn,bn->an", Ni, b, optimize=False)
        live = ~done
        if live.all():
            X += dX
            ninv[...] = Ni
        else:
            X += np.where(live, dX, 0.0)
            np.copyto(ninv, Ni, where=live)
        step = np.abs(dX).max(axis=0)
        with np.errstate(invalid="ignore"):
            bad = live & ~(ok & np.isfinite(step))
            conv = live & (step <= threshold)
            # Refresh A'A while a step moves a point by more than 1e-7 of its coordinates:
            # after that A'A changes by less than ~1e-7 relative and the step by far less.
            refresh = bool(np.any((step > 1e-7 * scale) & live & ~conv))
        flags[bad] |= int(flag.SINGULAR)
        iters[conv] = it
        done |= conv | bad
        if done.all():
            break
    flags[~done] |= int(flag.NOT_CONVERGED)
    iters[~done] = pb.max_iter
    singular = (flags & int(flag.SINGULAR)) != 0
    if singular.any():
        X[:, singular] = np.nan
        ninv[:, :, singular] = np.nan
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        res, _, pz = ch.evaluate(X, jacobian=False)
    # v'v at the converged point: the seed's v = A x̂ - l of the last iteration is -l there,
    # up to terms of order |x̂|² (below tol²)
    vv = np.einsum("jn,jn->n", res, res, optimize=False)
    spread, scale = ch.baseline(X)
    with np.errstate(invalid="ignore"):
        # behind a camera, or in its plane (at its centre: the rays of cameras that share a
        # centre all meet there)
        flags[(pz <= SAME_PLACE * scale).any(axis=0) & ~singular] |= int(flag.BEHIND_CAMERA)
        flags[spread <= SAME_PLACE * scale] |= int(flag.NO_BASELINE)
        angle = ch.max_angle()
        flags[angle < pb.min_angle_deg] |= int(flag.SMALL_ANGLE)
    if ch.sw is not None:
        res = res / np.concatenate([ch.sw, ch.sw])
    s0sq = np.where(singular, np.nan, np.maximum(vv, 0.0) / (2 * k - 3))
    cov = ninv.transpose(2, 0, 1)
    # ``points`` is sorted and unique: a contiguous run is written through a slice (faster)
    at = slice(int(points[0]), int(points[-1]) + 1) if points[-1] - points[0] == nc - 1 else points
    out.points[at] = X.T
    _scaled(out.covariance, at, cov, s0sq[:, None, None])
    if out.covariance_apriori is not None and pb.apriori is not None:
        _scaled(out.covariance_apriori, at, cov, pb.apriori**2)
    out.sigma0[at] = np.sqrt(s0sq)
    out.angle[at] = angle
    out.flags[at] |= flags
    out.iterations[at] = iters
    for j in range(k):
        row = ob[j]
        if row[-1] - row[0] == nc - 1 and np.all(np.diff(row) == 1):
            out.residuals[int(row[0]) : int(row[-1]) + 1] = -res[[j, k + j]].T
        else:
            out.residuals[row, 0] = -res[j]
            out.residuals[row, 1] = -res[k + j]
