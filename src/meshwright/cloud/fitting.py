"""Least-squares fits of geometric elements to points: plane, sphere, circle, line, cylinder.

Seed 000 (section 2, "fitting of geometric elements") asks for best-fit primitives with their
precision. Every fit here minimises **orthogonal (geometric) distances** and returns a frozen
result with the parameters, the signed residuals, their RMS, sigma0 and the parameter standard
deviations from ``sigma0² (JᵀJ)⁻¹`` evaluated at the solution.

Parameterisations (the ones the covariances refer to):

- **plane**: unit normal ``n`` and offset ``d`` with ``n·x = d``. Directions are varied by a
  *local tilt* ``n(a, b) = normalise(n0 + a u + b v)`` with ``u, v`` orthonormal to ``n0``, so
  ``a, b`` are small rotation angles (radians); the offset is taken at the centroid. The
  normal's (3, 3) covariance is ``[u v] C_ab [u v]ᵀ``; ``normal_std`` is its diagonal's root.
- **sphere**: centre ``c`` (3) and radius ``r``; residual ``|x - c| - r`` (positive outside).
- **circle (3D)**: centre ``c``, unit normal ``n`` (tilt ``a, b``), radius ``r``; each point has two
  residual components, out-of-plane ``n·(x - c)`` and in-plane ``ρ - r``; ``residuals`` holds the
  signed in-plane component, ``distances`` the full orthogonal distance to the circle.
- **line**: a point ``p`` (the centroid) and unit direction ``d`` (tilt ``a, b``); residuals are
  the unsigned orthogonal distances. ``point_std`` is across the line only (along it is free).
- **cylinder**: axis direction ``d`` (tilt ``a, b``), axis point ``p`` moved in the plane
  orthogonal to ``d`` (two offsets ``s, t``), radius ``r``; residual ``|(x - p) × d| - r``.

The solver is scipy's ``least_squares`` (Levenberg-Marquardt) with analytic Jacobians for the
plane, sphere and line, and central differences (hand-written, a few lines) on the 5-6
parameters of the circle and cylinder. The algebraic starts (Kåsa's linear sphere/circle fit,
PCA) are hand-written: numpy's ``lstsq`` / ``eigh`` do the work. RANSAC versions are in
:mod:`meshwright.cloud.fitting_ransac`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud

# Relative size below which a spread of points counts as zero (all points identical, collinear).
DEGENERATE_TOL = 1e-9
# Ratio of PCA eigenvalues (variances) below which a direction counts as flat (collinear or
# coplanar points): a spread ratio of 1e-7, well above float64 rounding (~1e-16 relative).
FLAT_RATIO = 1e-14


def as_points(cloud: PointCloud | Any, *, name: str = "cloud") -> np.ndarray:
    """(n, 3) float64 points of a ``PointCloud`` or an array-like, validated (finite)."""
    if isinstance(cloud, PointCloud):
        return cloud.points
    return check_array(cloud, name, shape=(None, 3), dtype=np.float64)


def _need(pts: np.ndarray, k: int, shape: str) -> None:
    if len(pts) < k:
        raise TooFewPointsError(f"a {shape} fit needs at least {k} points, got {len(pts)}")
    scale = float(np.abs(pts - pts.mean(axis=0)).max()) if len(pts) else 0.0
    if scale <= DEGENERATE_TOL * max(1.0, float(np.abs(pts).max())):
        raise DegenerateGeometryError(
            f"all {len(pts)} points are identical: a {shape} is undefined; pass distinct points"
        )


def tangent_basis(n: np.ndarray) -> np.ndarray:
    """(2, 3) float64 orthonormal vectors ``u, v`` perpendicular to the unit vector ``n`` (3,)."""
    helper = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = np.cross(n, helper)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(n, u)])


def _tilt(n0: np.ndarray, uv: np.ndarray, a: float, b: float) -> np.ndarray:
    n = n0 + a * uv[0] + b * uv[1]
    return n / np.linalg.norm(n)


def _pca(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroid (3,), eigenvalues (3,) ascending and eigenvectors (3, 3) as columns."""
    c = pts.mean(axis=0)
    q = pts - c
    w, V = np.linalg.eigh(np.einsum("ni,nj->ij", q, q, optimize=False) / len(pts))
    return c, w, V


