"""RANSAC fits of plane, sphere, circle, line and cylinder, each refined by least squares.

The loop (hand-written: Open3D only has ``segment_plane``, and no library ships vectorised
minimal solvers for all five shapes) draws minimal samples in batches, solves every sample of a
batch at once with numpy, and scores the hypotheses with the MSAC cost
``Σ min(dist², threshold²)`` on a fixed random subset of at most ``score_points`` points (the
full cloud when smaller), which keeps a hypothesis cheap on clouds of millions of points. It stops
early once ``confidence`` says an all-inlier sample has been drawn. The best hypothesis's inliers
(all points within ``threshold``) are then refitted by the geometric least squares of
:mod:`meshwright.cloud.fitting`, the inliers re-selected by distance to that fit and refitted
once more.

Minimal samples: plane 3 points, sphere 4, circle 3 (circumcircle), line 2, cylinder 2 points
with their normals (axis = n1 × n2; normals are estimated by k-NN PCA when the cloud has none).

Fischler and Bolles (1981), doi:10.1145/358669.358692; MSAC: Torr and Zisserman (2000),
doi:10.1006/cviu.1999.0832. The default refinement (``refine='robust'``) first polishes the
best hypothesis by Cauchy-loss least squares (scipy) on a band of 3 thresholds, so the result
does not depend on which good sample won (on the gym-ball scan the plain inlier refit gave
radii 0.333-0.361 m over seeds, the robust one 0.3442 m for every seed).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.optimize import least_squares

from meshwright.cloud.fitting import (
    CircleFit,
    CylinderFit,
    FitResult,
    LineFit,
    PlaneFit,
    SphereFit,
    as_points,
    estimate_normals_pca,
    fit_circle,
    fit_cylinder,
    fit_line,
    fit_plane,
    fit_sphere,
)
from meshwright.core.checks import check_positive, frozen
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud

BATCH = 64

Solver = Callable[[np.ndarray, np.ndarray | None], tuple[np.ndarray, np.ndarray]]
Distance = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True, eq=False)
class RansacFit:
    """Outcome of a RANSAC fit.

    Attributes:
        fit: the least-squares result on the inliers (PlaneFit, SphereFit, ...); its residuals
            are those of the inliers only, in the order of ``np.flatnonzero(inliers)``.
        inliers: (n,) bool mask over the input points: the points ``fit`` was computed from,
            those within ``threshold`` of the previous model (after convergence: of ``fit``).
        threshold: float, the inlier distance (unit of the input).
        hypotheses: int, minimal samples drawn.
    """

    fit: FitResult
    inliers: np.ndarray
    threshold: float
    hypotheses: int

    @property
    def n_inliers(self) -> int:
        return int(np.count_nonzero(self.inliers))

    @property
    def inlier_ratio(self) -> float:
        return self.n_inliers / max(len(self.inliers), 1)


# ----------------------------------------------------------------------------------------------
# minimal solvers: (k, m, 3) samples -> (k, p) parameters and (k,) validity


def _norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def _plane_solver(s: np.ndarray, _: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    n = np.cross(s[:, 1] - s[:, 0], s[:, 2] - s[:, 0])
    ln = _norm(n)
    ok = ln > 1e-12 * np.maximum(_norm(s[:, 1] - s[:, 0]) ** 2, 1e-300)
    n = n / np.where(ok, ln, 1.0)[:, None]
    return np.column_stack([n, np.einsum("ki,ki->k", n, s[:, 0])]), ok


def _plane_signed(h: np.ndarray, p: np.ndarray) -> np.ndarray:
    return h[:, :3] @ p.T - h[:, 3:4]


def _plane_dist(h: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.abs(_plane_signed(h, p))


def _sphere_solver(s: np.ndarray, _: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    A = 2 * (s[:, 1:] - s[:, :1])
    b = (
        np.einsum("kmi,kmi->km", s[:, 1:], s[:, 1:])
        - np.einsum("ki,ki->k", s[:, 0], s[:, 0])[:, None]
    )
    scale = np.max(np.abs(A), axis=(1, 2)) + 1e-300
    det = np.linalg.det(A / scale[:, None, None])
    ok = np.abs(det) > 1e-9
    A[~ok] = np.eye(3)
    c = np.linalg.solve(A, b[..., None])[..., 0]
    r = _norm(s[:, 0] - c)
    return np.column_stack([c, r]), ok & np.isfinite(r)


def _sphere_signed(h: np.ndarray, p: np.ndarray) -> np.ndarray:
    d2 = (
        np.einsum("si,si->s", p, p)[None]
        - 2 * h[:, :3] @ p.T
        + np.einsum("ki,ki->k", h[:, :3], h[:, :3])[:, None]
    )
    return np.sqrt(np.clip(d2, 0, None)) - h[:, 3:4]


def _sphere_dist(h: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.abs(_sphere_signed(h, p))


def _line_solver(s: np.ndarray, _: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    d = s[:, 1] - s[:, 0]
    ln = _norm(d)
    ok = ln > 0
    return np.column_stack([s[:, 0], d / np.where(ok, ln, 1.0)[:, None]]), ok


def _line_dist(h: np.ndarray, p: np.ndarray) -> np.ndarray:
    q = p[None] - h[:, None, :3]
    t = np.einsum("ksi,ki->ks", q, h[:, 3:6])
    return np.sqrt(np.clip(np.einsum("ksi,ksi->ks", q, q) - t**2, 0, None))


def _circle_solver(s: np.ndarray, _: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    a, b = s[:, 1] - s[:, 0], s[:, 2] - s[:, 0]
    axb = np.cross(a, b)
    l2 = np.einsum("ki,ki->k", axb, axb)
    ok = l2 > 1e-12 * (np.einsum("ki,ki->k", a, a) * np.einsum("ki,ki->k", b, b) + 1e-300)
    l2 = np.where(ok, l2, 1.0)
    num = np.einsum("ki,ki->k", a, a)[:, None] * np.cross(b, axb) + np.einsum("ki,ki->k", b, b)[
        :, None
    ] * np.cross(axb, a)
    c = s[:, 0] + num / (2 * l2[:, None])
    n = axb / np.sqrt(l2)[:, None]
    return np.column_stack([c, n, _norm(s[:, 0] - c)]), ok


def _circle_dist(h: np.ndarray, p: np.ndarray) -> np.ndarray:
    q = p[None] - h[:, None, :3]
    z = np.einsum("ksi,ki->ks", q, h[:, 3:6])
    rho = np.sqrt(np.clip(np.einsum("ksi,ksi->ks", q, q) - z**2, 0, None))
    return np.hypot(z, rho - h[:, 6:7])


def _cylinder_solver(s: np.ndarray, nrm: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    assert nrm is not None
    d = np.cross(nrm[:, 0], nrm[:, 1])
    ld = _norm(d)
    ok = ld > 1e-3
    d = d / np.where(ok, ld, 1.0)[:, None]

    def perp(v: np.ndarray) -> np.ndarray:
        return v - np.einsum("ki,ki->k", v, d)[:, None] * d

    p1, p2 = perp(s[:, 0]), perp(s[:, 1])
    n1, n2 = perp(nrm[:, 0]), perp(nrm[:, 1])
    # p1 + u n1 = p2 + w n2 in the plane orthogonal to d: 2x2 normal equations
    a11 = np.einsum("ki,ki->k", n1, n1)
    a12 = -np.einsum("ki,ki->k", n1, n2)
    a22 = np.einsum("ki,ki->k", n2, n2)
    rhs = p2 - p1
    b1 = np.einsum("ki,ki->k", n1, rhs)
    b2 = -np.einsum("ki,ki->k", n2, rhs)
    det = a11 * a22 - a12**2
    ok &= np.abs(det) > 1e-9
    det = np.where(ok, det, 1.0)
    u = (a22 * b1 - a12 * b2) / det
    w = (a11 * b2 - a12 * b1) / det
    c1, c2 = p1 + u[:, None] * n1, p2 + w[:, None] * n2
    c = (c1 + c2) / 2
    r = (_norm(p1 - c) + _norm(p2 - c)) / 2
    return np.column_stack([c, d, r]), ok & np.isfinite(r)


def _cylinder_signed(h: np.ndarray, p: np.ndarray) -> np.ndarray:
    return _line_dist(h[:, :6], p) - h[:, 6:7]


def _cylinder_dist(h: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.abs(_cylinder_signed(h, p))


# signed residuals (smooth where the model is) for the robust refinement, and the slice of
# each parameter vector that is a unit direction
SIGNED: dict[str, Distance] = {
    "plane": _plane_signed,
    "sphere": _sphere_signed,
    "circle": _circle_dist,
    "line": _line_dist,
    "cylinder": _cylinder_signed,
}
UNIT_SLICE: dict[str, slice | None] = {
    "plane": slice(0, 3),
    "sphere": None,
    "circle": slice(3, 6),
    "line": slice(3, 6),
    "cylinder": slice(3, 6),
}


def _normalised(h: np.ndarray, shape: str) -> np.ndarray:
    sl = UNIT_SLICE[shape]
    if sl is None:
        return h
    out = h.copy()
    out[sl] /= np.linalg.norm(out[sl])
    return out


def robust_refine(
    pts: np.ndarray, h: np.ndarray, shape: str, threshold: float, *, rounds: int = 10
) -> np.ndarray:
    """Refine hypothesis ``h`` (p,) by Cauchy-loss geometric least squares (scale
    ``threshold / 2``) on the points within ``3 threshold``, re-selecting the band each round.

    Unlike a refit on the hard inlier set, this converges to the same model from any good
    hypothesis: a threshold below ~2 sigma of the noise otherwise biases the refit towards the
    hypothesis that selected the points.
    """
    signed = SIGNED[shape]
    h = _normalised(np.asarray(h, dtype=np.float64), shape)
    scale = float(np.ptp(pts, axis=0).max())
    for _ in range(rounds):
        band = pts[np.abs(signed(h[None], pts)[0]) < 3 * threshold]
        if len(band) <= len(h):
            break

        def fun(y: np.ndarray, band: np.ndarray = band) -> np.ndarray:
            return signed(_normalised(y, shape)[None], band)[0]

        y = _normalised(
            least_squares(fun, h, loss="cauchy", f_scale=threshold / 2, max_nfev=200).x, shape
        )
        done = np.allclose(y, h, rtol=0, atol=1e-9 * scale + 1e-12)
        h = y
        if done:
            break
    return h


def _fit_params(fit: FitResult) -> np.ndarray:
    """(p,) parameters of a least-squares result in the solver layout of its shape."""
    if isinstance(fit, PlaneFit):
        return np.r_[fit.normal, fit.offset]
    if isinstance(fit, SphereFit):
        return np.r_[fit.center, fit.radius]
    if isinstance(fit, LineFit):
        return np.r_[fit.point, fit.direction]
    if isinstance(fit, CircleFit):
        return np.r_[fit.center, fit.normal, fit.radius]
    assert isinstance(fit, CylinderFit)
    return np.r_[fit.point, fit.axis, fit.radius]


# ----------------------------------------------------------------------------------------------
# the loop


def _ransac(
    cloud: PointCloud | Any,
    threshold: float,
    *,
    shape: str,
    m: int,
    solver: Solver,
    distance: Distance,
    refit: Callable[[np.ndarray, np.ndarray], FitResult],
    iterations: int,
    seed: int | None,
    confidence: float,
    score_points: int,
    radius_range: tuple[float, float] | None = None,
    normals: np.ndarray | None = None,
    refine: str = "robust",
) -> RansacFit:
    pts = as_points(cloud)
    t = check_positive(threshold, "threshold")
    if iterations < 1:
        raise ValidationError(f"`iterations` must be >= 1, got {iterations}")
    if not 0 < confidence < 1:
        raise ValidationError(f"`confidence` must be in (0, 1), got {confidence}")
    if refine not in ("robust", "inliers"):
        raise ValidationError(f"`refine` must be 'robust' or 'inliers', got {refine!r}")
    need = max(m, {"plane": 3, "sphere": 5, "circle": 4, "line": 3, "cylinder": 6}[shape])
    if len(pts) < need:
        raise TooFewPointsError(
            f"a RANSAC {shape} fit needs at least {need} points, got {len(pts)}"
        )
    if float(np.ptp(pts, axis=0).max()) == 0.0:
        raise DegenerateGeometryError(f"all {len(pts)} points are identical: no {shape} fits them")
    rng = np.random.default_rng(seed)
    n = len(pts)
    score_idx = rng.choice(n, score_points, replace=False) if n > score_points else np.arange(n)
    sub = pts[score_idx]
    best_cost, best_h, drawn, needed = np.inf, None, 0, float(iterations)
    log_fail = np.log(1 - confidence)
    while drawn < min(iterations, needed):
        k = int(min(BATCH, iterations - drawn))
        idx = rng.integers(0, n, size=(k, m))
        drawn += k
        h, ok = solver(pts[idx], None if normals is None else normals[idx])
        if radius_range is not None:
            ok &= (h[:, -1] >= radius_range[0]) & (h[:, -1] <= radius_range[1])
        if not ok.any():
            continue
        h = h[ok]
        dist = distance(h, sub)
        cost = np.minimum(dist, t) ** 2
        cost = cost.sum(axis=1)
        j = int(np.argmin(cost))
        if cost[j] < best_cost:
            best_cost, best_h = float(cost[j]), h[j]
            w = float(np.mean(dist[j] < t))
            if w >= 1.0:
                needed = 0.0
            elif w > 0:
                needed = log_fail / np.log(1 - w**m)
    if best_h is None:
        raise DegenerateGeometryError(
            f"no valid {shape} hypothesis in {drawn} samples: the points are degenerate for a "
            f"{shape}" + (f" or no {shape} has a radius in {radius_range}" if radius_range else "")
        )
    if refine == "robust":
        best_h = robust_refine(pts, best_h, shape, t)
    inliers = distance(best_h[None], pts)[0] < t
    h_cur, fit, fit_mask = best_h, None, inliers
    for _ in range(1 if refine == "robust" else 3):
        if inliers.sum() < need:
            raise DegenerateGeometryError(
                f"only {int(inliers.sum())} points lie within threshold {t:g} of the best "
                f"{shape}: raise `threshold` (unit of the input) or check the data"
            )
        fit, fit_mask = refit(pts[inliers], h_cur), inliers
        h_cur = _fit_params(fit)
        new = distance(h_cur[None], pts)[0] < t
        if np.array_equal(new, inliers):
            break
        inliers = new
    assert fit is not None
    return RansacFit(fit, frozen(fit_mask), t, drawn)


_DOC_ARGS = """
    Args:
        cloud: ``PointCloud`` or (n, 3) float64 points, any length unit.
        threshold: inlier distance, unit of the input (> 0); about 2-3 times the noise.
        iterations: most minimal samples drawn (count).
        seed: random seed (int, default 0: reproducible samples), or None for fresh entropy.
        confidence: stop early once an all-inlier sample was drawn with this probability.
        score_points: hypotheses are scored on a random subset of at most this many points.
        refine: 'robust' (default): Cauchy-loss refinement of the best hypothesis (see
            :func:`robust_refine`), then least squares on the points within ``threshold``;
            'inliers': least squares on the inliers, re-selected and refitted up to 3 times.
