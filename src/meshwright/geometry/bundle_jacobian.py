"""Projection through posed Brown-distortion cameras with analytic derivatives, vectorised over
observations: the Jacobian blocks of bundle adjustment (:mod:`meshwright.geometry.bundle`).

Parameterisation (per observation ``k`` of point ``X`` in a camera with reference rotation
``R0``, rotation increment ``w`` and projection centre ``C``)::

    x_c = exp([w]x) R0 (X - C)                      camera frame (OpenCV: x right, y down, z fwd)
    (x, y) = (x_c / z_c, y_c / z_c)                 normalised
    (x_d, y_d) = Brown(x, y; k1, k2, p1, p2, k3)    as in :mod:`meshwright.core.camera`
    u = fx x_d + s y_d + cx,  v = fy y_d + cy,  fx = f,  fy = a f   (a = fy / fx, held fixed)

Derivatives (``J_l`` is the left Jacobian of SO(3); ``exp(w + d) ~ exp(J_l(w) d) exp(w)``)::

    d x_c / d w = -[x_c]x J_l(w),   d x_c / d C = -R,   d x_c / d X = R

chained through ``d(x, y)/d x_c``, the 2 x 2 distortion Jacobian and ``[[fx, s], [0, fy]]``;
the intrinsic derivatives are those of ``u, v`` w.r.t. ``f, cx, cy, k1, k2, p1, p2, k3``.
The seed's forward intersection drops the derivatives of the correction terms; here they are
kept (self-calibration estimates them). Hand-written: no maintained Python library exposes
these per-observation blocks (OpenCV's ``projectPoints`` Jacobian is per view and lacks the
point derivatives); the tests check every block against central finite differences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Names of the intrinsic parameters a bundle adjustment can refine, in column order.
INTRINSIC_NAMES = ("f", "cx", "cy", "k1", "k2", "p1", "p2", "k3")

#: Column order of the per-camera intrinsic table: fx, fy, skew, cx, cy, k1, k2, p1, p2, k3.
TABLE_NAMES = ("fx", "fy", "s", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


def skew_matrices(v: np.ndarray) -> np.ndarray:
    """(n, 3) vectors to (n, 3, 3) cross-product matrices ``[v]x`` (``[v]x a = v x a``)."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -v[:, 2], v[:, 1]
    out[:, 1, 0], out[:, 1, 2] = v[:, 2], -v[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -v[:, 1], v[:, 0]
    return out


def rotvec_to_matrix(w: np.ndarray) -> np.ndarray:
    """(n, 3) rotation vectors (radians) to (n, 3, 3) rotation matrices (Rodrigues)."""
    theta = np.linalg.norm(w, axis=1)
    K = skew_matrices(w)
    K2 = K @ K
    small = theta < 1e-6
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * K2


def left_jacobian(w: np.ndarray) -> np.ndarray:
    """(n, 3) rotation vectors to (n, 3, 3) left Jacobians of SO(3).

    ``J_l(w) = I + (1 - cos t) / t² [w]x + (t - sin t) / t³ [w]x²`` with ``t = |w|``, so that
    ``exp(w + d) = exp(J_l(w) d) exp(w)`` to first order in ``d``.
    """
    theta = np.linalg.norm(w, axis=1)
    K = skew_matrices(w)
    K2 = K @ K
    small = theta < 1e-5
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (safe - np.sin(safe)) / safe**3)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * K2


@dataclass(frozen=True, eq=False)
class ProjectionDerivatives:
    """Pixels and their derivatives for m observations.

    Attributes:
        uv: (m, 2) float64 projected pixels.
        depth: (m,) float64 camera-frame z, world unit.
        d_rotation: (m, 2, 3) px / rad, w.r.t. the rotation increment ``w``.
        d_centre: (m, 2, 3) px / world unit, w.r.t. the projection centre ``C``.
        d_point: (m, 2, 3) px / world unit, w.r.t. the world point ``X``.
        d_intrinsics: (m, 2, 8) w.r.t. :data:`INTRINSIC_NAMES` (px / px for f, cx, cy; px per
            unit coefficient for the distortion terms).
    """

    uv: np.ndarray
    depth: np.ndarray
    d_rotation: np.ndarray
    d_centre: np.ndarray
    d_point: np.ndarray
    d_intrinsics: np.ndarray


