"""Bundle adjustment with self-calibration (seed 000: "bundle adjustment, e.g. self calibration").

Unknowns: per camera a rotation increment ``w`` (``R = exp([w]x) R0``, radians, camera frame)
and the projection centre ``C`` (world unit; ``t = -R C``); the 3D points; optionally the
intrinsics ``f`` (``fx`` with ``fy / fx`` held), ``cx``, ``cy`` (px) and the Brown coefficients
``k1, k2, p1, p2, k3`` (OpenCV's model, see :mod:`meshwright.core.camera`), one set shared by
all cameras or one per camera. Observations: the measured pixels, weighted
``P = sigma_px² / sigma_i²`` (``sigma_i`` from ``Observations.sigma``, else ``sigma_px``), so
``sigma0`` is in pixels for an observation of a-priori precision ``sigma_px``.

Datum:

- ``control`` given: control points fix the datum. Error-free ones (``ControlPoints.sigma`` is
  None) are held at their coordinates; otherwise each control coordinate is a weighted
  pseudo-observation ``X - X_ctrl`` with ``P = sigma_px² / sigma_ctrl²``. Needs >= 3 observed,
  non-collinear control points.
- no control, ``gauge="fix_first_camera_and_scale"``: the 6 pose parameters of the first camera
  are held, and the second camera's centre moves on the sphere of its initial distance around
  the first (2 direction parameters), which fixes the scale: 7 parameters, the similarity
  defect. The result lies in the frame of the first camera's initial pose and the initial
  baseline; compare with other frames after a similarity (Umeyama) alignment.

Solver (``solver=``): ``"schur_lm"``, Levenberg-Marquardt whose steps solve the sparse normal
equations exactly by Schur complement (:mod:`.bundle_solver`), with the analytic Jacobian of
:mod:`.bundle_jacobian`; or ``"scipy_trf"``, ``scipy.optimize.least_squares`` (sparse trf with
LSMR, ``x_scale="jac"``), with the analytic Jacobian or 2-point finite differences grouped by
``jac_sparsity`` (``jacobian="finite_difference"``).
Measured (``benchmarks/bench_bundle.py``, 2 cores, shared f, cx, cy, k1, k2 from a 3 % focal
and ~2 deg / 3 cm start; solve time, best of 3): 20 cameras x 400 points (8,000 observations):
schur_lm 0.15 s (7 evaluations), scipy_trf 0.54 s, scipy_trf + finite differences 0.68 s;
50 x 1,000 (50,000 observations): 1.1 s, 5.0 s, 5.6 s. scipy's trf needs LSMR tolerances of
1e-12 to converge here (with its defaults it stalls: 60+ evaluations); each of its steps then
costs ~260 LSMR iterations. pycolmap 4.2 (pip-installable, ~134 MB installed) solves the same
problems to the same f and k1 (to 1e-7) in 0.10 s and 1.3 s and its cofactor covariance of the
intrinsics, times sigma0, equals ours; it was not made a dependency because it cannot refine a
chosen subset of distortion terms, hold ``fy / fx`` with OpenCV's 5-term model, or take
weighted control point pseudo-observations, and it reports unit-weight cofactors only.

Precision (Gauss-Markov, as in the seed's forward intersection): ``v`` the weighted residuals,
``sigma0 = sqrt(v'Pv / (r - u))`` with ``r`` scalar observations (2 per image point, 3 per
weighted control point) and ``u`` unknowns; covariances ``sigma0² Q`` where ``Q`` comes from
the normal matrix by Schur complement (:mod:`.bundle_solver`: the reduced camera system is
inverted densely, the point blocks follow by back-substitution; the full matrix is never
inverted). With a robust loss the normal matrix and ``v'Pv`` carry the final IRLS weights
``rho'(z)``.

Outliers: ``reject_sigma=k`` re-runs the adjustment after dropping observations whose
residual length exceeds ``k sigma0`` (repeated up to ``max_rounds``); points left with fewer
than 2 rays are then dropped (``point_estimated`` False, NaN covariance).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.optimize import least_squares

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, check_positive, frozen
from meshwright.core.errors import (
    DegenerateGeometryError,
    MeshwrightError,
    TooFewPointsError,
    ValidationError,
)
from meshwright.core.observations import ControlPoints, Observations
from meshwright.geometry.bundle_jacobian import INTRINSIC_NAMES, project
from meshwright.geometry.bundle_problem import Problem, build_problem, camera_table
from meshwright.geometry.bundle_solver import SchurSystem, levenberg_marquardt, robust_rho

IntrinsicsMode = Literal["fixed", "shared", "per_camera"]
Loss = Literal["linear", "huber", "soft_l1", "cauchy"]
DEFAULT_REFINE = ("f", "cx", "cy", "k1", "k2")


class BundleConvergenceError(MeshwrightError):
    """The bundle adjustment did not converge within the allowed evaluations."""


@dataclass(frozen=True, eq=False)
class BundleResult:
    """Refined cameras and points of a bundle adjustment, with their precision.

    Attributes:
        cameras: refined cameras, in the order given.
        points: (n, 3) float64 refined points (``Observations.point_names`` order), world unit.
        point_names: n names.
        sigma0: a-posteriori standard deviation of unit weight, px.
        residuals: (m, 2) float64 projected minus observed pixels of every observation (the
            rejected ones included), px.
        rms: reprojection RMS over the kept observations, ``sqrt(mean(|v|²))``, px.
        camera_rms: (n_cameras,) float64 the same per camera, px (NaN where none is kept).
        inliers: (m,) bool observations kept (not rejected as outliers).
        point_estimated: (n,) bool points that were unknowns (False for error-free control
            points, held, and for points dropped with their outliers).
        point_covariance: (n, 3, 3) float64, world unit²; zeros for held control points, NaN
            for dropped points.
        pose_covariance: (n_cameras, 6, 6) float64 of (rotation increment ``w`` about the refined
            rotation in the camera frame, rad; projection centre X0, Y0, Z0, world unit); zero
            rows/columns for parameters held by the gauge.
        intrinsics_names: names of the refined intrinsics (subset of ``f, cx, cy, k1, k2, p1,
            p2, k3``, in that order).
        intrinsics_covariance: (n_blocks, k, k) float64: one block for ``shared``, one per
            camera for ``per_camera``, none for ``fixed``.
        camera_covariance: (c, c) float64 covariance of all camera-side unknowns.
        camera_parameter_labels: c labels ``"<camera>.rx"``, ``"<camera>.X0"``,
            ``"shared.f"``, ... of ``camera_covariance``.
        intrinsics: the mode used.
        datum: ``"control"`` or ``"fix_first_camera_and_scale"``.
        n_observations: scalar observations r (2 per kept image point + 3 per weighted control
            point).
        n_unknowns: u.
        n_rejected: observations rejected as outliers.
        nfev, njev: residual and Jacobian evaluations, summed over the rounds.
        time_s: wall time of the solver, s.
        message: the solver's last message.
    """

    cameras: tuple[Camera, ...]
    points: np.ndarray
    point_names: tuple[str, ...]
    sigma0: float
    residuals: np.ndarray
    rms: float
    camera_rms: np.ndarray
    inliers: np.ndarray
    point_estimated: np.ndarray
    point_covariance: np.ndarray
    pose_covariance: np.ndarray
    intrinsics_names: tuple[str, ...]
    intrinsics_covariance: np.ndarray
    camera_covariance: np.ndarray
    camera_parameter_labels: tuple[str, ...]
    intrinsics: str
    datum: str
    n_observations: int
    n_unknowns: int
    n_rejected: int
    nfev: int
    njev: int
    time_s: float
    message: str

    @property
    def dof(self) -> int:
        """Redundancy r - u."""
        return self.n_observations - self.n_unknowns

    def point_std(self) -> np.ndarray:
        """(n, 3) float64 standard deviations of the point coordinates, world unit."""
        return np.sqrt(np.einsum("nii->ni", self.point_covariance))

    def _block(self, camera: int | str) -> int:
        if self.intrinsics == "fixed":
            raise ValidationError("no intrinsics were refined (`intrinsics='fixed'`)")
        if self.intrinsics == "shared":
            return 0
        names = [c.name for c in self.cameras]
        if isinstance(camera, str):
            if camera not in names:
                raise ValidationError(f"no camera named {camera!r}; cameras: {names[:5]}...")
            return names.index(camera)
        if not -len(names) <= int(camera) < len(names):
            raise ValidationError(f"`camera` must be in 0..{len(names) - 1}, got {camera}")
        return int(camera)

    def intrinsics_std(self, camera: int | str = 0) -> dict[str, float]:
        """Standard deviations of the refined intrinsics of one camera (index or name)."""
        cov = self.intrinsics_covariance[self._block(camera)]
        return {n: float(np.sqrt(cov[i, i])) for i, n in enumerate(self.intrinsics_names)}

    def intrinsics_correlation(self, camera: int | str = 0) -> np.ndarray:
        """(k, k) float64 correlation matrix of the refined intrinsics of one camera."""
        cov = self.intrinsics_covariance[self._block(camera)]
        s = np.sqrt(np.diag(cov))
        return np.asarray(cov / np.outer(s, s))

    def correlation(self, a: str, b: str, camera: int | str = 0) -> float:
        """Correlation of two refined intrinsics (e.g. ``"f"``, ``"k1"``) of one camera."""
        names = self.intrinsics_names
        for n in (a, b):
            if n not in names:
                raise ValidationError(f"`{n}` was not refined; refined: {list(names)}")
        corr = self.intrinsics_correlation(camera)
        return float(corr[names.index(a), names.index(b)])


def _check_options(
    intrinsics: str, refine: Sequence[str], loss: str, gauge: str
) -> tuple[str, ...]:
    if intrinsics not in ("fixed", "shared", "per_camera"):
        raise ValidationError(
            f"`intrinsics` must be 'fixed', 'shared' or 'per_camera', got {intrinsics!r}"
        )
    if loss not in ("linear", "huber", "soft_l1", "cauchy"):
        raise ValidationError(
            f"`loss` must be 'linear', 'huber', 'soft_l1' or 'cauchy', got {loss!r}"
        )
    if gauge != "fix_first_camera_and_scale":
        raise ValidationError(f"`gauge` must be 'fix_first_camera_and_scale', got {gauge!r}")
    names = [refine] if isinstance(refine, str) else list(refine)
    unknown = [n for n in names if n not in INTRINSIC_NAMES]
    if unknown or len(set(names)) != len(names):
        raise ValidationError(
            f"`refine` must be distinct names from {list(INTRINSIC_NAMES)}, got {names}"
        )
    return tuple(n for n in INTRINSIC_NAMES if n in names) if intrinsics != "fixed" else ()


def _match_cameras(cameras: Sequence[Camera], obs: Observations) -> np.ndarray:
    """(m,) index into ``cameras`` of each observation (cameras matched by name)."""
    cams = tuple(cameras)
    for i, c in enumerate(cams):
        if not isinstance(c, Camera):
            raise ValidationError(f"`cameras[{i}]` must be a Camera, got {type(c).__name__}")
    names = [c.name for c in cams]
    if len(set(names)) != len(names):
        raise ValidationError("camera names must be unique (they match `obs.camera_names`)")
    position = {n: i for i, n in enumerate(names)}
    counts = np.bincount(obs.camera_index, minlength=obs.n_cameras)
    missing = [n for n, k in zip(obs.camera_names, counts, strict=True) if k and n not in position]
    if missing:
        raise ValidationError(f"observations refer to cameras not in `cameras`: {missing[:5]}")
    lookup = np.array([position.get(n, -1) for n in obs.camera_names], dtype=np.int64)
    cam_of_obs = lookup[obs.camera_index] if len(obs) else np.zeros(0, np.int64)
    per_camera = np.bincount(cam_of_obs, minlength=len(cams))
    for i, k in enumerate(per_camera):
        if k == 0:
            raise ValidationError(
                f"camera {names[i]!r} has no observation: remove it or add its image points"
            )
        if k < 3:
            raise TooFewPointsError(
                f"camera {names[i]!r} has {k} observations; a pose needs >= 3 (better >= 6)"
            )
    return cam_of_obs


def _control_setup(
    control: ControlPoints | None, obs: Observations
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Point indices of the observed control points, their xyz and sigma (or None)."""
    if control is None:
        return np.zeros(0, np.int64), np.zeros((0, 3)), None
    if not isinstance(control, ControlPoints):
        raise ValidationError(f"`control` must be ControlPoints, got {type(control).__name__}")
    index = {n: j for j, n in enumerate(obs.point_names)}
    use = [i for i, n in enumerate(control.names) if n in index]
    if len(use) < 3:
        raise TooFewPointsError(
            f"{len(use)} control points are observed; the datum needs >= 3 non-collinear ones"
        )
    xyz = np.asarray(control.xyz)[use]
    centred = xyz - xyz.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[1] <= 1e-9 * max(sv[0], 1e-300):
        raise DegenerateGeometryError("the observed control points are collinear: no datum")
    sigma = None
    if control.sigma is not None:
        sigma = np.asarray(control.sigma)[use]
        if np.any(sigma <= 0):
            raise ValidationError("control point `sigma` must be > 0 (use sigma=None to hold)")
    pts = np.array([index[control.names[i]] for i in use], dtype=np.int64)
    return pts, xyz, sigma


