"""Forward ray intersection with per-point precision (seed 000, "Forward ray intersection 1-5").

The seed's model, for a point (X, Y, Z) seen in n images (equation (*) of
:mod:`meshwright.core.collinearity`)::

    x'_i = x̄'_i(X, Y, Z) + dx̄'_i,   y'_i = ȳ'_i(X, Y, Z) + dȳ'_i
    A  = [∂x̄'_i/∂(X,Y,Z); ∂ȳ'_i/∂(X,Y,Z)]   (2n, 3), correction-term derivatives omitted
    l  = (x'_i - x̂'_i, y'_i - ŷ'_i)          (2n,), observed minus computed
    x̂ = (A'A)^-1 A'l,  v = A x̂ - l,  σ0² = v'v / (2n - 3),  Q = σ0² (A'A)^-1

iterated from a linear triangulation until the change of the coordinates is below ``tol``.

How it is computed here (equivalent, and fast): each camera is a :class:`~meshwright.core.Camera`
(OpenCV form). The measured pixels are undistorted once, exactly (Newton,
``Camera.pixels_to_normalized``), to normalised coordinates ``(x, y)``; the model is then the
pinhole ``x̂ = p_x / p_z`` with ``p = R X + t`` and the residual rows are written in pixels,
``G (x - x̂, y - ŷ)`` with the 2x2 ``G = [[fx, s], [0, fy]] · ∂(distortion)/∂(x, y)``. This is the
mapping to the seed, for ``cc = camera.to_collinearity(pixel_size)`` (``c = fx · sx``,
``x' = (u - (w-1)/2) · sx``, ``y' = -(v - (h-1)/2) · sy``, the camera z axis flipped, so that
``N_i = -p_z`` and ``x̄' = c p_x / p_z``):

- ``A_seed = S A`` and ``l_seed = S l`` with ``S = diag(sx, -sy)`` per image, ``A``, ``l`` the
  pixel rows here; for square image units (``fx = fy``, then ``sx = sy``) ``A'A`` and ``A'l``
  differ by the factor ``sx²`` only, so ``x̂``, the iteration and the points are identical, ``v``
  and ``σ0`` are ``sx`` times the pixel ones and ``Q`` is identical. (With ``fx != fy`` the
  seed weights the y rows by ``(fx/fy)²``; here every pixel row has the same weight.)
- Without distortion (``G = K``) the two are the same computation. With distortion the seed
  evaluates ``dx̄'`` at the estimate and omits its derivatives, so its fixed point
  ``A'l = 0`` is not the least-squares point of the measured pixels and its ``Q`` ignores how
  distortion stretches the pixel noise. ``model="exact"`` (default) weights each ray with the
  distortion Jacobian at the measurement (``G``): the first-order least-squares solution of the
  measured pixels, whose ``Q`` matches the Monte-Carlo spread under strong distortion.
  ``model="linearised"`` (alias ``"seed"``) runs the seed's literal equations (corrections at
  the estimate, their derivatives omitted) and agrees with a direct implementation on
  ``CollinearityCamera``.

Weights: with per-observation ``Observations.sigma`` (pixels) each row gets ``p = 1 / σ²``
(px⁻², the unit weight is 1 px) and σ0 is dimensionless (≈ 1 when the sigmas are right);
otherwise all rows have weight 1 and σ0 is in pixels. ``sigma_px`` (a-priori σ0, pixels)
overrides the file's sigmas and gives the a-priori covariance ``sigma_px² (A'PA)^-1``.

Iteration: Gauss-Newton from the linear triangulation (least squares of the algebraic rows
``p_z G (x - x̂) = 0``) until the largest coordinate change is below ``tol``; ``A'A`` is kept
once the steps are below 1e-7 of the coordinates (it no longer changes; ``A'l`` is still
recomputed, so the fixed point ``A'l = 0`` is the seed's). ``v'v`` is taken at the converged
point, where the seed's ``v = A x̂ - l`` of the last iteration equals ``-l`` up to ``|x̂|²``.

Hand-written (no library solves millions of tiny least-squares problems with their precision;
OpenCV's ``triangulatePoints`` is linear, two-view and gives no precision): the batched solver
in :mod:`meshwright.geometry.intersection_kernel`. Points seen by the same cameras are solved
together (else grouped by their number of rays), in chunks held as (component, ray, point)
arrays, so that every step is one numpy call over the chunk (normal equations by ``einsum``,
3x3 inverses by cofactors); chunks run on a thread pool (numpy releases the GIL). Measured
with ``benchmarks/bench_intersection.py`` (1,000,000 points, 3-5 views, 2 cores): ~1.5 million
points/s with covariances, 270-400x a per-point loop, 1.2-1.4x OpenCV's two-view linear
``triangulatePoints``.
"""

