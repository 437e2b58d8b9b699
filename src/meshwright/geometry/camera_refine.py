"""Nonlinear refinement of cameras on known 3D points: pose, intrinsics and Brown distortion.

The step after a linear calibration (the DLT of :mod:`meshwright.geometry.dlt`): minimise the
reprojection error in pixels over each camera's rotation vector and translation, its fx, fy,
cx, cy (zero skew) and chosen distortion terms (k1, k2, p1, p2, k3), per camera or shared by
all cameras (one physical camera moved around), with the 3D points held fixed.

``scipy.optimize.least_squares`` (Levenberg-Marquardt) with the analytic Jacobian of
``cv2.projectPoints``; precision as in a Gauss-Markov model: residuals ``v``,
``sigma0² = vᵀ W v / (2k - u)`` (``W = diag(1 / sigma²)``, ``u`` the number of parameters),
covariance ``sigma0² (Jᵀ W J)⁻¹``. Hand-written: only the parameter packing and the
bookkeeping around those libraries.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from meshwright.core.camera import DISTORTION_NAMES, Camera
from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.geometry.resection import (
    JACOBIAN_COLUMNS,
    POSE_PARAMETER_NAMES,
    project_with_jacobian,
    rotation_to_rotvec,
    rotvec_to_rotation,
    scaled_inverse,
)

DEFAULT_DISTORTION = ("k1", "k2", "p1", "p2")
"""Distortion terms refined by ``distortion=True``."""


def distortion_names(distortion: bool | Sequence[str] | None) -> tuple[str, ...]:
    """The distortion terms selected by ``distortion`` (True: k1, k2, p1, p2; False: none;
    or names from ``("k1", "k2", "p1", "p2", "k3")``), in the model's order.

    Raises:
        ValidationError: unknown or repeated names.
    """
    if distortion is True:
        return DEFAULT_DISTORTION
    if distortion is False or distortion is None:
        return ()
    names = (distortion,) if isinstance(distortion, str) else tuple(str(d) for d in distortion)
    unknown = [d for d in names if d not in DISTORTION_NAMES]
    if unknown or len(set(names)) != len(names):
        raise ValidationError(
            f"`distortion` must be True, False or distinct names from {DISTORTION_NAMES}, "
            f"got {distortion!r}"
        )
    return tuple(d for d in DISTORTION_NAMES if d in names)


@dataclass(frozen=True, eq=False)
class CameraRefinement:
    """Refined cameras with their precision.

    Attributes:
        cameras: the refined cameras (zero skew, the selected distortion terms).
        parameter_names: names of each camera's parameters, the order of ``covariances``:
            ``rx, ry, rz`` (radians), ``tx, ty, tz`` (world unit), ``fx, fy, cx, cy``
            (pixels), then the distortion terms (unitless).
        covariances: one (p, p) float64 a-posteriori covariance per camera (with shared
            intrinsics: the joint block of this camera's pose and the shared intrinsics).
        sigma0: per camera, the a-posteriori standard deviation of unit weight (pixels when
            ``sigma`` is 1 px); with shared intrinsics the joint value for every camera.
        residuals: (k, 2) float64 ``projected - observed`` pixels, in the input's order.
        sigma0_total: the joint a-posteriori standard deviation of unit weight.
        redundancy: number of observation equations minus parameters.
    """

    cameras: tuple[Camera, ...]
    parameter_names: tuple[str, ...]
    covariances: tuple[np.ndarray, ...]
    sigma0: tuple[float, ...]
    residuals: np.ndarray
    sigma0_total: float
    redundancy: int

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "covariances", tuple(frozen(np.asarray(c)) for c in self.covariances)
        )
        object.__setattr__(self, "residuals", frozen(np.asarray(self.residuals)))

    def std(self, camera: int) -> dict[str, float]:
        """Standard deviations of one camera's parameters, by name."""
        sd = np.sqrt(np.diag(self.covariances[camera]))
        return dict(zip(self.parameter_names, sd.tolist(), strict=True))


def refine_cameras(
    cameras: Sequence[Camera],
    points: Any,
    camera_index: Any,
    point_index: Any,
    pixels: Any,
    *,
    sigma: Any = None,
    distortion: bool | Sequence[str] = True,
    shared_intrinsics: bool = False,
) -> CameraRefinement:
    """Minimise the reprojection error over poses, intrinsics and distortion; points fixed.

    Starts from the given cameras (their skew is dropped, their distortion is kept for the
    selected terms and zeroed for the others).

    Args:
        cameras: m start cameras (e.g. from the DLT).
        points: (n, 3) float64 fixed 3D points, world unit.
        camera_index: (k,) int64 camera of each observation, 0..m-1.
        point_index: (k,) int64 point of each observation, 0..n-1.
        pixels: (k, 2) float64 observed (distorted) pixels.
        sigma: (k,) float64 a-priori standard deviations, pixels, or None (1 px).
        distortion: see :func:`distortion_names`.
        shared_intrinsics: one K and distortion for all cameras (start: the mean of the
            cameras' fx, fy, cx, cy and the first camera's distortion).

    Returns:
        :class:`CameraRefinement`.

    Raises:
        TooFewPointsError: no more observation equations than parameters (overall or, without
            shared intrinsics, for one camera).
        DegenerateGeometryError: parameters not determined by the observations, or a camera
            that diverges to an invalid one.
    """
    cams = list(cameras)
    for i, c in enumerate(cams):
        if not isinstance(c, Camera):
            raise ValidationError(f"`cameras[{i}]` must be a Camera, got {type(c).__name__}")
    m = len(cams)
    X = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    ci = np.asarray(check_array(camera_index, "camera_index", shape=(None,), dtype=np.int64))
    k = len(ci)
    pi = np.asarray(check_array(point_index, "point_index", shape=(k,), dtype=np.int64))
    uv = check_array(pixels, "pixels", shape=(k, 2), dtype=np.float64)
    if k and (ci.min() < 0 or ci.max() >= m or pi.min() < 0 or pi.max() >= len(X)):
        raise ValidationError("`camera_index` / `point_index` out of range")
    sig = np.ones(k) if sigma is None else check_array(sigma, "sigma", shape=(k,), dtype=np.float64)
    if k and np.min(sig) <= 0:
        raise ValidationError("`sigma` must be > 0 pixels")
    dist_names = distortion_names(distortion)
    intr_names = ("fx", "fy", "cx", "cy", *dist_names)
    intr_cols = [JACOBIAN_COLUMNS.index(n) for n in intr_names]
    dist_pos = [DISTORTION_NAMES.index(d) for d in dist_names]
    n_intr = len(intr_names)
    per = 6 if shared_intrinsics else 6 + n_intr
    offset = n_intr if shared_intrinsics else 0
    sel = [np.flatnonzero(ci == i) for i in range(m)]

    def intrinsics_of(c: Camera) -> np.ndarray:
        return np.concatenate([[c.fx, c.fy, c.cx, c.cy], c.dist[dist_pos]])

    blocks: list[np.ndarray] = []
    if shared_intrinsics:
        start = np.mean([intrinsics_of(c) for c in cams], axis=0)
        start[4:] = intrinsics_of(cams[0])[4:]
        blocks.append(start)
    for c in cams:
        blocks.append(np.concatenate([rotation_to_rotvec(c.R), c.t]))
        if not shared_intrinsics:
            blocks.append(intrinsics_of(c))
    x0 = np.concatenate(blocks) if blocks else np.zeros(0)
    n_params = len(x0)
    if 2 * k <= n_params:
        raise TooFewPointsError(
            f"the refinement has {n_params} parameters but only {2 * k} observation equations; "
            "use fewer distortion terms, shared intrinsics or more points"
        )
    if not shared_intrinsics:
        for i, s in enumerate(sel):
            if 2 * len(s) <= per:
                raise TooFewPointsError(
                    f"camera {cams[i].name or i!r}: {len(s)} points give {2 * len(s)} equations "
                    f"for {per} parameters; use fewer distortion terms or shared intrinsics"
                )
    w = 1.0 / np.asarray(sig)
    order = np.concatenate(sel)

    def unpack(x: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        base = offset + i * per
        intr = x[:n_intr] if shared_intrinsics else x[base + 6 : base + 6 + n_intr]
        K = np.array([[intr[0], 0.0, intr[2]], [0.0, intr[1], intr[3]], [0.0, 0.0, 1.0]])
        dist = np.zeros(5)
        dist[dist_pos] = intr[4:]
        return x[base : base + 3], x[base + 3 : base + 6], K, dist

    def evaluate(x: np.ndarray, with_jac: bool) -> tuple[np.ndarray, np.ndarray]:
        res = np.zeros(2 * k)
        J = np.zeros((2 * k, n_params)) if with_jac else np.zeros((0, 0))
        row = 0
        for i, s in enumerate(sel):
            rvec, t, K, dist = unpack(x, i)
            proj, Ji = project_with_jacobian(X[pi[s]], rvec, t, K, dist)
            wr = np.repeat(w[s], 2)
            rows = slice(row, row + 2 * len(s))
            res[rows] = (proj - uv[s]).ravel() * wr
            if with_jac:
                base = offset + i * per
                J[rows, base : base + 6] = Ji[:, :6] * wr[:, None]
                ib = 0 if shared_intrinsics else base + 6
                J[rows, ib : ib + n_intr] = Ji[:, intr_cols] * wr[:, None]
            row += 2 * len(s)
        return res, J

    sol = least_squares(
        lambda x: evaluate(x, False)[0],
        x0,
        jac=lambda x: evaluate(x, True)[1],
        method="lm",
        xtol=1e-14,
        ftol=1e-14,
    )
    what = "camera refinement" + (" (shared intrinsics)" if shared_intrinsics else "")
    if not sol.success or not np.all(np.isfinite(sol.x)):
        raise DegenerateGeometryError(f"{what} did not converge: {sol.message}")
    v, J = evaluate(sol.x, True)
    redundancy = 2 * k - n_params
    sigma0_total = float(np.sqrt(v @ v / redundancy))
    Q_all = scaled_inverse(J.T @ J, what) if shared_intrinsics else None
    refined, covs, sig0s = [], [], []
    row = 0
    for i, c in enumerate(cams):
        rvec, t, K, dist = unpack(sol.x, i)
        rows = slice(row, row + 2 * len(sel[i]))
        row += 2 * len(sel[i])
        if Q_all is not None:
            idx = np.concatenate(
                [np.arange(offset + i * per, offset + (i + 1) * per), np.arange(n_intr)]
            )
            covs.append(sigma0_total**2 * Q_all[np.ix_(idx, idx)])
            sig0s.append(sigma0_total)
        else:
            Ji = J[rows, i * per : (i + 1) * per]
            Q = scaled_inverse(Ji.T @ Ji, f"{what} of camera {c.name or i!r}")
            vi = v[rows]
            s0 = float(np.sqrt(vi @ vi / (len(vi) - per)))
            covs.append(s0**2 * Q)
            sig0s.append(s0)
        try:
            R, _ = rotvec_to_rotation(rvec)
            refined.append(c.replace(K=K, dist=dist, R=R, t=t))
        except ValidationError as exc:
            raise DegenerateGeometryError(
                f"{what} of camera {c.name or i!r} diverged to an invalid camera: {exc}"
            ) from None
    residuals = np.zeros((k, 2))
    residuals[order] = v.reshape(-1, 2) / w[order, None]
    return CameraRefinement(
        cameras=tuple(refined),
        parameter_names=(*POSE_PARAMETER_NAMES, *intr_names),
        covariances=tuple(covs),
        sigma0=tuple(sig0s),
        residuals=residuals,
        sigma0_total=sigma0_total,
        redundancy=redundancy,
    )
