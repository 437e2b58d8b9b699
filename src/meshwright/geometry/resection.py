"""Spatial resection: the pose of a camera of known intrinsics from 3D control points.

Seed 000 (texture mapping, "for uncalibrated image data"): select a few points in the 3D model
and in the texture image, then "calibrate the camera by spatial resection using the 3D points as
control points". Here:

1. Start value: OpenCV's PnP on undistorted normalised image coordinates (so skew and Brown
   distortion of ``Camera`` are honoured exactly): ``cv2.solvePnP`` with ``SOLVEPNP_SQPNP``
   (globally optimal, >= 3 points, planar or not), or ``cv2.solvePnPRansac`` when ``robust``.
2. Gauss-Newton / Levenberg-Marquardt refinement (``scipy.optimize.least_squares``) of the six
   pose parameters (rotation vector, translation) on the reprojection error in pixels, with the
   analytic Jacobian of ``cv2.projectPoints`` (corrected for skew, see
   :func:`project_with_jacobian`).
3. Precision: residuals ``v`` (pixels), ``sigma0² = vᵀ W v / (2n - 6)`` with
   ``W = diag(1 / sigma_px²)``, pose covariance ``sigma0² (Jᵀ W J)⁻¹`` (6 x 6, rotation vector
   in radians then translation in the world unit), and the covariance of the projection centre
   ``C = -Rᵀ t`` by linear propagation with the analytic Rodrigues derivative (``cv2.Rodrigues``).

Hand-written: only the skew correction of OpenCV's projection Jacobian, the covariance
propagation and the checks; projection, PnP and Rodrigues are OpenCV's, least squares scipy's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from scipy.optimize import least_squares

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, check_positive, frozen
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError

POSE_PARAMETER_NAMES = ("rx", "ry", "rz", "tx", "ty", "tz")
"""Order of the pose parameters: rotation vector (radians), translation (world unit)."""

JACOBIAN_COLUMNS = (
    *POSE_PARAMETER_NAMES,
    "fx",
    "fy",
    "cx",
    "cy",
    "k1",
    "k2",
    "p1",
    "p2",
    "k3",
)
"""Columns of :func:`project_with_jacobian`'s Jacobian (OpenCV's ``projectPoints`` order)."""

COLLINEAR_TOL = 1e-9
"""Resection refuses control points whose second principal extent is below this fraction of
the first (all points on one line: the rotation about that line is undetermined)."""

CONDITION_LIMIT = 1e12
"""Largest accepted condition number of the column-scaled normal matrix ``Jᵀ W J``."""


def project_with_jacobian(
    points: np.ndarray,
    rvec: np.ndarray,
    t: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Project points with OpenCV's model and return the analytic Jacobian.

    Args:
        points: (n, 3) float64 world points, world unit.
        rvec: (3,) float64 world-to-camera rotation vector, radians.
        t: (3,) float64 world-to-camera translation, world unit.
        K: (3, 3) float64 intrinsics, pixels; a skew ``K[0, 1]`` is honoured (OpenCV ignores
            it; the ``u`` rows are corrected here: ``u' = u + (s / fy)(v - cy)``).
        dist: (5,) float64 Brown distortion ``k1, k2, p1, p2, k3``.

    Returns:
        pixels (n, 2) float64, and the Jacobian (2n, 15) float64 with rows ``u0, v0, u1, ...``
        and columns :data:`JACOBIAN_COLUMNS` (pixels per parameter unit).
    """
    K = np.asarray(K, dtype=np.float64)
    skew = float(K[0, 1])
    K0 = K.copy()
    K0[0, 1] = 0.0
    uv, J = cv2.projectPoints(
        np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 1, 3),
        np.asarray(rvec, dtype=np.float64).reshape(3, 1),
        np.asarray(t, dtype=np.float64).reshape(3, 1),
        K0,
        np.asarray(dist, dtype=np.float64).reshape(-1),
    )
    uv = uv.reshape(-1, 2)
    J = np.asarray(J, dtype=np.float64)[:, :15].copy()
    if skew != 0.0:
        ratio = skew / K[1, 1]
        uv[:, 0] += ratio * (uv[:, 1] - K[1, 2])
        J[0::2] += ratio * J[1::2]
        # u' = fx x_d + s y_d + cx does not depend on fy or cy.
        J[0::2, JACOBIAN_COLUMNS.index("fy")] = 0.0
        J[0::2, JACOBIAN_COLUMNS.index("cy")] = 0.0
    return uv, J