from __future__ import annotations

import itertools
import os
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, check_positive, frozen
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.observations import Observations
from meshwright.geometry import intersection_kernel as kernel
from meshwright.geometry.intersection_kernel import IntersectionFlag

Model = Literal["exact", "linearised", "seed"]
#: Older names still accepted: ``seed`` was the linearised collinearity model.
MODEL_ALIASES: dict[str, str] = {"seed": "linearised"}


#: Flags that make a point unusable; ``BAD_OBSERVATION`` alone is informational.
FAILED = (
    IntersectionFlag.TOO_FEW_RAYS
    | IntersectionFlag.SMALL_ANGLE
    | IntersectionFlag.BEHIND_CAMERA
    | IntersectionFlag.NOT_CONVERGED
    | IntersectionFlag.SINGULAR
    | IntersectionFlag.NO_BASELINE
)


@dataclass(frozen=True, eq=False)
class IntersectionResult:
    """Intersected points with their precision; index ``j`` is ``obs.point_names[j]``.

    Attributes:
        points: (n, 3) float64 object coordinates, world unit; NaN where not solved
            (``TOO_FEW_RAYS`` or ``SINGULAR``).
        covariance: (n, 3, 3) float64 a-posteriori covariance ``Q = σ0² (A'PA)^-1``, unit².
        covariance_apriori: (n, 3, 3) float64 ``sigma_px² (A'PA)^-1`` (unit²), or None when no
            a-priori sigma was given (neither ``sigma_px`` nor ``Observations.sigma``).
        sigma0: (n,) float64 a-posteriori standard deviation of unit weight,
            ``sqrt(v'Pv / (2k - 3))``: pixels with unit weights, dimensionless with sigmas.
        residuals: (m, 2) float64 ``v`` per observation, computed minus observed, measured
            (distorted) pixels; NaN where the point was not solved or the ray was dropped.
        rays: (n,) int64 number of rays used.
        angle_deg: (n,) float64 largest angle between two of the point's rays, degrees.
        flags: (n,) uint8 :class:`IntersectionFlag` bits; 0 for a good point.
        iterations: (n,) int64 Gauss-Newton iterations until the change was below ``tol``.
        model: ``"exact"`` or ``"linearised"`` (see the module docstring).
        sigma_apriori: the a-priori σ0 used for ``covariance_apriori`` (pixels, or 1 with
            per-observation sigmas), or None.
    """

    points: np.ndarray
    covariance: np.ndarray
    covariance_apriori: np.ndarray | None
    sigma0: np.ndarray
    residuals: np.ndarray
    rays: np.ndarray
    angle_deg: np.ndarray
    flags: np.ndarray
    iterations: np.ndarray
    model: str = "exact"
    sigma_apriori: float | None = None

    def __post_init__(self) -> None:
        for name in (
            "points",
            "covariance",
            "covariance_apriori",
            "sigma0",
            "residuals",
            "rays",
            "angle_deg",
            "flags",
            "iterations",
        ):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, frozen(np.asarray(value)))

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def good(self) -> np.ndarray:
        """(n,) bool: solved and none of the :data:`FAILED` flags set."""
        return (self.flags & int(FAILED)) == 0

    @property
    def solved(self) -> np.ndarray:
        """(n,) bool: the point has coordinates (it may still be flagged)."""
        return np.isfinite(self.points).all(axis=1)

    @property
    def sigma_xyz(self) -> np.ndarray:
        """(n, 3) float64 a-posteriori standard deviations of X, Y, Z (world unit)."""
        return np.sqrt(np.einsum("nii->ni", self.covariance))

    @property
    def sigma_xyz_apriori(self) -> np.ndarray | None:
        """(n, 3) float64 a-priori standard deviations of X, Y, Z (world unit), or None."""
        if self.covariance_apriori is None:
            return None
        return np.sqrt(np.einsum("nii->ni", self.covariance_apriori))

    @property
    def rms(self) -> float:
        """RMS reprojection error over all finite residuals, ``sqrt(mean(vu² + vv²))``, px."""
        v = self.residuals[np.isfinite(self.residuals).all(axis=1)]
        return float(np.sqrt(np.mean(np.sum(v * v, axis=1)))) if len(v) else float("nan")

    def flag_counts(self) -> dict[str, int]:
        """Number of points carrying each flag, by flag name."""
        return {str(f.name): int(np.count_nonzero(self.flags & int(f))) for f in IntersectionFlag}