def _covariance(J: np.ndarray, residuals: np.ndarray, n_params: int) -> tuple[float, np.ndarray]:
    """sigma0 (from ``vᵀv / (m - u)``) and ``sigma0² (JᵀJ)⁻¹``; raises if JᵀJ is singular."""
    m = residuals.size
    dof = m - n_params
    sigma0 = float(np.sqrt(np.sum(residuals**2) / dof)) if dof > 0 else float("nan")
    N = J.T @ J
    if np.linalg.cond(N) > 1e14:
        raise DegenerateGeometryError(
            "the fit's normal matrix is singular: the points do not determine every parameter "
            "(e.g. too few distinct points, or points on a line or plane where a solid is fitted)"
        )
    return sigma0, sigma0**2 * np.linalg.inv(N)


def _num_jacobian(
    fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, step: np.ndarray
) -> np.ndarray:
    """(m, p) central-difference Jacobian of ``fun`` at ``x`` (p,) with steps ``step`` (p,)."""
    cols = []
    for k in range(len(x)):
        e = np.zeros_like(x)
        e[k] = step[k]
        cols.append((fun(x + e) - fun(x - e)) / (2 * step[k]))
    return np.stack(cols, axis=-1)


def _std(cov: np.ndarray) -> np.ndarray:
    return frozen(np.sqrt(np.clip(np.diag(cov), 0.0, None)))


# ----------------------------------------------------------------------------------------------
# result classes


@dataclass(frozen=True, eq=False)
class PlaneFit:
    """Plane ``normal·x = offset``.

    Attributes:
        normal: (3,) float64 unit normal (sign: ``offset >= 0``, i.e. pointing away from the
            origin, unless the plane passes through it).
        offset: float, distance of the plane from the origin along ``normal``, unit of input.
        centroid: (3,) float64 mean of the points (a point on the plane).
        residuals: (n,) float64 signed distances ``normal·x - offset``.
        rms: float, root mean square of ``residuals``.
        sigma0: float, ``sqrt(vᵀv / (n - 3))``.
        covariance: (3, 3) float64 of (tilt a rad, tilt b rad, offset at the centroid).
        normal_covariance: (3, 3) float64 of the normal vector's components.
        normal_std: (3,) float64 std of the normal's components; offset_std: float, unit.
    """

    normal: np.ndarray
    offset: float
    centroid: np.ndarray
    residuals: np.ndarray
    rms: float
    sigma0: float
    covariance: np.ndarray
    normal_covariance: np.ndarray
    normal_std: np.ndarray
    offset_std: float

    shape = "plane"

    def parameters(self) -> dict[str, Any]:
        """Parameters and standard deviations as plain floats/lists (for JSON)."""
        return {
            "normal": self.normal.tolist(),
            "offset": self.offset,
            "centroid": self.centroid.tolist(),
            "std": {"normal": self.normal_std.tolist(), "offset": self.offset_std},
        }


@dataclass(frozen=True, eq=False)
class SphereFit:
    """Sphere ``|x - center| = radius``.

    Attributes:
        center: (3,) float64; radius: float (unit of the input).
        residuals: (n,) float64 ``|x - center| - radius`` (positive outside).
        rms, sigma0: float (``sigma0² = vᵀv / (n - 4)``).
        covariance: (4, 4) float64 of (cx, cy, cz, r).
        center_std: (3,) float64; radius_std: float.
    """

    center: np.ndarray
    radius: float
    residuals: np.ndarray
    rms: float
    sigma0: float
    covariance: np.ndarray
    center_std: np.ndarray
    radius_std: float

    shape = "sphere"

    def parameters(self) -> dict[str, Any]:
        """Parameters and standard deviations as plain floats/lists (for JSON)."""
        return {
            "center": self.center.tolist(),
            "radius": self.radius,
            "std": {"center": self.center_std.tolist(), "radius": self.radius_std},
        }


