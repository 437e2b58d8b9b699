"""Laser triangulation (seed 004): camera rays through stripe centres meet the laser plane.

A stripe centre ``(u, v)`` (pixels, distorted) is undistorted to the normalised ray
``r = (x, y, 1)``; with the plane ``n·X + d = 0`` (camera frame) the point is
``X = s r``, ``s = -d / (n·r)``.

Precision (first order, vectorised over points): with ``Σ_uv`` the centre's 2x2 covariance and
``C4`` the plane's (4, 4) covariance of ``(n, d)``,

    ∂X/∂r   = s (I - r nᵀ / (n·r))          (3x3, only its x, y columns vary)
    ∂r/∂uv  = the undistortion Jacobian     (2x2, central differences of ``pixels_to_normalized``)
    ∂X/∂n   = -s r rᵀ / (n·r)               ∂X/∂d = -r / (n·r)
    C_X     = J_uv Σ_uv J_uvᵀ + J_p C4 J_pᵀ

``Σ_uv``: the stripe sigma is the centre's standard deviation across the line, measured along
the image axis the extraction scans (per column for a mostly horizontal line, per row for a
mostly vertical one, found from each stripe's principal direction): ``σ²`` on that axis and 0
along the other (the position along the line is the scan index, exact). Option
``sigma_model="isotropic"`` puts ``σ²`` on both axes.

A ray (nearly) parallel to the plane (``|n·r̂| < min_incidence``) or meeting it behind the
camera gives no point: it is dropped and counted in ``meta["dropped_parallel"]`` /
``meta["dropped_behind"]``, never NaN.

Hand-written (numpy): the intersection and the propagation.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.laser.plane import LaserPlaneFit, StripeLike


def _scan_axes(uv: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(n,) 0 when the centre's error lies along u (per-row scan), 1 along v (per-column)."""
    axis = np.ones(len(uv), dtype=np.int64)
    for lab in np.unique(labels):
        sel = labels == lab
        if sel.sum() < 2:
            continue
        q = uv[sel] - uv[sel].mean(axis=0)
        _, V = np.linalg.eigh(q.T @ q)
        t = V[:, 1]  # the line's direction
        axis[sel] = 1 if abs(t[0]) >= abs(t[1]) else 0
    return axis