def rotation_to_rotvec(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix to a (3,) rotation vector in radians (``cv2.Rodrigues``)."""
    return np.asarray(cv2.Rodrigues(np.asarray(R, dtype=np.float64))[0], dtype=np.float64).ravel()


def rotvec_to_rotation(rvec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3,) rotation vector (radians) to the (3, 3) matrix and its (3, 9) derivative.

    The derivative row ``i`` is ``d vec(R) / d rvec_i`` with ``R`` flattened row by row
    (OpenCV's ``Rodrigues`` Jacobian).
    """
    R, dR = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))
    return np.asarray(R, dtype=np.float64), np.asarray(dR, dtype=np.float64)


def center_jacobian(rvec: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(3, 6) derivative of the projection centre ``C = -R(rvec)ᵀ t`` w.r.t. (rvec, t)."""
    R, dR = rotvec_to_rotation(rvec)
    G = np.empty((3, 6))
    for i in range(3):
        # C_k = -sum_j R[j, k] t_j
        G[:, i] = -(dR[i].reshape(3, 3).T @ np.asarray(t, dtype=np.float64))
    G[:, 3:] = -R.T
    return G


def scaled_inverse(N: np.ndarray, what: str) -> np.ndarray:
    """Inverse of a symmetric normal matrix after Jacobi scaling, refusing ill-conditioning.

    Raises:
        DegenerateGeometryError: the scaled condition number exceeds :data:`CONDITION_LIMIT`
            (naming ``what``).
    """
    d = np.sqrt(np.clip(np.diag(N), 1e-300, None))
    Ns = N / np.outer(d, d)
    eig = np.linalg.eigvalsh(Ns)
    if eig[0] <= eig[-1] / CONDITION_LIMIT:
        raise DegenerateGeometryError(
            f"{what}: the parameters are not determined by the observations (normal matrix "
            f"condition {eig[-1] / max(eig[0], 1e-300):.1e} > {CONDITION_LIMIT:.0e}); add "
            "control points spread over the image and in depth"
        )
    return np.asarray(np.linalg.inv(Ns) / np.outer(d, d))


@dataclass(frozen=True, eq=False)
class ResectionResult:
    """Pose of one camera from control points, with its precision.

    Attributes:
        camera: the posed camera (the given intrinsics and distortion, estimated R, t).
        rvec: (3,) float64 world-to-camera rotation vector, radians.
        t: (3,) float64 world-to-camera translation, world unit.
        covariance: (6, 6) float64 a-posteriori covariance ``sigma0² (Jᵀ W J)⁻¹`` of
            ``(rvec, t)``, radians² / world unit², order :data:`POSE_PARAMETER_NAMES`.
        covariance_apriori: (6, 6) float64 ``(Jᵀ W J)⁻¹``: the covariance if ``sigma_px`` is
            the true noise.
        covariance_center: (3, 3) float64 a-posteriori covariance of the projection centre,
            world unit².
        sigma0: a-posteriori standard deviation of unit weight (equals the pixel noise in
            pixels when ``sigma_px = 1``); NaN when the redundancy is 0.
        residuals: (n, 2) float64 reprojection residuals ``projected - observed``, pixels, for
            all points (outliers included).
        rms: root mean square of the inliers' residual lengths, pixels.
        inliers: (n,) bool points used in the refinement (all unless ``robust``).
        redundancy: ``2 n_inliers - 6``.
        depths: (n,) float64 camera-frame depth of every control point, world unit.
    """

    camera: Camera
    rvec: np.ndarray
    t: np.ndarray
    covariance: np.ndarray
    covariance_apriori: np.ndarray
    covariance_center: np.ndarray
    sigma0: float
    residuals: np.ndarray
    rms: float
    inliers: np.ndarray
    redundancy: int
    depths: np.ndarray

    def __post_init__(self) -> None:
        for name in (
            "rvec",
            "t",
            "covariance",
            "covariance_apriori",
            "covariance_center",
            "residuals",
            "inliers",
            "depths",
        ):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name))))

    @property
    def std(self) -> np.ndarray:
        """(6,) standard deviations of ``(rvec, t)``: radians, then world unit."""
        return np.sqrt(np.diag(self.covariance))

    @property
    def center_std(self) -> np.ndarray:
        """(3,) standard deviations of the projection centre, world unit."""
        return np.sqrt(np.diag(self.covariance_center))


def _sigma_vector(sigma_px: Any, n: int) -> np.ndarray:
    if np.ndim(sigma_px) == 0:
        return np.full(n, check_positive(sigma_px, "sigma_px"))
    sig = check_array(sigma_px, "sigma_px", shape=(n,), dtype=np.float64)
    if np.any(sig <= 0):
        raise ValidationError("`sigma_px` must be > 0 pixels")
    return np.asarray(sig)


def check_not_collinear(points: np.ndarray, what: str) -> None:
    """Raise DegenerateGeometryError when (n, 3) ``points`` lie on one line (or coincide)."""
    centred = points - points.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s[0] == 0 or s[1] < COLLINEAR_TOL * s[0]:
        raise DegenerateGeometryError(
            f"{what}: the {len(points)} control points are collinear or coincide; the "
            "orientation about their line is undetermined"
        )


def _start_pose(
    camera: Camera, X: np.ndarray, uv: np.ndarray, robust: bool, threshold_px: float, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xy = camera.pixels_to_normalized(uv)
    bad = ~np.isfinite(xy).all(axis=1)
    if bad.any():
        raise ValidationError(
            f"`pixels`: {int(bad.sum())} observations cannot be undistorted with the camera's "
            "distortion (far outside the image?)"
        )
    obj = np.ascontiguousarray(X.reshape(-1, 1, 3))
    img = np.ascontiguousarray(xy.reshape(-1, 1, 2))
    eye = np.eye(3)
    inliers = np.ones(len(X), dtype=bool)
    if robust:
        cv2.setRNGSeed(seed)
        ok, rvec, tvec, idx = cv2.solvePnPRansac(
            obj,
            img,
            eye,
            None,
            reprojectionError=threshold_px / camera.fx,
            iterationsCount=1000,
            confidence=0.999,
            flags=cv2.SOLVEPNP_SQPNP,
        )
        if not ok or idx is None or len(idx) < 4:
            raise TooFewPointsError(
                f"resection of {camera.name or 'the camera'}: RANSAC found no pose with >= 4 "
                f"inliers within {threshold_px} px"
            )
        inliers = np.zeros(len(X), dtype=bool)
        inliers[np.asarray(idx).ravel()] = True
    else:
        ok, rvec, tvec = cv2.solvePnP(obj, img, eye, None, flags=cv2.SOLVEPNP_SQPNP)
        if not ok:
            ok, rvec, tvec = cv2.solvePnP(obj, img, eye, None, flags=cv2.SOLVEPNP_EPNP)
        if not ok:
            raise DegenerateGeometryError(
                f"resection of {camera.name or 'the camera'}: PnP found no pose"
            )
    return np.asarray(rvec, float).ravel(), np.asarray(tvec, float).ravel(), inliers


def resect(
    camera_intrinsics: Camera,
    points: Any,
    pixels: Any,
    *,
    sigma_px: Any = 1.0,
    robust: bool = False,
    ransac_threshold_px: float = 4.0,
    seed: int = 0,
) -> ResectionResult:
    """Spatial resection: the pose of a camera with known intrinsics from control points.

    Args:
        camera_intrinsics: the camera (``K``, ``dist``, image size and name are used; its pose
            is ignored).
        points: (n, 3) float64 control points, world unit; n >= 4 (6+ recommended).
        pixels: (n, 2) float64 their measured (distorted) pixels in the image.
        sigma_px: a-priori standard deviation of the measurements, pixels: a scalar or (n,).
        robust: start with RANSAC (``cv2.solvePnPRansac``) and refine on its inliers only.
        ransac_threshold_px: RANSAC inlier threshold, pixels.
        seed: seeds OpenCV's RANSAC sampling.

    Returns:
        :class:`ResectionResult` with the posed camera, residuals, sigma0 and covariances.

    Raises:
        ValidationError: wrong shapes, NaN, mismatched counts.
        TooFewPointsError: fewer than 4 points (or inliers).
        DegenerateGeometryError: collinear control points, an ill-conditioned pose, or
            control points behind the camera.

    Example:
        >>> from meshwright.synth import intrinsics, look_at
        >>> cam = look_at(intrinsics(640, 480), (0.3, -1.0, 0.8), (0.0, 0.0, 0.1))
        >>> X = np.random.default_rng(0).uniform(-0.2, 0.2, (8, 3))
        >>> res = resect(cam, X, cam.project(X))
        >>> bool(np.allclose(res.camera.center, cam.center, atol=1e-9))
        True
    """
    if not isinstance(camera_intrinsics, Camera):
        raise ValidationError(
            f"`camera_intrinsics` must be a Camera, got {type(camera_intrinsics).__name__}"
        )
    cam = camera_intrinsics
    X = np.array(check_array(points, "points", shape=(None, 3), dtype=np.float64))
    n = len(X)
    uv = np.array(check_array(pixels, "pixels", shape=(n, 2), dtype=np.float64))
    label = f"resection of {cam.name!r}" if cam.name else "resection"
    if n < 4:
        raise TooFewPointsError(
            f"{label} needs at least 4 control points (6 or more recommended), got {n}"
        )
    sig = _sigma_vector(sigma_px, n)
    check_not_collinear(X, label)
    rvec, t, inliers = _start_pose(
        cam, X, uv, robust, check_positive(ransac_threshold_px, "ransac_threshold_px"), seed
    )
    Xi, uvi, wi = X[inliers], uv[inliers], 1.0 / sig[inliers]

    def residual(p: np.ndarray) -> np.ndarray:
        proj, _ = project_with_jacobian(Xi, p[:3], p[3:], cam.K, cam.dist)
        return np.asarray(((proj - uvi) * wi[:, None]).ravel())

    def jacobian(p: np.ndarray) -> np.ndarray:
        _, J = project_with_jacobian(Xi, p[:3], p[3:], cam.K, cam.dist)
        return np.asarray(J[:, :6] * np.repeat(wi, 2)[:, None])

    sol = least_squares(
        residual, np.concatenate([rvec, t]), jac=jacobian, method="lm", xtol=1e-15, ftol=1e-15
    )
    if not sol.success or not np.all(np.isfinite(sol.x)):
        raise DegenerateGeometryError(f"{label}: the refinement did not converge: {sol.message}")
    p = sol.x
    R, _ = rotvec_to_rotation(p[:3])
    posed = cam.replace(R=R, t=p[3:])
    depths = (X @ R.T + p[3:])[:, 2]
    behind = np.flatnonzero(inliers & (depths <= 0))
    if behind.size:
        raise DegenerateGeometryError(
            f"{label}: {behind.size} of {int(inliers.sum())} control points lie behind the "
            f"camera (indices {behind[:8].tolist()}); check the point-to-pixel pairing"
        )
    proj_all, _ = project_with_jacobian(X, p[:3], p[3:], cam.K, cam.dist)
    residuals = proj_all - uv
    J = jacobian(p)
    Q = scaled_inverse(J.T @ J, label)
    redundancy = 2 * int(inliers.sum()) - 6
    v = residual(p)
    sigma0 = float(np.sqrt(v @ v / redundancy)) if redundancy > 0 else float("nan")
    cov = (sigma0**2 if redundancy > 0 else 1.0) * Q
    G = center_jacobian(p[:3], p[3:])
    rms = float(np.sqrt(np.mean(np.sum(residuals[inliers] ** 2, axis=1))))
    return ResectionResult(
        camera=posed,
        rvec=p[:3].copy(),
        t=p[3:].copy(),
        covariance=cov,
        covariance_apriori=Q,
        covariance_center=G @ cov @ G.T,
        sigma0=sigma0,
        residuals=residuals,
        rms=rms,
        inliers=inliers,
        redundancy=redundancy,
        depths=depths,
    )