"""


def ransac_plane(
    cloud: PointCloud | Any,
    threshold: float,
    *,
    iterations: int = 1000,
    seed: int | None = 0,
    confidence: float = 0.999,
    score_points: int = 20000,
    refine: Literal["robust", "inliers"] = "robust",
) -> RansacFit:
    """RANSAC plane (3-point samples) refined by :func:`fit_plane` on the inliers.

    Returns:
        :class:`RansacFit` with a :class:`PlaneFit` and the (n,) bool inlier mask.

    Raises:
        TooFewPointsError, DegenerateGeometryError, ValidationError (bad threshold).
    """
    return _ransac(
        cloud, threshold, shape="plane", m=3, solver=_plane_solver, distance=_plane_dist,
        refit=lambda p, h: fit_plane(p), iterations=iterations, seed=seed, confidence=confidence,
        score_points=score_points, refine=refine,
    )  # fmt: skip


def ransac_sphere(
    cloud: PointCloud | Any,
    threshold: float,
    *,
    iterations: int = 1000,
    seed: int | None = 0,
    confidence: float = 0.999,
    score_points: int = 20000,
    radius_range: tuple[float, float] | None = None,
    refine: Literal["robust", "inliers"] = "robust",
) -> RansacFit:
    """RANSAC sphere (4-point samples) refined by :func:`fit_sphere` on the inliers.

    ``radius_range``: (min, max) radius in the unit of the input; hypotheses outside are
    dropped (a large sphere through four floor points also fits the floor).

    Returns:
        :class:`RansacFit` with a :class:`SphereFit` and the (n,) bool inlier mask.
    """
    return _ransac(
        cloud, threshold, shape="sphere", m=4, solver=_sphere_solver, distance=_sphere_dist,
        refit=lambda p, h: fit_sphere(p), iterations=iterations, seed=seed, confidence=confidence,
        score_points=score_points, radius_range=radius_range, refine=refine,
    )  # fmt: skip


def ransac_circle(
    cloud: PointCloud | Any,
    threshold: float,
    *,
    iterations: int = 1000,
    seed: int | None = 0,
    confidence: float = 0.999,
    score_points: int = 20000,
    radius_range: tuple[float, float] | None = None,
    refine: Literal["robust", "inliers"] = "robust",
) -> RansacFit:
    """RANSAC 3D circle (circumcircle of 3-point samples) refined by :func:`fit_circle`.

    Returns:
        :class:`RansacFit` with a :class:`CircleFit` and the (n,) bool inlier mask.
    """
    return _ransac(
        cloud, threshold, shape="circle", m=3, solver=_circle_solver, distance=_circle_dist,
        refit=lambda p, h: fit_circle(p), iterations=iterations, seed=seed, confidence=confidence,
        score_points=score_points, radius_range=radius_range, refine=refine,
    )  # fmt: skip


def ransac_line(
    cloud: PointCloud | Any,
    threshold: float,
    *,
    iterations: int = 1000,
    seed: int | None = 0,
    confidence: float = 0.999,
    score_points: int = 20000,
    refine: Literal["robust", "inliers"] = "robust",
) -> RansacFit:
    """RANSAC 3D line (2-point samples) refined by :func:`fit_line` on the inliers.

    Returns:
        :class:`RansacFit` with a :class:`LineFit` and the (n,) bool inlier mask.
    """
    return _ransac(
        cloud, threshold, shape="line", m=2, solver=_line_solver, distance=_line_dist,
        refit=lambda p, h: fit_line(p), iterations=iterations, seed=seed, confidence=confidence,
        score_points=score_points, refine=refine,
    )  # fmt: skip


def ransac_cylinder(
    cloud: PointCloud | Any,
    threshold: float,
    *,
    iterations: int = 1000,
    seed: int | None = 0,
    confidence: float = 0.999,
    score_points: int = 20000,
    radius_range: tuple[float, float] | None = None,
    k_normals: int = 12,
    refine: Literal["robust", "inliers"] = "robust",
) -> RansacFit:
    """RANSAC cylinder (2 points with normals) refined by :func:`fit_cylinder` on the inliers.

    The cloud's normals are used when present, else k-NN PCA normals (``k_normals`` points).

    Returns:
        :class:`RansacFit` with a :class:`CylinderFit` and the (n,) bool inlier mask.
    """
    pts = as_points(cloud)
    if isinstance(cloud, PointCloud) and cloud.normals is not None:
        normals = np.asarray(cloud.normals)
    elif len(pts) >= 6:
        normals = estimate_normals_pca(pts, k=k_normals)
    else:
        normals = np.zeros_like(pts)

    def refit(p: np.ndarray, h: np.ndarray) -> FitResult:
        return fit_cylinder(p, axis=h[3:6])

    return _ransac(
        pts, threshold, shape="cylinder", m=2, solver=_cylinder_solver, distance=_cylinder_dist,
        refit=refit, iterations=iterations, seed=seed, confidence=confidence,
        score_points=score_points, radius_range=radius_range, normals=normals,
        refine=refine,
    )  # fmt: skip


RANSAC_FITTERS: dict[str, Callable[..., RansacFit]] = {
    "plane": ransac_plane,
    "sphere": ransac_sphere,
    "circle": ransac_circle,
    "line": ransac_line,
    "cylinder": ransac_cylinder,
}

for _f in RANSAC_FITTERS.values():
    _f.__doc__ = (_f.__doc__ or "") + _DOC_ARGS