def triangulate_stripes(
    points: StripeLike,
    camera: Camera,
    plane: LaserPlaneFit,
    *,
    sigma_model: Literal["scan", "isotropic"] = "scan",
    plane_covariance: Literal["residuals", "views", "none"] = "residuals",
    frame: Literal["camera", "world"] = "camera",
    min_incidence: float = 1e-3,
    unit: str | None = None,
) -> PointCloud:
    """3D points of stripe centres on a laser plane, with per-point covariance.

    Args:
        points: stripe centres (``StripePoints``: ``uv`` (n, 2) distorted pixels, ``sigma``
            (n,) px; ``confidence`` and ``stripe`` are carried along when present).
        camera: the calibrated camera the plane belongs to.
        plane: the laser plane in the camera frame.
        sigma_model: how the stripe sigma enters ``Σ_uv`` (module docstring).
        plane_covariance: which plane covariance to propagate (``residuals``: the fit's,
            ``views``: view-clustered, falls back to ``residuals`` when absent; ``none``).
        frame: ``camera`` (the plane's frame) or ``world`` (through ``camera.R, camera.t``).
        min_incidence: smallest ``|n·r̂|`` (cosine between the ray's unit direction and the
            plane normal); rays below it count as parallel to the plane and are dropped.
        unit: the points' unit (default: the plane's).

    Returns:
        PointCloud with attributes ``covariance`` (k, 3, 3) (written to PLY as
        ``cov_xx..cov_zz``), ``sigma`` (RMS of the axes' standard deviations, unit),
        ``confidence``, ``stripe``, ``index`` (row in ``points``); ``meta`` counts the dropped.
    """
    if sigma_model not in ("scan", "isotropic"):
        raise ValidationError(f"`sigma_model` must be 'scan' or 'isotropic', got {sigma_model!r}")
    if plane_covariance not in ("residuals", "views", "none"):
        raise ValidationError(
            f"`plane_covariance` must be 'residuals', 'views' or 'none', got {plane_covariance!r}"
        )
    if frame not in ("camera", "world"):
        raise ValidationError(f"`frame` must be 'camera' or 'world', got {frame!r}")
    uv = np.asarray(points.uv, dtype=np.float64).reshape(-1, 2)
    n_in = len(uv)
    sig = np.broadcast_to(np.asarray(points.sigma, dtype=np.float64), (n_in,))
    conf_src = getattr(points, "confidence", None)
    conf = (
        np.ones(n_in) if conf_src is None else np.broadcast_to(np.asarray(conf_src, float), (n_in,))
    )
    lab_src = getattr(points, "stripe", None)
    labels = (
        np.zeros(n_in, dtype=np.int64)
        if lab_src is None
        else np.broadcast_to(np.asarray(lab_src, dtype=np.int64), (n_in,))
    )
    finite = np.all(np.isfinite(uv), axis=1) & np.isfinite(sig)
    n = plane.normal
    d = plane.d

    h = 0.25  # px, central differences of the undistortion
    du, dv = np.array([h, 0.0]), np.array([0.0, h])
    stack = np.concatenate([uv, uv + du, uv - du, uv + dv, uv - dv])
    xy_all = camera.pixels_to_normalized(np.where(np.isfinite(stack), stack, 0.0))
    xy, xu_p, xu_m, xv_p, xv_m = np.split(xy_all, 5)
    r = np.column_stack([xy, np.ones(n_in)])
    ndr = r @ n
    cos = np.abs(ndr) / np.linalg.norm(r, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -d / ndr
    ok_xy = np.all(np.isfinite(xy), axis=1)
    parallel = finite & ok_xy & ~(cos >= min_incidence)
    behind = finite & ok_xy & ~parallel & ~(s > 0)
    keep = finite & ok_xy & ~parallel & ~behind
    idx = np.flatnonzero(keep)
    r, s, ndr = r[idx], s[idx], ndr[idx]
    X = r * s[:, None]

    # ∂X/∂r (x, y columns) times the undistortion Jacobian
    dXdr = s[:, None, None] * (
        np.eye(3)[None] - r[:, :, None] * n[None, None, :] / ndr[:, None, None]
    )
    Jd = np.stack([(xu_p - xu_m)[idx], (xv_p - xv_m)[idx]], axis=2) / (2 * h)  # (k, 2, 2)
    Juv = np.einsum("kij,kjl->kil", dXdr[:, :, :2], Jd)
    sk = sig[idx]
    if sigma_model == "isotropic":
        S = (sk**2)[:, None, None] * np.eye(2)[None]
    else:
        ax = _scan_axes(uv[idx], labels[idx])
        S = np.zeros((len(idx), 2, 2))
        S[np.arange(len(idx)), ax, ax] = sk**2
    C = np.einsum("kij,kjl,kml->kim", Juv, S, Juv)
    C4 = None
    if plane_covariance == "views":
        C4 = plane.covariance_views if plane.covariance_views is not None else plane.covariance
    elif plane_covariance == "residuals":
        C4 = plane.covariance
    if C4 is not None:
        Jp = np.concatenate(
            [
                -(s / ndr)[:, None, None] * r[:, :, None] * r[:, None, :],
                -(r / ndr[:, None])[:, :, None],
            ],
            axis=2,
        )  # (k, 3, 4)
        C = C + np.einsum("kij,jl,kml->kim", Jp, np.asarray(C4), Jp)
    C = 0.5 * (C + np.transpose(C, (0, 2, 1)))
    if frame == "world":
        R, t = camera.R, camera.t
        X = (X - t) @ R
        C = np.einsum("ji,kjl,lm->kim", R, C, R)
    sigma = np.sqrt(np.clip(np.trace(C, axis1=1, axis2=2), 0.0, None) / 3.0)
    return PointCloud(
        X,
        attributes={
            "covariance": C,
            "sigma": sigma,
            "confidence": np.asarray(conf[idx], dtype=np.float64),
            "stripe": np.asarray(labels[idx], dtype=np.int64),
            "index": idx.astype(np.int64),
        },
        unit=(plane.unit or None) if unit is None else (unit or None),
        meta={
            "dropped_parallel": int(parallel.sum()),
            "dropped_behind": int(behind.sum()),
            "dropped_invalid": int((~(finite & ok_xy)).sum()),
            "frame": frame,
        },
    )