def project(X: np.ndarray, R: np.ndarray, C: np.ndarray, intr: np.ndarray) -> np.ndarray:
    """Project m world points, each through its own camera.

    Args:
        X: (m, 3) float64 world points, world unit.
        R: (m, 3, 3) float64 world-to-camera rotations.
        C: (m, 3) float64 projection centres, world unit.
        intr: (m, 10) float64 intrinsic table rows (:data:`TABLE_NAMES`).

    Returns:
        (m, 2) float64 pixels (NaN where the point is not in front of the camera).
    """
    xc = np.einsum("mij,mj->mi", R, X - C, optimize=False)
    z = xc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(z > 0, xc[:, 0] / z, np.nan)
        y = np.where(z > 0, xc[:, 1] / z, np.nan)
    xd, yd, *_ = _distort(x, y, intr)
    return np.stack(
        [intr[:, 0] * xd + intr[:, 2] * yd + intr[:, 3], intr[:, 1] * yd + intr[:, 4]], 1
    )


def _distort(
    x: np.ndarray, y: np.ndarray, intr: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    k1, k2, p1, p2, k3 = (intr[:, i] for i in range(5, 10))
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd, r2, radial


def project_with_derivatives(
    X: np.ndarray, R: np.ndarray, C: np.ndarray, Jl: np.ndarray, intr: np.ndarray
) -> ProjectionDerivatives:
    """Project m observations and differentiate (see the module docstring).

    Args:
        X: (m, 3) float64 world points, world unit.
        R: (m, 3, 3) float64 current world-to-camera rotations ``exp([w]x) R0``.
        C: (m, 3) float64 projection centres, world unit.
        Jl: (m, 3, 3) float64 left Jacobians ``J_l(w)`` of the rotation increments.
        intr: (m, 10) float64 intrinsic table rows (:data:`TABLE_NAMES`).

    Returns:
        :class:`ProjectionDerivatives`; rows whose point is not in front of the camera hold
        NaN (the caller rejects them).
    """
    m = len(X)
    xc = np.einsum("mij,mj->mi", R, X - C, optimize=False)
    z = xc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        iz = np.where(z > 0, 1.0 / z, np.nan)
    x, y = xc[:, 0] * iz, xc[:, 1] * iz
    fx, fy, s, cx, cy, k1, k2, p1, p2, k3 = (intr[:, i] for i in range(10))
    xd, yd, r2, radial = _distort(x, y, intr)
    uv = np.stack([fx * xd + s * yd + cx, fy * yd + cy], axis=1)

    # d(xd, yd) / d(x, y)
    drad = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    a = radial + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
    b = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
    d = radial + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
    # d(u, v) / d(x, y) = [[fx, s], [0, fy]] @ [[a, b], [b, d]]
    g00, g01 = fx * a + s * b, fx * b + s * d
    g10, g11 = fy * b, fy * d
    # d(x, y) / d x_c = [[iz, 0, -x iz], [0, iz, -y iz]]
    D = np.empty((m, 2, 3))
    D[:, 0, 0], D[:, 0, 1], D[:, 0, 2] = g00 * iz, g01 * iz, -(g00 * x + g01 * y) * iz
    D[:, 1, 0], D[:, 1, 1], D[:, 1, 2] = g10 * iz, g11 * iz, -(g10 * x + g11 * y) * iz

    d_point = D @ R
    d_rotation = -(D @ skew_matrices(xc)) @ Jl

    aspect = fy / fx
    di = np.zeros((m, 2, 8))
    di[:, 0, 0], di[:, 1, 0] = xd, aspect * yd  # fx = f, fy = a f, skew s held
    di[:, 0, 1] = 1.0
    di[:, 1, 2] = 1.0
    # distortion coefficients: d(xd, yd) / d coeff, then through [[fx, s], [0, fy]]
    coeff = (
        (x * r2, y * r2),  # k1
        (x * r2 * r2, y * r2 * r2),  # k2
        (2.0 * x * y, r2 + 2.0 * y * y),  # p1
        (r2 + 2.0 * x * x, 2.0 * x * y),  # p2
        (x * r2**3, y * r2**3),  # k3
    )
    for col, (ex, ey) in zip((3, 4, 5, 6, 7), coeff, strict=True):
        di[:, 0, col] = fx * ex + s * ey
        di[:, 1, col] = fy * ey
    return ProjectionDerivatives(uv, z, d_rotation, -d_point, d_point, di)