@dataclass(frozen=True, eq=False)
class CircleFit:
    """Circle in 3D: centre, unit normal of its plane, radius.

    Attributes:
        center: (3,) float64; normal: (3,) float64 unit (largest component positive);
            radius: float.
        residuals: (n,) float64 signed in-plane radial residuals ``ρ - r``.
        heights: (n,) float64 signed out-of-plane distances ``normal·(x - center)``.
        distances: (n,) float64 orthogonal distances to the circle, ``hypot(heights, residuals)``.
        rms: float, RMS of ``distances``; sigma0: float (2n observations, 6 parameters).
        covariance: (6, 6) float64 of (cx, cy, cz, tilt a rad, tilt b rad, r).
        center_std: (3,) float64; normal_std: (3,) float64; radius_std: float.
    """

    center: np.ndarray
    normal: np.ndarray
    radius: float
    residuals: np.ndarray
    heights: np.ndarray
    distances: np.ndarray
    rms: float
    sigma0: float
    covariance: np.ndarray
    center_std: np.ndarray
    normal_std: np.ndarray
    radius_std: float

    shape = "circle"

    def parameters(self) -> dict[str, Any]:
        """Parameters and standard deviations as plain floats/lists (for JSON)."""
        return {
            "center": self.center.tolist(),
            "normal": self.normal.tolist(),
            "radius": self.radius,
            "std": {
                "center": self.center_std.tolist(),
                "normal": self.normal_std.tolist(),
                "radius": self.radius_std,
            },
        }


@dataclass(frozen=True, eq=False)
class LineFit:
    """Line ``point + t·direction``.

    Attributes:
        point: (3,) float64 (the centroid); direction: (3,) float64 unit.
        residuals: (n,) float64 orthogonal distances (unsigned: a line has no inside).
        rms: float; sigma0: float (2n observations, 4 parameters).
        covariance: (4, 4) float64 of (tilt a rad, tilt b rad, offset s, offset t) in the
            basis ``u, v`` orthogonal to the direction.
        point_std: (3,) float64 (across the line); direction_std: (3,) float64.
    """

    point: np.ndarray
    direction: np.ndarray
    residuals: np.ndarray
    rms: float
    sigma0: float
    covariance: np.ndarray
    point_std: np.ndarray
    direction_std: np.ndarray

    shape = "line"

    def parameters(self) -> dict[str, Any]:
        """Parameters and standard deviations as plain floats/lists (for JSON)."""
        return {
            "point": self.point.tolist(),
            "direction": self.direction.tolist(),
            "std": {"point": self.point_std.tolist(), "direction": self.direction_std.tolist()},
        }


@dataclass(frozen=True, eq=False)
class CylinderFit:
    """Cylinder: axis ``point + t·axis``, radius.

    Attributes:
        point: (3,) float64 on the axis (the foot of the points' centroid); axis: (3,) unit.
        radius: float.
        residuals: (n,) float64 ``distance to axis - radius`` (positive outside).
        rms, sigma0: float (``sigma0² = vᵀv / (n - 5)``).
        covariance: (5, 5) float64 of (tilt a rad, tilt b rad, offset s, offset t, r).
        point_std: (3,) float64 (across the axis); axis_std: (3,) float64; radius_std: float.
    """

    point: np.ndarray
    axis: np.ndarray
    radius: float
    residuals: np.ndarray
    rms: float
    sigma0: float
    covariance: np.ndarray
    point_std: np.ndarray
    axis_std: np.ndarray
    radius_std: float

    shape = "cylinder"

    def parameters(self) -> dict[str, Any]:
        """Parameters and standard deviations as plain floats/lists (for JSON)."""
        return {
            "point": self.point.tolist(),
            "axis": self.axis.tolist(),
            "radius": self.radius,
            "std": {
                "point": self.point_std.tolist(),
                "axis": self.axis_std.tolist(),
                "radius": self.radius_std,
            },
        }