# ----------------------------------------------------------------------------- linear start


def triangulate_linear(P_list: Sequence[Any], uv: Any) -> np.ndarray:
    """Linear triangulation of many points at once (the start value of :func:`intersect`).

    Each view contributes the two rows ``u P3 - P1`` and ``v P3 - P2`` of the DLT system
    ``[A | a] (X, 1) = 0``, each scaled to unit length of its first three entries (so that a row
    is the distance of X from a plane through the ray); X solves the 3x3 normal equations.
    Distortion is not modelled: pass undistorted pixels.

    Args:
        P_list: n_cams (3, 4) projection matrices ``K [R | t]``, pixels.
        uv: (n_cams, n, 2) float64 pixels, NaN where a view does not see the point.

    Returns:
        (n, 3) float64 points, world unit; NaN where fewer than two views see the point or the
        rays are parallel.
    """
    Ps = [
        check_array(P, f"P_list[{i}]", shape=(3, 4), dtype=np.float64) for i, P in enumerate(P_list)
    ]
    obs = check_array(uv, "uv", shape=(len(Ps), None, 2), dtype=np.float64, finite=False)
    n = obs.shape[1]
    M = np.zeros((3, 3, n))
    rhs = np.zeros((3, n))
    count = np.zeros(n, dtype=np.int64)
    for P, pix in zip(Ps, obs, strict=True):
        seen = np.isfinite(pix).all(axis=1)
        count += seen
        for row, coord in ((0, pix[:, 0]), (1, pix[:, 1])):
            c = np.where(seen, coord, 0.0)
            r = c[:, None] * P[2] - P[row]  # (n, 4)
            r /= np.linalg.norm(r[:, :3], axis=1, keepdims=True)
            r[~seen] = 0.0
            M += np.einsum("na,nb->abn", r[:, :3], r[:, :3])
            rhs -= (r[:, :3] * r[:, 3:]).T
    X, ok = kernel.solve_sym3(M, rhs)
    X[:, ~ok | (count < 2)] = np.nan
    return np.ascontiguousarray(X.T)


# ----------------------------------------------------------------------------- the solver