def _check_rays(
    obs: Observations, active: np.ndarray, control_pts: np.ndarray, weighted: bool
) -> np.ndarray:
    """(n,) bool points that are unknowns; raises for points with too few rays."""
    rays = np.bincount(obs.point_index[active], minlength=obs.n_points)
    is_control = np.zeros(obs.n_points, bool)
    is_control[control_pts] = True
    weak = np.flatnonzero((rays < 2) & ~is_control)
    if len(weak):
        names = [obs.point_names[j] for j in weak[:5]]
        raise TooFewPointsError(
            f"{len(weak)} points are seen in fewer than 2 images (e.g. {names}); "
            "remove them or add observations"
        )
    return ~is_control if not weighted else np.ones(obs.n_points, bool)


def _solve(
    problem: Problem,
    *,
    solver: str,
    loss: str,
    f_scale: float,
    max_nfev: int,
    tol: float,
    jacobian: str,
) -> tuple[np.ndarray, int, int, str]:
    x0 = problem.x0()
    if solver == "schur_lm":
        lm = levenberg_marquardt(
            problem.residuals,
            problem.jacobian,
            x0,
            problem.n_camera_params,
            loss=loss,
            f_scale=f_scale,
            max_nfev=max_nfev,
            tol=tol,
        )
        if not lm.converged:
            raise BundleConvergenceError(
                f"bundle adjustment did not converge: {lm.message}; raise `max_nfev` or "
                "improve the start values"
            )
        return lm.x, lm.nfev, lm.njev, lm.message
    if jacobian == "analytic":
        kw: dict[str, object] = {"jac": problem.jacobian}
    else:
        kw = {"jac": "2-point", "jac_sparsity": problem.sparsity()}
    sol = least_squares(
        problem.residuals,
        x0,
        method="trf",
        tr_solver="lsmr",
        tr_options={"atol": 1e-12, "btol": 1e-12},
        x_scale="jac",
        loss=loss,
        f_scale=f_scale,
        max_nfev=max_nfev,
        ftol=tol,
        xtol=tol,
        gtol=tol,
        **kw,
    )
    if sol.status == 0:
        raise BundleConvergenceError(
            f"bundle adjustment did not converge in {sol.nfev} evaluations "
            f"(cost {sol.cost:.4g}); raise `max_nfev` or improve the start values"
        )
    njev = int(sol.njev) if sol.njev is not None else 0
    return np.asarray(sol.x), int(sol.nfev), njev, str(sol.message)