FitResult = PlaneFit | SphereFit | CircleFit | LineFit | CylinderFit


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(v**2)))


# ----------------------------------------------------------------------------------------------
# plane and line (closed form: PCA is the total-least-squares solution)


def fit_plane(cloud: PointCloud | Any) -> PlaneFit:
    """Total-least-squares plane (PCA: normal = direction of least spread).

    Args:
        cloud: ``PointCloud`` or (n, 3) float64 points, n >= 3, any length unit.

    Returns:
        :class:`PlaneFit` with signed residuals and parameter precision.

    Raises:
        TooFewPointsError: n < 3. DegenerateGeometryError: identical or collinear points.

    Example:
        >>> pts = np.array([[0, 0, 1.0], [1, 0, 1], [0, 1, 1], [1, 1, 1]])
        >>> fit = fit_plane(pts)
        >>> np.round(fit.normal, 6).tolist(), round(fit.offset, 6)
        ([0.0, 0.0, 1.0], 1.0)
    """
    pts = as_points(cloud)
    _need(pts, 3, "plane")
    c, w, V = _pca(pts)
    if w[1] <= FLAT_RATIO * w[2]:
        raise DegenerateGeometryError(
            f"the {len(pts)} points are collinear: a plane through them is undefined"
        )
    n = V[:, 0]
    d = float(n @ c)
    if d < 0:
        n, d = -n, -d
    q = pts - c
    r = q @ n
    uv = tangent_basis(n)
    J = np.stack([q @ uv[0], q @ uv[1], -np.ones(len(pts))], axis=1)
    sigma0, cov = _covariance(J, r, 3)
    Jn = uv.T  # dn/d(a, b) at (0, 0)
    ncov = Jn @ cov[:2, :2] @ Jn.T
    # offset d = n·c: var(d) = var(d_c) + cᵀ C_n c  (d_c and the tilt are uncorrelated at c)
    dvar = cov[2, 2] + float(c @ ncov @ c)
    return PlaneFit(
        frozen(n),
        d,
        frozen(c),
        frozen(r),
        _rms(r),
        sigma0,
        frozen(cov),
        frozen(ncov),
        _std(ncov),
        float(np.sqrt(dvar)),
    )


def fit_line(cloud: PointCloud | Any) -> LineFit:
    """Total-least-squares 3D line (PCA: direction of greatest spread through the centroid).

    Args:
        cloud: ``PointCloud`` or (n, 3) float64 points, n >= 3 (so that sigma0 exists).

    Returns:
        :class:`LineFit`; residuals are unsigned orthogonal distances.

    Raises:
        TooFewPointsError: n < 3. DegenerateGeometryError: identical points.
    """
    pts = as_points(cloud)
    _need(pts, 3, "line")
    c, _, V = _pca(pts)
    d = V[:, 2]
    d = d if d[int(np.argmax(np.abs(d)))] > 0 else -d
    q = pts - c
    t = q @ d
    perp = q - t[:, None] * d
    dist = np.linalg.norm(perp, axis=1)
    uv = tangent_basis(d)
    # two residual components per point: (u·q - s - a t), (v·q - t0 - b t); params (a, b, s, t0)
    ru, rv = perp @ uv[0], perp @ uv[1]
    zeros, ones = np.zeros_like(t), np.ones_like(t)
    J = np.concatenate(
        [
            np.stack([-t, zeros, -ones, zeros], axis=1),
            np.stack([zeros, -t, zeros, -ones], axis=1),
        ]
    )
    sigma0, cov = _covariance(J, np.concatenate([ru, rv]), 4)
    dcov = uv.T @ cov[:2, :2] @ uv
    pcov = uv.T @ cov[2:, 2:] @ uv
    return LineFit(
        frozen(c), frozen(d), frozen(dist), _rms(dist), sigma0, frozen(cov), _std(pcov), _std(dcov)
    )


