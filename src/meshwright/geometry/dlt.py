"""The direct linear transformation (DLT) of seed 002, chapter 2.1: its linear algebra.

Seed 002, step by step:

1. Normalisation (eq. 2.1-2.4): the 2D points of each image and the 3D control points are
   translated to their centroid and scaled so that their mean distance from it is sqrt(2)
   (2D) or sqrt(3) (3D): :func:`normalize_points_2d`, :func:`normalize_points_3d`.
2. The 11-parameter linear system (eq. 2.12-2.13) for the projection matrix ``P`` of each
   image, at least 6 points each: :func:`dlt_projection_matrix`, solved by SVD (default) or by
   the seed's normal equations (eq. 2.14), selectable.
3. Decomposition ``P = K [R | T]`` (eq. 2.10) and the camera centre ``P c = 0`` (eq. 2.15):
   :func:`decompose_projection_matrix`, :func:`projection_center`.
4. 3D points from the projection matrices of all images (eq. 2.16): :func:`dlt_triangulate`;
   the iteration around it (and :func:`fit_projective_3d`, which holds its datum) is in
   :func:`meshwright.geometry.dlt_calibration.calibrate_dlt`.
5. Denormalisation (2.1.4): ``P = N2D⁻¹ P_n N3D``.

Hand-written (no library offers the seed's normalised DLT with these checks or the
decomposition with the sign rules below): normalisation, the DLT systems, the decomposition
around ``scipy.linalg.rq``, the vectorised 2.16 triangulation.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
import scipy.linalg

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError

COPLANAR_TOL = 1e-4
"""The DLT refuses control points whose smallest principal extent (after the seed's
normalisation) is below this fraction of the largest: coplanar points leave a 3-dimensional
family of projection matrices that fit them equally well."""

NULLSPACE_TOL = 1e-10
"""The DLT refuses a system whose second-smallest singular value is below this fraction of the
largest (more than one solution: a critical configuration)."""

Solver = Literal["svd", "normal_equations"]


# -- normalisation (eq. 2.1-2.4) ---------------------------------------------------------------
def _normalize(points: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    n, d = points.shape
    if n == 0:
        raise TooFewPointsError(f"`{name}` is empty; normalisation needs points")
    offset = -points.mean(axis=0)  # (2.1): o_x = -sum(x_i) / n, ...
    spread = np.linalg.norm(points + offset, axis=1).sum()
    if not spread > 0:
        raise DegenerateGeometryError(f"`{name}`: all {n} points coincide; nothing to normalise")
    s = math.sqrt(d) * n / spread  # (2.2): s = sqrt(d) n / sum |d_i + o|
    N = np.eye(d + 1)  # (2.3), (2.4)
    N[:d, :d] *= s
    N[:d, d] = s * offset
    return s * (points + offset), N


def normalize_points_2d(pixels: Any) -> tuple[np.ndarray, np.ndarray]:
    """Normalise image points as seed 002 eq. 2.1-2.3.

    Args:
        pixels: (n, 2) float64 image points, pixels.

    Returns:
        the normalised points (n, 2) float64 (centroid 0, mean distance sqrt(2)), and
        ``N2D`` (3, 3) float64 with ``[x_n, 1]ᵀ = N2D [u, v, 1]ᵀ``.

    Raises:
        TooFewPointsError: no points. DegenerateGeometryError: all points coincide.
    """
    uv = check_array(pixels, "pixels", shape=(None, 2), dtype=np.float64)
    return _normalize(np.asarray(uv), "pixels")


def normalize_points_3d(points: Any) -> tuple[np.ndarray, np.ndarray]:
    """Normalise 3D control points as seed 002 eq. 2.1, 2.2 and 2.4.

    Args:
        points: (n, 3) float64 control points, world unit.

    Returns:
        the normalised points (n, 3) float64 (centroid 0, mean distance sqrt(3)), and
        ``N3D`` (4, 4) float64 with ``[X_n, 1]ᵀ = N3D [X, 1]ᵀ``.

    Raises:
        TooFewPointsError: no points. DegenerateGeometryError: all points coincide.
    """
    X = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    return _normalize(np.asarray(X), "points")


# -- the linear system (eq. 2.12-2.14) ---------------------------------------------------------
def _design_matrix(Xn: np.ndarray, uvn: np.ndarray) -> np.ndarray:
    """(2n, 12) rows of eq. 2.12 for the homogeneous unknown (p11 .. p34)."""
    n = len(Xn)
    Xh = np.column_stack([Xn, np.ones(n)])
    A = np.zeros((2 * n, 12))
    A[0::2, 0:4] = Xh
    A[1::2, 4:8] = Xh
    A[0::2, 8:12] = -uvn[:, :1] * Xh
    A[1::2, 8:12] = -uvn[:, 1:] * Xh
    return A


def _check_not_coplanar(Xn: np.ndarray, what: str) -> float:
    """Thickness ratio of (n, 3) points (smallest / largest principal extent); raises
    DegenerateGeometryError below :data:`COPLANAR_TOL` (coplanar or collinear points)."""
    s = np.linalg.svd(Xn - Xn.mean(axis=0), compute_uv=False)
    ratio = float(s[2] / s[0]) if s[0] > 0 else 0.0
    if ratio < COPLANAR_TOL:
        raise DegenerateGeometryError(
            f"{what}: the {len(Xn)} control points are coplanar (thickness {ratio:.1e} of "
            f"their extent < {COPLANAR_TOL:.0e}); the DLT needs points spread in depth. For a "
            "planar target use a homography-based calibration (meshwright.calib) or resection "
            "with known intrinsics"
        )
    return ratio


def dlt_solve(
    X: np.ndarray, uv: np.ndarray, solver: str, what: str
) -> tuple[np.ndarray, float, float]:
    """:func:`dlt_projection_matrix` on checked (n, 3), (n, 2) arrays, naming ``what`` in its
    errors; returns P, the thickness ratio and the condition number of the system."""
    n = len(X)
    if n < 6:
        raise TooFewPointsError(
            f"{what}: the DLT needs at least 6 control points (11 unknowns, 2 equations each), "
            f"got {n}"
        )
    Xn, N3 = _normalize(X, "points")
    uvn, N2 = _normalize(uv, "pixels")
    thickness = _check_not_coplanar(Xn, what)
    A = _design_matrix(Xn, uvn)
    if solver == "svd":
        _, s, Vt = np.linalg.svd(A, full_matrices=False)
        if s[-2] < NULLSPACE_TOL * s[0]:
            raise DegenerateGeometryError(
                f"{what}: the DLT system has more than one solution (singular values "
                f"{s[-2]:.1e}, {s[-1]:.1e} of {s[0]:.1e}); the points are in a critical "
                "configuration"
            )
        Pn = Vt[-1].reshape(3, 4)
        condition = float(s[0] / s[-2])
    elif solver == "normal_equations":
        # Seed eq. 2.13: G p = u with p34 = 1, p = (GᵀG)⁻¹ Gᵀ u (printed as [G Gᵀ]⁻¹ Gᵀ u).
        G = A[:, :11]
        u = -A[:, 11]
        GtG = G.T @ G
        eig = np.linalg.eigvalsh(GtG)
        if eig[0] <= eig[-1] * NULLSPACE_TOL**2:
            raise DegenerateGeometryError(
                f"{what}: the normal equations GᵀG are singular (condition "
                f"{eig[-1] / max(eig[0], 1e-300):.1e}); the points are in a critical "
                "configuration"
            )
        Pn = np.append(np.linalg.solve(GtG, G.T @ u), 1.0).reshape(3, 4)
        condition = float(math.sqrt(eig[-1] / eig[0]))
    else:
        raise ValidationError(f"`solver` must be 'svd' or 'normal_equations', got {solver!r}")
    P = np.linalg.solve(N2, Pn @ N3)  # 2.1.4: P = N2D⁻¹ P_n N3D
    P /= np.linalg.norm(P[2, :3])
    if np.linalg.det(P[:, :3]) < 0:
        P = -P
    return P, thickness, condition


def dlt_projection_matrix(points: Any, pixels: Any, *, solver: Solver = "svd") -> np.ndarray:
    """The projection matrix of one image from >= 6 control points (seed 002, eq. 2.8-2.14).

    Both point sets are normalised first (eq. 2.1-2.4) and the result denormalised (2.1.4).

    ``solver="svd"`` (default) solves the homogeneous system ``A p = 0`` for all 12 entries of
    ``P`` under ``|p| = 1`` by the singular value decomposition of ``A`` (the right singular
    vector of the smallest singular value). ``solver="normal_equations"`` is the seed's
    eq. 2.13-2.14: fix ``p34 = 1`` and solve the 11 unknowns from ``Gᵀ G p = Gᵀ u`` (the seed
    prints ``[G Gᵀ]⁻¹``, a transposition slip). Differences: forming ``GᵀG`` squares the
    condition number of ``G`` and loses that many digits, which the SVD of ``A`` does not;
    fixing ``p34 = 1`` is a different constraint than ``|p| = 1`` (so the two minimise
    slightly different algebraic errors on noisy data) and fails when ``p34 = 0``, i.e. when
    the world origin lies in the camera's principal plane; after the normalisation the origin
    is the points' centroid, which is in front of the camera, so both work here, and they
    agree to ~1e-9 on exact data (measured in the tests).

    Args:
        points: (n, 3) float64 control points, world unit, n >= 6, not coplanar.
        pixels: (n, 2) float64 their image points, pixels.
        solver: ``"svd"`` or ``"normal_equations"``.

    Returns:
        P (3, 4) float64, scaled so that ``|P[2, :3]| = 1`` and ``det P[:, :3] > 0``: then
        ``P[2] @ [X, 1]`` is the depth of X in the camera (world unit).

    Raises:
        TooFewPointsError: fewer than 6 points.
        DegenerateGeometryError: coplanar / collinear points, coincident pixels, or a system
            without a unique solution.
    """
    X = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    uv = check_array(pixels, "pixels", shape=(len(X), 2), dtype=np.float64)
    return dlt_solve(np.asarray(X), np.asarray(uv), solver, "DLT")[0]


# -- decomposition (eq. 2.10, 2.15) ------------------------------------------------------------
def projection_center(P: Any) -> np.ndarray:
    """Camera centre from ``P c = 0`` by the determinants of seed 002 eq. 2.15.

    ``x = det[p2 p3 p4]``, ``y = -det[p1 p3 p4]``, ``z = det[p1 p2 p4]``,
    ``t = -det[p1 p2 p3]`` (``p_j`` the columns of P) and ``c = (x/t, y/t, z/t)``. The seed
    prints each coordinate as a ratio of two such determinants, which does not solve
    ``P c = 0``; these are the cofactors its text describes (Hartley & Zisserman, sec. 6.2.4).

    Args:
        P: (3, 4) float64 projection matrix.

    Returns:
        (3,) float64 centre in world coordinates.

    Raises:
        DegenerateGeometryError: ``det P[:, :3] = 0`` (a camera at infinity).
    """
    M = check_array(P, "P", shape=(3, 4), dtype=np.float64)
    cols = [M[:, j] for j in range(4)]

    def det(i: int, j: int, k: int) -> float:
        return float(np.linalg.det(np.column_stack([cols[i], cols[j], cols[k]])))

    x, y, z, t = det(1, 2, 3), -det(0, 2, 3), det(0, 1, 3), -det(0, 1, 2)
    scale = np.linalg.norm(M[:, :3]) ** 3
    if abs(t) <= 1e-14 * scale:
        raise DegenerateGeometryError(
            "`P` has a singular left 3x3 block: the camera centre is at infinity"
        )
    return np.array([x / t, y / t, z / t])


def decompose_projection_matrix(P: Any, width: int, height: int, *, name: str = "") -> Camera:
    """Split ``P = λ K [R | t]`` (seed 002 eq. 2.10) into a :class:`Camera`.

    RQ decomposition (``scipy.linalg.rq``) of ``P[:, :3]``, then the sign rules: the overall
    sign of P is chosen so that ``det P[:, :3] > 0``; the signs of K's columns (and R's rows)
    so that the diagonal of K is positive; then ``det R = +1`` and a point X is in front of the
    camera exactly when ``P[2] @ [X, 1] > 0``. K is scaled to ``K[2, 2] = 1``; its skew
    ``K[0, 1]`` (pixels) is kept (``Camera`` supports it; a real sensor has ~0).

    Args:
        P: (3, 4) float64 projection matrix, any scale and sign.
        width, height: image size, pixels.
        name: the camera's name.

    Returns:
        Camera with K (3, 3) px, R (3, 3), t (3,) world unit and no distortion, such that
        ``camera.P`` equals P up to scale.

    Raises:
        DegenerateGeometryError: the left 3x3 block is singular (camera at infinity).
    """
    M = np.array(check_array(P, "P", shape=(3, 4), dtype=np.float64))
    A = M[:, :3]
    sv = np.linalg.svd(A, compute_uv=False)
    if sv[0] == 0 or sv[2] < 1e-12 * sv[0]:
        raise DegenerateGeometryError(
            "`P` has a singular left 3x3 block: not a finite projective camera"
        )
    if np.linalg.det(A) < 0:
        M = -M
        A = M[:, :3]
    K, R = scipy.linalg.rq(A)
    D = np.diag(np.sign(np.diag(K)))
    K, R = K @ D, D @ R
    lam = K[2, 2]
    K = K / lam
    t = np.linalg.solve(K, M[:, 3]) / lam
    K = np.triu(K)
    K[2] = (0.0, 0.0, 1.0)
    U, _, Vt = np.linalg.svd(R)
    R = U @ Vt
    return Camera(width, height, K, R=R, t=t, name=name)


# -- 3D points from all views (eq. 2.16) -------------------------------------------------------
def dlt_triangulate(
    projections: Any,
    camera_index: Any,
    point_index: Any,
    pixels: Any,
    *,
    n_points: int | None = None,
    reweight: bool = True,
) -> np.ndarray:
    """Linear triangulation of points seen in several images (seed 002 eq. 2.16), vectorised.

    For each observation ``(u, v)`` of a point in image i the two rows
    ``(p1 - u p3) X = u p34 - p14`` and ``(p2 - v p3) X = v p34 - p24`` (the seed's 2.16 for
    ``p34 = 1``); each point's rows are solved by least squares. With ``reweight`` a second
    pass divides every row by the depth of the first estimate, so the minimised residual is
    the reprojection error in pixels rather than pixels times depth.

    Args:
        projections: (m, 3, 4) float64 projection matrices.
        camera_index: (k,) int64 image of each observation, in 0..m-1.
        point_index: (k,) int64 point of each observation, in 0..n_points-1.
        pixels: (k, 2) float64 observed pixels (ideal: no distortion).
        n_points: number of points (default ``max(point_index) + 1``).
        reweight: the depth-reweighted second pass.

    Returns:
        (n_points, 3) float64 points, world unit; NaN for points seen in fewer than 2 images.

    Raises:
        DegenerateGeometryError: a point's rays are parallel (naming the point indices).
    """
    Ps = check_array(projections, "projections", shape=(None, 3, 4), dtype=np.float64)
    ci = check_array(camera_index, "camera_index", shape=(None,), dtype=np.int64)
    pi = check_array(point_index, "point_index", shape=(len(ci),), dtype=np.int64)
    uv = check_array(pixels, "pixels", shape=(len(ci), 2), dtype=np.float64)
    n = int(pi.max()) + 1 if n_points is None else int(n_points)
    if len(ci) and (ci.min() < 0 or ci.max() >= len(Ps) or pi.min() < 0 or pi.max() >= n):
        raise ValidationError("`camera_index` / `point_index` out of range")
    P = Ps[ci]  # (k, 3, 4)
    rows = np.concatenate(
        [P[:, 0] - uv[:, :1] * P[:, 2], P[:, 1] - uv[:, 1:] * P[:, 2]], axis=0
    )  # (2k, 4): a X + a4 = 0
    idx = np.concatenate([pi, pi])
    counts = np.bincount(pi, minlength=n)
    ok = counts >= 2
    out = np.full((n, 3), np.nan)
    weights = np.ones(len(rows))
    X = out
    for _ in range(2 if reweight else 1):
        a = rows[:, :3] * weights[:, None]
        b = -rows[:, 3] * weights
        N = np.zeros((n, 3, 3))
        np.add.at(N, idx, a[:, :, None] * a[:, None, :])
        rhs = np.zeros((n, 3))
        np.add.at(rhs, idx, a * b[:, None])
        eig = np.linalg.eigvalsh(N[ok])
        bad = eig[:, 0] <= 1e-12 * eig[:, 2]
        if bad.any():
            which = np.flatnonzero(ok)[bad]
            raise DegenerateGeometryError(
                f"points {which[:8].tolist()}: their rays are parallel (zero intersection "
                "angle); they cannot be triangulated"
            )
        X = out.copy()
        X[ok] = np.linalg.solve(N[ok], rhs[ok][:, :, None])[:, :, 0]
        depth = np.einsum("kj,kj->k", P[:, 2, :3], X[pi]) + P[:, 2, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            w = 1.0 / np.abs(depth)
        w = np.where(np.isfinite(w), w, 1.0)
        weights = np.concatenate([w, w])
    return X


# -- datum of the 2.16 iteration -------------------------------------------------------------
def fit_projective_3d(points: Any, targets: Any) -> np.ndarray:
    """The 3D projective transformation (4 x 4) that best maps ``points`` onto ``targets``.

    Normalised linear (algebraic) least squares, as the DLT; used by the 2.16 iteration to
    hold the control points' datum (see :func:`calibrate_dlt`).

    Args:
        points: (n, 3) float64, n >= 5, not coplanar.
        targets: (n, 3) float64 the corresponding points.

    Returns:
        H (4, 4) float64 with ``[t, 1] ~ H [p, 1]``, ``H[3, 3] = 1`` where possible.

    Raises:
        TooFewPointsError: n < 5. DegenerateGeometryError: no unique solution.
    """
    src = np.asarray(check_array(points, "points", shape=(None, 3), dtype=np.float64))
    dst = np.asarray(check_array(targets, "targets", shape=(len(src), 3), dtype=np.float64))
    n = len(src)
    if n < 5:
        raise TooFewPointsError(f"a 3D projective transformation needs >= 5 points, got {n}")
    sn, Ns = _normalize(src, "points")
    dn, Nd = _normalize(dst, "targets")
    sh = np.column_stack([sn, np.ones(n)])
    A = np.zeros((3 * n, 16))
    for k in range(3):
        A[k::3, 4 * k : 4 * k + 4] = sh
        A[k::3, 12:16] = -dn[:, k : k + 1] * sh
    _, s, Vt = np.linalg.svd(A, full_matrices=False)
    if s[-2] < NULLSPACE_TOL * s[0]:
        raise DegenerateGeometryError(
            "the points do not determine a 3D projective transformation (coplanar?)"
        )
    H = np.linalg.solve(Nd, Vt[-1].reshape(4, 4) @ Ns)
    return H / H[3, 3] if abs(H[3, 3]) > 1e-12 * np.abs(H).max() else H


def apply_projective_3d(H: Any, points: Any) -> np.ndarray:
    """Apply a (4, 4) projective transformation to (n, 3) points; returns (n, 3) float64."""
    H = np.asarray(H, dtype=np.float64)
    X = np.asarray(points, dtype=np.float64)
    Xh = np.column_stack([X, np.ones(len(X))]) @ H.T
    return np.asarray(Xh[:, :3] / Xh[:, 3:])