def bundle_adjust(
    cameras: Sequence[Camera],
    points: np.ndarray,
    obs: Observations,
    *,
    intrinsics: IntrinsicsMode = "fixed",
    refine: Sequence[str] = DEFAULT_REFINE,
    loss: Loss = "linear",
    f_scale_px: float = 1.0,
    control: ControlPoints | None = None,
    gauge: str = "fix_first_camera_and_scale",
    sigma_px: float = 1.0,
    reject_sigma: float | None = None,
    max_rounds: int = 3,
    max_nfev: int = 200,
    tol: float = 1e-10,
    solver: Literal["schur_lm", "scipy_trf"] = "schur_lm",
    jacobian: Literal["analytic", "finite_difference"] = "analytic",
) -> BundleResult:
    """Refine camera poses, points and (optionally) intrinsics by bundle adjustment.

    Args:
        cameras: posed cameras with start values, matched to ``obs.camera_names`` by
            ``Camera.name``; each needs >= 3 observations.
        points: (n, 3) float64 start points in ``obs.point_names`` order, world unit.
        obs: m measured (distorted) pixels; ``obs.sigma`` (px) sets their weights.
        intrinsics: ``"fixed"`` (poses and points only), ``"shared"`` (one camera model for
            all: the first camera's intrinsics, with ``refine`` estimated; all cameras must have
            the same image size) or ``"per_camera"``.
        refine: the intrinsics estimated (``f, cx, cy, k1, k2, p1, p2, k3``); ``f`` moves
            ``fx`` and ``fy`` together (their ratio and the skew are held).
        loss: ``"linear"`` (least squares) or a robust loss of scipy's ``least_squares``.
        f_scale_px: the robust loss's inlier scale, px (for an observation of ``sigma_px``).
        control: control points (datum); see the module docstring. ``gauge`` is then unused.
        gauge: datum without control: ``"fix_first_camera_and_scale"``.
        sigma_px: a-priori standard deviation of an observation of unit weight, px.
        reject_sigma: if set (k), reject observations with residual > k sigma0 and re-run.
        max_rounds: most rejection rounds.
        max_nfev: most residual evaluations per round.
        tol: relative cost decrease at which the solver stops (``ftol``, ``xtol`` and ``gtol``
            for ``scipy_trf``).
        solver: ``"schur_lm"`` (Levenberg-Marquardt with exact Schur-complement steps) or
            ``"scipy_trf"`` (``scipy.optimize.least_squares``, sparse trf with LSMR).
        jacobian: ``"analytic"`` or, with ``scipy_trf`` only, ``"finite_difference"`` (2-point
            differences grouped by the sparsity pattern; for comparison).

    Returns:
        :class:`BundleResult` with the refined cameras and points, sigma0 (px), residuals,
        RMS and covariances.

    Raises:
        ValidationError: bad shapes or options, NaN, a camera without observations.
        TooFewPointsError: fewer observations than unknowns, points with < 2 rays, < 3 control
            points.
        DegenerateGeometryError: points behind a camera, singular normal matrix, collinear
            control points.
        BundleConvergenceError: no convergence within ``max_nfev``.
    """
    if not isinstance(obs, Observations):
        raise ValidationError(f"`obs` must be Observations, got {type(obs).__name__}")
    refined = _check_options(intrinsics, refine, loss, gauge)
    if solver not in ("schur_lm", "scipy_trf"):
        raise ValidationError(f"`solver` must be 'schur_lm' or 'scipy_trf', got {solver!r}")
    if jacobian not in ("analytic", "finite_difference"):
        raise ValidationError(
            f"`jacobian` must be 'analytic' or 'finite_difference', got {jacobian!r}"
        )
    if jacobian == "finite_difference" and solver != "scipy_trf":
        raise ValidationError("`jacobian='finite_difference'` needs `solver='scipy_trf'`")
    sigma_ref = check_positive(sigma_px, "sigma_px")
    f_scale = check_positive(f_scale_px, "f_scale_px")
    if reject_sigma is not None:
        reject_sigma = check_positive(reject_sigma, "reject_sigma")
    for name, value in (("max_rounds", max_rounds), ("max_nfev", max_nfev)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise ValidationError(f"`{name}` must be an integer >= 0, got {value!r}")
    tol = check_positive(tol, "tol")
    cams = tuple(cameras)
    if not cams:
        raise ValidationError("`cameras` must hold at least one camera")
    X = np.array(check_array(points, "points", shape=(obs.n_points, 3), dtype=np.float64))
    cam_of_obs = _match_cameras(cams, obs)
    if intrinsics == "shared" and len({(c.width, c.height) for c in cams}) > 1:
        raise ValidationError("`intrinsics='shared'` needs cameras with the same image size")
    if control is None and len(cams) < 2:
        raise TooFewPointsError("without control points bundle adjustment needs >= 2 cameras")
    ctrl_pts, ctrl_xyz, ctrl_sigma = _control_setup(control, obs)
    if control is not None and ctrl_sigma is None:
        X[ctrl_pts] = ctrl_xyz
    weights = sigma_ref / (obs.sigma if obs.sigma is not None else np.full(len(obs), sigma_ref))
    uv = np.asarray(obs.uv)
    R0 = np.stack([c.R for c in cams])
    C0 = np.stack([c.center for c in cams])
    table = camera_table(cams, shared=intrinsics == "shared")

    if control is None:
        extent = float(np.ptp(X, axis=0).max()) if len(X) else 1.0
        if np.linalg.norm(C0[1] - C0[0]) <= 1e-9 * max(extent, 1e-300):
            raise DegenerateGeometryError(
                f"cameras {cams[0].name!r} and {cams[1].name!r} share a projection centre: "
                "the gauge fixes the scale by their baseline; put a camera with a baseline "
                "second, or give control points"
            )
    depth = np.einsum("mij,mj->mi", R0[cam_of_obs], X[obs.point_index] - C0[cam_of_obs])[:, 2]
    behind = depth <= 0
    if behind.any():
        per = np.bincount(cam_of_obs[behind], minlength=len(cams))
        worst = [f"{cams[i].name!r}: {per[i]}" for i in np.argsort(-per)[:3] if per[i]]
        raise DegenerateGeometryError(
            f"{int(behind.sum())} observed points lie behind their camera at the start "
            f"({', '.join(worst)}); check the start poses (world-to-camera R, t) and points"
        )

    active = np.ones(len(obs), bool)
    estimated = _check_rays(obs, active, ctrl_pts, ctrl_sigma is not None)
    nfev = njev = 0
    message = ""
    t_start = time.perf_counter()
    for round_ in range(max_rounds + 1):
        problem = build_problem(
            R0=R0,
            C0=C0,
            table=table,
            X0=X,
            cam_of_obs=cam_of_obs[active],
            pt_of_obs=obs.point_index[active],
            uv=uv[active],
            weights=weights[active],
            intrinsics=intrinsics,
            refine=refined,
            estimated=estimated,
            control_pts=ctrl_pts if ctrl_sigma is not None else np.zeros(0, np.int64),
            control_xyz=ctrl_xyz,
            control_weight=None if ctrl_sigma is None else sigma_ref / ctrl_sigma,
            gauge=control is None,
            names=tuple(c.name for c in cams),
        )
        if problem.n_rows <= problem.n_params:
            raise TooFewPointsError(
                f"{problem.n_rows} observations (2 per image point, 3 per weighted control "
                f"point) for {problem.n_params} unknowns ({problem.describe()}): add images "
                "or points, or refine fewer intrinsics"
            )
        x, fe, je, message = _solve(
            problem,
            solver=solver,
            loss=loss,
            f_scale=f_scale,
            max_nfev=max_nfev,
            tol=tol,
            jacobian=jacobian,
        )
        nfev, njev = nfev + fe, njev + je
        problem, x = problem.rebased(x)
        R0, C0, table, X = problem.R0, problem.C0, problem.table, problem.X0
        r = problem.residuals(x)
        w_irls = robust_rho((r / f_scale) ** 2, loss)[1]
        dof = problem.n_rows - problem.n_params
        sigma0 = float(np.sqrt(np.sum(w_irls * r * r) / dof))
        if reject_sigma is None or round_ == max_rounds:
            break
        v = (_project_all(obs, cam_of_obs, R0, C0, table, X) - uv) * weights[:, None]
        bad = active & (np.linalg.norm(v, axis=1) > reject_sigma * sigma0)
        if not bad.any():
            break
        active &= ~bad
        active, estimated = _drop_weak_points(obs, active, estimated, ctrl_pts)
        left = np.bincount(cam_of_obs[active], minlength=len(cams))
        if left.min() < 3:
            raise TooFewPointsError(
                f"after rejecting outliers camera {cams[int(np.argmin(left))].name!r} keeps "
                f"{left.min()} observations; a pose needs >= 3 (raise `reject_sigma`)"
            )
    elapsed = time.perf_counter() - t_start

    J = problem.jacobian(x).multiply(np.sqrt(w_irls)[:, None]).tocsr()
    Q_cc, Q_pp = SchurSystem(J, problem.n_camera_params).covariance(problem.labels)
    s2 = sigma0**2
    cov_pts = np.zeros((obs.n_points, 3, 3))
    cov_pts[problem.free_points] = s2 * Q_pp
    dropped = ~estimated & ~np.isin(np.arange(obs.n_points), ctrl_pts)
    cov_pts[dropped] = np.nan
    cov_cam = s2 * Q_cc
    final_cams = problem.cameras(cams)
    res_all = _project_all(obs, cam_of_obs, R0, C0, table, X) - uv
    sq = np.sum(res_all**2, axis=1)
    per_cam = np.bincount(cam_of_obs[active], weights=sq[active], minlength=len(cams))
    n_cam = np.bincount(cam_of_obs[active], minlength=len(cams))
    with np.errstate(invalid="ignore", divide="ignore"):
        camera_rms = np.sqrt(per_cam / n_cam)
    return BundleResult(
        cameras=final_cams,
        points=frozen(X),
        point_names=obs.point_names,
        sigma0=sigma0,
        residuals=frozen(res_all),
        rms=float(np.sqrt(sq[active].mean())),
        camera_rms=frozen(camera_rms),
        inliers=frozen(active.copy()),
        point_estimated=frozen(problem.free_points.copy()),
        point_covariance=frozen(cov_pts),
        pose_covariance=frozen(problem.pose_covariance(cov_cam)),
        intrinsics_names=refined,
        intrinsics_covariance=frozen(problem.intrinsics_covariance(cov_cam)),
        camera_covariance=frozen(cov_cam),
        camera_parameter_labels=problem.labels,
        intrinsics=intrinsics,
        datum="control" if control is not None else "fix_first_camera_and_scale",
        n_observations=problem.n_rows,
        n_unknowns=problem.n_params,
        n_rejected=int((~active).sum()),
        nfev=nfev,
        njev=njev,
        time_s=elapsed,
        message=message,
    )


def _project_all(
    obs: Observations,
    cam_of_obs: np.ndarray,
    R: np.ndarray,
    C: np.ndarray,
    table: np.ndarray,
    X: np.ndarray,
) -> np.ndarray:
    """(m, 2) projections of every observation's point in its camera, px."""
    return project(X[obs.point_index], R[cam_of_obs], C[cam_of_obs], table[cam_of_obs])


def _drop_weak_points(
    obs: Observations, active: np.ndarray, estimated: np.ndarray, ctrl_pts: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Drop points left with < 2 rays (not control) and their remaining observations."""
    rays = np.bincount(obs.point_index[active], minlength=obs.n_points)
    is_control = np.zeros(obs.n_points, bool)
    is_control[ctrl_pts] = True
    weak = (rays < 2) & ~is_control
    active = active & ~weak[obs.point_index]
    return active, estimated & ~weak