def _distortion_jacobian(xy: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """(3, n) entries dxx, dxy, dyy of the (symmetric) Jacobian of the Brown distortion."""
    k1, k2, p1, p2, k3 = dist
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    drad = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    return np.stack(
        [
            radial + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x,
            2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y,
            radial + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x,
        ]
    )


def _by_camera(cam: np.ndarray, n_cams: int) -> list[slice | np.ndarray]:
    """The observations of each camera: slices when ``cam`` is sorted (as in
    :func:`intersect_dense`), else index arrays from a stable radix sort."""
    counts = np.bincount(cam, minlength=n_cams)
    bounds = np.concatenate([[0], np.cumsum(counts)])
    if len(cam) < 2 or np.all(cam[1:] >= cam[:-1]):
        return [slice(int(lo), int(hi)) for lo, hi in itertools.pairwise(bounds)]
    order = np.argsort(cam.astype(np.int16) if n_cams < 2**15 else cam, kind="stable")
    return [order[lo:hi] for lo, hi in itertools.pairwise(bounds)]


Task = tuple[np.ndarray, np.ndarray, np.ndarray]  # points (nc,), obs (k, nc), cameras


def _chunks(points: np.ndarray, ob: np.ndarray, cams: np.ndarray) -> list[Task]:
    """Split one group (points (n_g,), observations (k, n_g), cameras (k,) or (k, n_g)) into
    chunks of about RAYS_PER_CHUNK rays."""
    size = max(16, kernel.RAYS_PER_CHUNK // ob.shape[0])
    return [
        (
            points[lo : lo + size],
            ob[:, lo : lo + size],
            cams if cams.ndim == 1 else cams[:, lo : lo + size],
        )
        for lo in range(0, len(points), size)
    ]


def _tasks_from_table(ids: np.ndarray, rays: np.ndarray, min_rays: int) -> list[Task]:
    """Chunks from an (n_cams, n) table of observation indices (-1: unseen). Points seen by the
    same cameras (a pattern shared by >= 64 points) share the cameras' constants; the rest are
    grouped by their number of rays."""
    n_cams, n = ids.shape
    seen = ids >= 0
    eligible = np.flatnonzero(rays >= min_rays)
    tasks: list[Task] = []
    rest = eligible
    if n_cams <= 62 and len(eligible):
        code = np.zeros(n, dtype=np.int64)
        for c in range(n_cams):
            code |= seen[c].astype(np.int64) << c
        key = code[eligible]
        order = np.argsort(key.astype(np.uint16) if n_cams <= 16 else key, kind="stable")
        key = key[order]
        bounds = np.concatenate([[0], np.flatnonzero(np.diff(key)) + 1, [len(key)]])
        small = []
        for lo, hi in itertools.pairwise(bounds):
            members = eligible[order[lo:hi]]
            if hi - lo < 64:
                small.append(members)
                continue
            cams = np.flatnonzero([(int(key[lo]) >> c) & 1 for c in range(n_cams)])
            tasks += _chunks(members, ids[cams][:, members], cams)
        rest = np.sort(np.concatenate(small)) if small else eligible[:0]
    for k in np.unique(rays[rest]):
        members = rest[rays[rest] == k]
        cams = np.argsort(~seen[:, members], axis=0, kind="stable")[:k]
        tasks += _chunks(members, ids[cams, members], cams)
    return tasks


def _tasks_by_sorting(
    cam: np.ndarray, pt: np.ndarray, valid: np.ndarray, n_points: int, min_rays: int
) -> tuple[np.ndarray, list[Task]]:
    """Chunks grouped by ray count from observations sorted by point (for camera x point
    tables too large to hold); returns the rays per point and the chunks."""
    order = np.argsort(pt, kind="stable")
    order = order[valid[order]]
    rays = np.bincount(pt[order], minlength=n_points).astype(np.int64)
    start = np.concatenate([[0], np.cumsum(rays)[:-1]])
    tasks: list[Task] = []
    for k in np.unique(rays[rays >= min_rays]):
        members = np.flatnonzero(rays == k)
        ob = order[start[members][None, :] + np.arange(k)[:, None]]
        tasks += _chunks(members, ob, cam[ob])
    return rays, tasks


def _use_table(n_cams: int, n_points: int, m: int) -> bool:
    """Whether an (n_cams, n_points) table of observation indices is small enough to build
    (at most 8 entries per observation, or 4 Mi entries)."""
    return n_cams * n_points <= max(8 * m, 1 << 22)


def _undistort(
    cameras: Sequence[Camera], cam: np.ndarray, uv: np.ndarray, model: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Undistorted normalised x, y (m,) and, for the exact model with distortion, the
    distortion Jacobian (3, m) at each observation. NaN where Newton failed or found a
    fold-over solution (where the distortion's Jacobian is not positive definite, outside the
    region the model maps one to one)."""
    m = len(cam)
    x, y = np.empty(m), np.empty(m)
    jac = None
    for c, idx in enumerate(_by_camera(cam, len(cameras))):
        camera, pix = cameras[c], uv[idx]
        if len(pix) == 0:
            continue
        if not np.any(camera.dist):  # K^-1 only: what pixels_to_normalized does then
            K = camera.K
            yc = (pix[:, 1] - K[1, 2]) / K[1, 1]
            x[idx] = (pix[:, 0] - K[0, 2] - K[0, 1] * yc) / K[0, 0]
            y[idx] = yc
            continue
        xy = camera.pixels_to_normalized(pix)
        d = _distortion_jacobian(xy, camera.dist)
        with np.errstate(invalid="ignore"):
            fold = ~((d[0] > 0) & (d[0] * d[2] - d[1] * d[1] > 0))
        xy[fold] = np.nan
        x[idx], y[idx] = xy[:, 0], xy[:, 1]
        if model == "exact":
            if jac is None:
                jac = np.zeros((3, m))
                jac[0] = jac[2] = 1.0
            jac[:, idx] = d
    return x, y, jac


def _run(tasks: list[Task], pb: kernel.Problem, out: kernel.Output, workers: int | None) -> None:
    """Solve the chunks, on a thread pool (numpy releases the GIL) with a workspace each."""
    n_workers = min(workers or os.cpu_count() or 1, max(len(tasks), 1))
    if n_workers == 1:
        ws = kernel.Workspace()
        for p, o, c in tasks:
            kernel.solve_chunk(pb, p, o, c, out, ws)
        return
    local = threading.local()

    def work(task: Task) -> None:
        if not hasattr(local, "ws"):
            local.ws = kernel.Workspace()
        kernel.solve_chunk(pb, *task, out, local.ws)

    with ThreadPoolExecutor(n_workers) as pool:
        for future in [pool.submit(work, task) for task in tasks]:
            future.result()


def _solve(
    cameras: Sequence[Camera],
    cam: np.ndarray,
    pt: np.ndarray,
    uv: np.ndarray,
    n_points: int,
    obs_sigma: np.ndarray | None,
    ids: np.ndarray | None,
    *,
    sigma_px: float | None,
    max_iter: int,
    tol: float,
    min_rays: int,
    min_angle_deg: float,
    model: str,
    workers: int | None,
) -> IntersectionResult:
    m, n_cams = len(cam), len(cameras)
    x, y, jac = _undistort(cameras, cam, uv, model)
    valid = np.isfinite(x) & np.isfinite(y)
    flags = np.zeros(n_points, dtype=np.uint8)
    if not valid.all():
        flags[np.unique(pt[~valid])] |= int(IntersectionFlag.BAD_OBSERVATION)
    if sigma_px is not None:
        sw, apriori = None, float(sigma_px)
    elif obs_sigma is not None:
        sw, apriori = 1.0 / obs_sigma, 1.0
    else:
        sw, apriori = None, None
    pb = kernel.Problem(
        kernel.CameraTable.of(list(cameras)),
        uv,
        x,
        y,
        jac,
        sw,
        model,
        float(tol),
        max_iter,
        float(min_angle_deg),
        apriori,
    )
    if ids is None and _use_table(n_cams, n_points, m):
        ids = np.full((n_cams, n_points), -1, dtype=np.int64)
        ids[cam[valid], pt[valid]] = np.flatnonzero(valid)
    elif ids is not None and not valid.all():
        ids[cam[~valid], pt[~valid]] = -1
    if ids is not None:
        rays = np.count_nonzero(ids >= 0, axis=0).astype(np.int64)
        tasks = _tasks_from_table(ids, rays, min_rays)
    else:
        rays, tasks = _tasks_by_sorting(cam, pt, valid, n_points, min_rays)
    unsolved = rays < min_rays
    flags[unsolved] |= int(IntersectionFlag.TOO_FEW_RAYS)
    out = kernel.Output(
        points=np.empty((n_points, 3)),
        covariance=np.empty((n_points, 3, 3)),
        covariance_apriori=None if apriori is None else np.empty((n_points, 3, 3)),
        sigma0=np.empty(n_points),
        residuals=np.empty((m, 2)),
        angle=np.empty(n_points),
        flags=flags,
        iterations=np.zeros(n_points, dtype=np.int64),
    )
    _run(tasks, pb, out, workers)
    if unsolved.any():
        for a in (out.points, out.covariance, out.covariance_apriori, out.sigma0, out.angle):
            if a is not None:
                a[unsolved] = np.nan
    out.residuals[~valid | unsolved[pt]] = np.nan
    if jac is not None:  # exact reprojection residuals in the measured (distorted) pixels
        for c, sel in enumerate(_by_camera(cam, n_cams)):
            idx = np.arange(m)[sel] if isinstance(sel, slice) else sel
            if len(idx) and np.any(cameras[c].dist):
                X = out.points[pt[idx]]
                keep = np.isfinite(X).all(axis=1) & valid[idx]
                out.residuals[idx[keep]] = cameras[c].project(X[keep]) - uv[idx[keep]]
    result = IntersectionResult(
        points=out.points,
        covariance=out.covariance,
        covariance_apriori=out.covariance_apriori,
        sigma0=out.sigma0,
        residuals=out.residuals,
        rays=rays,
        angle_deg=out.angle,
        flags=out.flags,
        iterations=out.iterations,
        model=model,
        sigma_apriori=apriori,
    )
    if not result.good.any():
        flagged = result.flag_counts()
        counts = ", ".join(f"{k}: {v}" for k, v in flagged.items() if v)
        if flagged["NO_BASELINE"] == n_points:
            raise DegenerateGeometryError(
                f"no point could be intersected: the cameras that see each of the {n_points} "
                "points share one projection centre: no baseline, so the depth along the rays "
                f"is undetermined (flagged {counts}); check the cameras' positions"
            )
        raise TooFewPointsError(
            f"no point could be intersected ({n_points} points, {m} observations; "
            f"flagged {counts or 'none'}): each point needs >= {min_rays} rays from cameras "
            f"in front of it with an intersection angle >= {min_angle_deg} deg"
        )
    return result


def _check_options(
    sigma_px: float | None,
    max_iter: int,
    tol: float,
    min_rays: int,
    min_angle_deg: float,
    model: str,
    workers: int | None,
) -> None:
    for name, value, low in (("max_iter", max_iter, 1), ("min_rays", min_rays, 2)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise ValidationError(f"`{name}` must be an integer >= {low}, got {value!r}")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ValidationError(f"`workers` must be None or an integer >= 1, got {workers!r}")
    check_positive(tol, "tol")
    if sigma_px is not None:
        check_positive(sigma_px, "sigma_px")
    if not np.isfinite(min_angle_deg) or not 0 <= min_angle_deg < 180:
        raise ValidationError(f"`min_angle_deg` must be in [0, 180) degrees, got {min_angle_deg!r}")
    if model not in ("exact", "linearised"):
        raise ValidationError(f"`model` must be 'exact' or 'linearised', got {model!r}")


def _check_cameras(cameras: Sequence[Camera]) -> list[Camera]:
    cams = list(cameras)
    for i, c in enumerate(cams):
        if not isinstance(c, Camera):
            raise ValidationError(f"`cameras[{i}]` must be a Camera, got {type(c).__name__}")
    if not cams:
        raise ValidationError("`cameras` must hold at least one camera")
    return cams


def check_baseline(cameras: Sequence[Camera]) -> None:
    """Refuse cameras that all share one projection centre (a pure rotation: no baseline).

    Rays from one centre meet only there, so no point has a depth; the solver would put every
    point at the centre with a tiny sigma.

    Raises:
        DegenerateGeometryError: two or more cameras, all centres within
            ``SAME_PLACE`` (1e-9) of the scene's scale of each other.
    """
    if len(cameras) < 2:
        return
    centres = np.array([c.center for c in cameras])
    spread = float(np.linalg.norm(centres - centres[0], axis=1).max())
    scale = float(np.linalg.norm(centres, axis=1).max())
    if spread <= kernel.SAME_PLACE * scale:
        where = ", ".join(f"{v:.6g}" for v in centres[0])
        raise DegenerateGeometryError(
            f"the cameras share one projection centre: no baseline (all {len(cameras)} "
            f"cameras are at ({where})), so rays cannot be intersected; check the cameras' "
            "translations (t = -R C for the centre C)"
        )


def intersect(
    cameras: Sequence[Camera],
    obs: Observations,
    *,
    sigma_px: float | None = None,
    max_iter: int = 10,
    tol: float = 1e-10,
    min_rays: int = 2,
    min_angle_deg: float = 1.0,
    model: Model = "exact",
    workers: int | None = None,
) -> IntersectionResult:
    """Forward ray intersection of every point in ``obs`` with its precision (seed 000).

    Args:
        cameras: the calibrated, posed cameras; matched to ``obs.camera_names`` by
            ``Camera.name``.
        obs: m measured (distorted) pixel observations of n points.
        sigma_px: a-priori standard deviation of one pixel coordinate, pixels; gives
            ``covariance_apriori`` and overrides ``obs.sigma`` (see the module docstring).
        max_iter: at most this many Gauss-Newton iterations.
        tol: convergence threshold on the largest coordinate change, world unit (plus
            1e-13 times the coordinate magnitude, so that rounding cannot prevent convergence).
        min_rays: points with fewer rays are flagged ``TOO_FEW_RAYS`` and not solved (>= 2).
        min_angle_deg: points whose largest angle between two rays is smaller are flagged
            ``SMALL_ANGLE``, degrees.
        model: ``"exact"`` or ``"linearised"`` (how distortion enters; see the module
            docstring).
        workers: threads (default: the number of CPUs).

    Returns:
        :class:`IntersectionResult`; point j is ``obs.point_names[j]``, residual row k is
        observation k.

    Raises:
        ValidationError: a camera of ``obs`` is not in ``cameras`` (naming it), or bad options.
        TooFewPointsError: no point could be intersected (all flagged), with the flag counts.
        DegenerateGeometryError: the observing cameras share one projection centre (no
            baseline), or every point is seen only from cameras that do.

    Example:
        >>> from meshwright.synth import intrinsics, look_at
        >>> cams = [look_at(intrinsics(name=f"c{i}"), (x, -2, 0), (0, 0, 0)) for i, x in
        ...         enumerate((-1.0, 1.0))]
        >>> uv = np.stack([c.project([[0.1, 0.2, 0.3]]) for c in cams])
        >>> res = intersect(cams, Observations.from_arrays(uv, camera_names=["c0", "c1"]))
        >>> np.round(res.points, 9).tolist(), res.flags.tolist()
        ([[0.1, 0.2, 0.3]], [0])
    """
    model = MODEL_ALIASES.get(model, model)  # type: ignore[assignment]
    _check_options(sigma_px, max_iter, tol, min_rays, min_angle_deg, model, workers)
    cams = _check_cameras(cameras)
    if not isinstance(obs, Observations):
        raise ValidationError(f"`obs` must be Observations, got {type(obs).__name__}")
    index: dict[str, int] = {}
    for i, c in enumerate(cams):
        if c.name in index:
            raise ValidationError(f"`cameras` holds the name {c.name!r} twice")
        index[c.name] = i
    missing = [n for n in obs.camera_names if n not in index]
    if missing:
        raise ValidationError(
            f"the observations name {len(missing)} camera(s) missing from `cameras`: "
            f"{missing[:10]} (cameras known: {list(index)[:10]})"
        )
    if len(obs) == 0:
        raise TooFewPointsError("`obs` holds no observations")
    lut = np.array([index[n] for n in obs.camera_names], dtype=np.int64)
    used = sorted(set(lut[np.unique(obs.camera_index)].tolist()))
    check_baseline([cams[i] for i in used])
    remap = np.full(len(cams), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return _solve(
        [cams[i] for i in used],
        remap[lut[obs.camera_index]],
        obs.point_index,
        obs.uv,
        obs.n_points,
        obs.sigma,
        None,
        sigma_px=sigma_px,
        max_iter=max_iter,
        tol=tol,
        min_rays=min_rays,
        min_angle_deg=min_angle_deg,
        model=model,
        workers=workers,
    )


def intersect_dense(
    cameras: Sequence[Camera],
    uv: Any,
    *,
    sigma_px: float | None = None,
    max_iter: int = 10,
    tol: float = 1e-10,
    min_rays: int = 2,
    min_angle_deg: float = 1.0,
    model: Model = "exact",
    workers: int | None = None,
) -> IntersectionResult:
    """:func:`intersect` for a dense array of observations (no ``Observations`` needed).

    Args:
        cameras: n_cams cameras, in the order of ``uv``'s first axis (names are not used).
        uv: (n_cams, n, 2) float64 measured pixels, NaN where a camera does not see a point.
        sigma_px, max_iter, tol, min_rays, min_angle_deg, model, workers: as :func:`intersect`.

    Returns:
        :class:`IntersectionResult` with n points; ``residuals`` (m, 2) are in the order of
        ``Observations.from_arrays(uv)``: camera-major, i.e. the rows of
        ``np.nonzero(np.isfinite(uv).all(axis=2))``.
    """
    model = MODEL_ALIASES.get(model, model)  # type: ignore[assignment]
    _check_options(sigma_px, max_iter, tol, min_rays, min_angle_deg, model, workers)
    cams = _check_cameras(cameras)
    arr = check_array(uv, "uv", shape=(len(cams), None, 2), dtype=np.float64, finite=False)
    n_cams, n = arr.shape[:2]
    seen = np.isfinite(arr).all(axis=2)
    if seen.all():  # no gathers: observation k is camera k // n, point k % n
        ci = np.repeat(np.arange(n_cams), n)
        pi = np.tile(np.arange(n), n_cams)
        obs_uv = arr.reshape(-1, 2)
        ids = np.arange(n_cams * n).reshape(n_cams, n)
    else:
        ci, pi = np.nonzero(seen)
        obs_uv = arr[seen]
        ids = np.full(seen.shape, -1, dtype=np.int64)
        ids[seen] = np.arange(len(ci))
    if len(ci) == 0:
        raise TooFewPointsError("`uv` holds no finite observation")
    check_baseline([cams[i] for i in np.unique(ci)])
    return _solve(
        cams,
        ci,
        pi,
        obs_uv,
        n,
        None,
        ids,
        sigma_px=sigma_px,
        max_iter=max_iter,
        tol=tol,
        min_rays=min_rays,
        min_angle_deg=min_angle_deg,
        model=model,
        workers=workers,
    )