# ----------------------------------------------------------------------------------------------
# sphere


def sphere_algebraic(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """Kåsa's linear sphere fit ``|x|² = 2c·x + k``: centre (3,) and radius, a start value."""
    mean = pts.mean(axis=0)
    q = pts - mean
    A = np.column_stack([2 * q, np.ones(len(q))])
    b = np.einsum("ij,ij->i", q, q)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:3]
    r2 = sol[3] + c @ c
    if not np.isfinite(r2) or r2 <= 0:
        raise DegenerateGeometryError("the points do not define a sphere (algebraic fit failed)")
    return c + mean, float(np.sqrt(r2))


def fit_sphere(cloud: PointCloud | Any, *, max_iter: int = 100) -> SphereFit:
    """Geometric least-squares sphere (orthogonal distances), started from Kåsa's linear fit.

    Args:
        cloud: ``PointCloud`` or (n, 3) float64 points, n >= 5, not coplanar.
        max_iter: most Levenberg-Marquardt iterations (count).

    Returns:
        :class:`SphereFit` with residuals ``|x - c| - r`` and parameter precision.

    Raises:
        TooFewPointsError: n < 5. DegenerateGeometryError: identical or coplanar points.
    """
    pts = as_points(cloud)
    _need(pts, 5, "sphere")
    mean, w, _ = _pca(pts)
    if w[0] <= FLAT_RATIO * w[2]:
        raise DegenerateGeometryError(
            f"the {len(pts)} points are coplanar: a sphere through them is undefined"
        )
    q = pts - mean
    c0, r0 = sphere_algebraic(q)

    def fun(x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(q - x[:3], axis=1) - x[3]

    def jac(x: np.ndarray) -> np.ndarray:
        diff = q - x[:3]
        rho = np.linalg.norm(diff, axis=1)
        return np.column_stack([-diff / rho[:, None], -np.ones(len(q))])

    sol = least_squares(fun, np.r_[c0, r0], jac=jac, method="lm", max_nfev=max_iter * 5)
    x = sol.x
    r = fun(x)
    sigma0, cov = _covariance(jac(x), r, 4)
    radius = float(abs(x[3]))
    return SphereFit(
        frozen(x[:3] + mean),
        radius,
        frozen(r),
        _rms(r),
        sigma0,
        frozen(cov),
        _std(cov[:3, :3]),
        float(np.sqrt(cov[3, 3])),
    )


# ----------------------------------------------------------------------------------------------
# circle in 3D


def circle_algebraic_2d(uv: np.ndarray) -> tuple[np.ndarray, float]:
    """Kåsa's linear circle fit of (n, 2) points: centre (2,) and radius."""
    mean = uv.mean(axis=0)
    q = uv - mean
    A = np.column_stack([2 * q, np.ones(len(q))])
    sol, *_ = np.linalg.lstsq(A, np.einsum("ij,ij->i", q, q), rcond=None)
    r2 = sol[2] + sol[:2] @ sol[:2]
    if not np.isfinite(r2) or r2 <= 0:
        raise DegenerateGeometryError("the points do not define a circle (algebraic fit failed)")
    return sol[:2] + mean, float(np.sqrt(r2))


def _circle_residuals(q: np.ndarray, n0: np.ndarray, uv0: np.ndarray, x: np.ndarray) -> np.ndarray:
    n = _tilt(n0, uv0, x[3], x[4])
    diff = q - x[:3]
    h = diff @ n
    rho = np.linalg.norm(diff - h[:, None] * n, axis=1)
    return np.concatenate([h, rho - x[5]])


def fit_circle(cloud: PointCloud | Any, *, max_iter: int = 100) -> CircleFit:
    """Geometric least-squares circle in 3D, started from a plane fit and a 2D Kåsa circle.

    Both components of each point's orthogonal distance to the circle (out of its plane and
    radial within it) are minimised jointly over centre, normal and radius.

    Args:
        cloud: ``PointCloud`` or (n, 3) float64 points, n >= 4, not collinear.
        max_iter: most Levenberg-Marquardt iterations (count).

    Returns:
        :class:`CircleFit`.

    Raises:
        TooFewPointsError: n < 4. DegenerateGeometryError: identical or collinear points.
    """
    pts = as_points(cloud)
    _need(pts, 4, "circle")
    plane = fit_plane(pts)
    mean = plane.centroid
    q = pts - mean
    n0 = plane.normal
    uv0 = tangent_basis(n0)
    c2, r0 = circle_algebraic_2d(q @ uv0.T)
    x0 = np.r_[c2 @ uv0, 0.0, 0.0, r0]

    def fun(x: np.ndarray) -> np.ndarray:
        return _circle_residuals(q, n0, uv0, x)

    x = least_squares(fun, x0, method="lm", max_nfev=max_iter * 7, x_scale="jac").x
    n = _tilt(n0, uv0, x[3], x[4])
    n = n if n[int(np.argmax(np.abs(n)))] > 0 else -n
    # re-centre the tilt on the solution so the covariance refers to small angles about n
    uv = tangent_basis(n)
    xs = np.r_[x[:3], 0.0, 0.0, x[5]]

    def fun_c(y: np.ndarray) -> np.ndarray:
        return _circle_residuals(q, n, uv, y)

    res = fun_c(xs)
    step = np.r_[np.full(3, 1e-6 * max(x[5], 1e-12)), 1e-6, 1e-6, 1e-6 * max(x[5], 1e-12)]
    sigma0, cov = _covariance(_num_jacobian(fun_c, xs, step), res, 6)
    h, rad = res[: len(q)], res[len(q) :]
    dist = np.hypot(h, rad)
    ncov = uv.T @ cov[3:5, 3:5] @ uv
    return CircleFit(
        frozen(x[:3] + mean),
        frozen(n),
        float(x[5]),
        frozen(rad),
        frozen(h),
        frozen(dist),
        _rms(dist),
        sigma0,
        frozen(cov),
        _std(cov[:3, :3]),
        _std(ncov),
        float(np.sqrt(cov[5, 5])),
    )


# ----------------------------------------------------------------------------------------------
# cylinder


def _cyl_residuals(q: np.ndarray, d0: np.ndarray, uv0: np.ndarray, x: np.ndarray) -> np.ndarray:
    d = _tilt(d0, uv0, x[0], x[1])
    p = x[2] * uv0[0] + x[3] * uv0[1]
    diff = q - p
    return np.linalg.norm(diff - (diff @ d)[:, None] * d, axis=1) - x[4]


def normals_axis(normals: np.ndarray) -> np.ndarray:
    """(3,) unit axis a cylinder's surface normals (n, 3) are all perpendicular to."""
    _, V = np.linalg.eigh(np.einsum("ni,nj->ij", normals, normals, optimize=False))
    return V[:, 0]


def estimate_normals_pca(pts: np.ndarray, *, k: int = 12) -> np.ndarray:
    """(n, 3) unit normals, unoriented, from the PCA of each point's k nearest neighbours."""
    from scipy.spatial import cKDTree

    k = min(k, len(pts))
    _, idx = cKDTree(pts).query(pts, k=k)
    nb = pts[idx] - pts[idx].mean(axis=1, keepdims=True)
    _, V = np.linalg.eigh(np.einsum("nki,nkj->nij", nb, nb, optimize=False))
    return V[:, :, 0]


def _cylinder_from_axis(
    q: np.ndarray, d0: np.ndarray, max_iter: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    uv0 = tangent_basis(d0)
    c2, r0 = circle_algebraic_2d(q @ uv0.T)
    x0 = np.r_[0.0, 0.0, c2, r0]

    def fun(x: np.ndarray) -> np.ndarray:
        return _cyl_residuals(q, d0, uv0, x)

    sol = least_squares(fun, x0, method="lm", max_nfev=max_iter * 6, x_scale="jac")
    return sol.x, d0, uv0, float(np.sum(sol.fun**2))


def fit_cylinder(
    cloud: PointCloud | Any, *, axis: Any | None = None, max_iter: int = 100
) -> CylinderFit:
    """Geometric least-squares cylinder (orthogonal distances to the surface).

    Starting axes tried: ``axis`` if given, else the direction perpendicular to the surface
    normals (the cloud's normals, or k-NN PCA normals estimated here) and the points' major
    principal direction; the start with the smallest final cost wins. Point and radius start
    from a 2D Kåsa circle of the points projected along the axis.

    Args:
        cloud: ``PointCloud`` (normals used if present) or (n, 3) float64 points, n >= 6.
        axis: optional (3,) float64 approximate axis direction.
        max_iter: most Levenberg-Marquardt iterations (count).

    Returns:
        :class:`CylinderFit`; ``point`` is the axis point nearest the points' centroid.

    Raises:
        TooFewPointsError: n < 6. DegenerateGeometryError: identical, collinear or coplanar
            points (no cylinder is determined).
    """
    pts = as_points(cloud)
    _need(pts, 6, "cylinder")
    mean, w, V = _pca(pts)
    if w[1] <= FLAT_RATIO * w[2]:
        raise DegenerateGeometryError(f"the {len(pts)} points are collinear: no cylinder")
    q = pts - mean
    starts: list[np.ndarray] = []
    if axis is not None:
        a = check_array(axis, "axis", shape=(3,), dtype=np.float64)
        if np.linalg.norm(a) == 0:
            raise DegenerateGeometryError("`axis` must be a non-zero vector")
        starts.append(a / np.linalg.norm(a))
    else:
        normals = (
            cloud.normals
            if isinstance(cloud, PointCloud) and cloud.normals is not None
            else estimate_normals_pca(pts)
        )
        starts += [normals_axis(normals), V[:, 2]]
    best = min((_cylinder_from_axis(q, s, max_iter) for s in starts), key=lambda t: t[3])
    x, d0, uv0, _ = best
    d = _tilt(d0, uv0, x[0], x[1])
    d = d if d[int(np.argmax(np.abs(d)))] > 0 else -d
    p = x[2] * uv0[0] + x[3] * uv0[1]
    p = p - (p @ d) * d  # foot of the centroid on the axis (centroid is the origin of q)
    uv = tangent_basis(d)
    xs = np.r_[0.0, 0.0, p @ uv[0], p @ uv[1], abs(x[4])]

    def fun_c(y: np.ndarray) -> np.ndarray:
        return _cyl_residuals(q, d, uv, y)

    res = fun_c(xs)
    step = np.r_[1e-6, 1e-6, np.full(3, 1e-6 * max(abs(x[4]), 1e-12))]
    sigma0, cov = _covariance(_num_jacobian(fun_c, xs, step), res, 5)
    return CylinderFit(
        frozen(p + mean),
        frozen(d),
        float(abs(x[4])),
        frozen(res),
        _rms(res),
        sigma0,
        frozen(cov),
        _std(uv.T @ cov[2:4, 2:4] @ uv),
        _std(uv.T @ cov[:2, :2] @ uv),
        float(np.sqrt(cov[4, 4])),
    )


FITTERS: dict[str, Callable[..., Any]] = {
    "plane": fit_plane,
    "sphere": fit_sphere,
    "circle": fit_circle,
    "line": fit_line,
    "cylinder": fit_cylinder,
}


def fit_shape(cloud: PointCloud | Any, shape: str) -> FitResult:
    """Least-squares fit of ``shape`` ('plane', 'sphere', 'circle', 'line', 'cylinder')."""
    if shape not in FITTERS:
        raise ValidationError(f"`shape` must be one of {sorted(FITTERS)}, got {shape!r}")
    result: FitResult = FITTERS[shape](cloud)
    return result
