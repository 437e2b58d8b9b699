"""Geometric transformation of point clouds: scaling, normalisation, rotations (seed 001, 3.3).

- :func:`scale` multiplies coordinates about a centre by a uniform factor.
- :func:`normalize` moves the centroid to the origin and scales to unit RMS radius or unit
  bounding-box diagonal, returning the :class:`SimilarityTransform` so the result can be mapped
  back (``transform.inverse()``).
- :func:`scale_axes_to_box` is seed 001's "Scale (P, M)" exactly as written: per axis,
  subtract the minimum, divide by the maximum and multiply by ``M``. It is *anisotropic*
  (it distorts shape unless the extents happen to be equal); :func:`normalize` with
  ``method="box"`` is the shape-preserving version of the same idea.
- ``rigid_from_*`` build a :class:`RigidTransform` from axis-angle, Euler angles, a quaternion
  or a 4x4 matrix (thin wrappers over the core constructors, which use scipy's Rotation), and
  :func:`transform` applies one (or a 4x4 matrix) to a cloud.
- :func:`motion_from_matrix` checks a 4x4 matrix read from a file (last row ``0 0 0 1``,
  linear part a rotation times a positive scale, within the rounding of printed matrices) and
  returns the rigid motion or similarity it holds, with messages that say what is wrong.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from meshwright.core.checks import check_array, check_positive
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform, SimilarityTransform


def _nonempty(cloud: Any) -> PointCloud:
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    if cloud.is_empty:
        raise ValidationError("`cloud` is empty: nothing to scale or normalise")
    return cloud


def scale(cloud: PointCloud, factor: float, *, center: Any = None) -> PointCloud:
    """Scale the cloud uniformly by ``factor`` about ``center``.

    Args:
        cloud: input cloud, points (n, 3) float64.
        factor: > 0, unitless.
        center: (3,) float64 fixed point in the cloud's unit; default the centroid.

    Returns:
        a new cloud (normals unchanged; ``covariance`` attribute scaled by ``factor**2``).
    """
    cloud = _nonempty(cloud)
    s = check_positive(factor, "factor")
    c = (
        cloud.points.mean(axis=0)
        if center is None
        else check_array(center, "center", shape=(3,), dtype=np.float64)
    )
    return cloud.transformed(SimilarityTransform(s, np.eye(3), c - s * c))


def normalize(
    cloud: PointCloud, *, method: Literal["rms", "diagonal", "box"] = "rms", size: float = 1.0
) -> tuple[PointCloud, SimilarityTransform]:
    """Move and scale the cloud to a canonical size (uniform scale: shape is preserved).

    Args:
        cloud: input cloud, points (n, 3) float64, not all identical.
        method: ``"rms"``: centroid to the origin, RMS distance to it = ``size``;
            ``"diagonal"``: bounding-box centre to the origin, box diagonal = ``size``;
            ``"box"``: minimum corner to the origin, largest extent = ``size`` (the uniform
            version of seed 001's scaling).
        size: target size, > 0 (output unit: ``None``, the result is dimensionless).

    Returns:
        (normalised cloud, transform taking the input points to the output points).

    Raises:
        DegenerateGeometryError: every point is the same (no size to normalise).
    """
    cloud = _nonempty(cloud)
    size = check_positive(size, "size")
    p = cloud.points
    lo, hi = p.min(axis=0), p.max(axis=0)
    if method == "rms":
        origin = p.mean(axis=0)
        extent = float(np.sqrt(np.mean(np.einsum("ij,ij->i", p - origin, p - origin))))
    elif method == "diagonal":
        origin = (lo + hi) / 2.0
        extent = float(np.linalg.norm(hi - lo))
    elif method == "box":
        origin = lo
        extent = float(np.max(hi - lo))
    else:
        raise ValidationError(f"`method` must be 'rms', 'diagonal' or 'box', got {method!r}")
    if not extent > 0:
        raise DegenerateGeometryError("all points are identical: the cloud has no size")
    s = size / extent
    T = SimilarityTransform(s, np.eye(3), -s * origin)
    return cloud.transformed(T).replace(unit=None), T


def scale_axes_to_box(
    cloud: PointCloud, magnify: float = 1.0
) -> tuple[PointCloud, np.ndarray, np.ndarray]:
    """Seed 001's "Scale (P, M)": per axis ``(x - min) / max(x - min) * M``.

    Anisotropic: each axis is stretched to ``[0, M]`` independently, so shapes are distorted
    unless the extents are equal; normals are dropped because they would no longer be normal.
    Prefer :func:`normalize` (``method="box"``) unless the seed's behaviour is wanted.

    Args:
        cloud: input cloud, points (n, 3) float64, with a non-zero extent on every axis.
        magnify: ``M``, the output extent on every axis, > 0.

    Returns:
        (scaled cloud with unit ``None``, per-axis scale (3,), offset (3,)) such that
        ``out = (points - offset) * scale``.
    """
    cloud = _nonempty(cloud)
    m = check_positive(magnify, "magnify")
    lo = cloud.points.min(axis=0)
    extent = cloud.points.max(axis=0) - lo
    if np.any(extent <= 0):
        axes = "xyz"
        flat = [axes[i] for i in np.flatnonzero(extent <= 0)]
        raise DegenerateGeometryError(
            f"the cloud has zero extent along {', '.join(flat)}: cannot scale that axis to [0, M]"
        )
    factors = m / extent
    attrs = {k: v for k, v in cloud.attributes.items() if k != "covariance"}
    out = cloud.replace(
        points=(cloud.points - lo) * factors, normals=None, attributes=attrs, unit=None
    )
    return out, factors, lo


def rigid_from_axis_angle(
    axis: Any, angle: float, t: Any = (0.0, 0.0, 0.0), *, degrees: bool = False
) -> RigidTransform:
    """Rotation by ``angle`` about the (non-zero, not necessarily unit) ``axis`` (3,), then ``t``.

    Example:
        >>> T = rigid_from_axis_angle([0, 0, 2], 90, degrees=True)
        >>> np.round(T.apply([[1.0, 0, 0]]), 9).tolist()
        [[0.0, 1.0, 0.0]]
    """
    a = check_array(axis, "axis", shape=(3,), dtype=np.float64)
    norm = float(np.linalg.norm(a))
    if norm == 0.0:
        raise ValidationError("`axis` must not be the zero vector")
    theta = float(np.deg2rad(angle)) if degrees else float(angle)
    if not np.isfinite(theta):
        raise ValidationError(f"`angle` must be finite, got {angle!r}")
    return RigidTransform.from_rotvec(a / norm * theta, t)


def rigid_from_euler(
    seq: str, angles: Any, t: Any = (0.0, 0.0, 0.0), *, degrees: bool = False
) -> RigidTransform:
    """Euler angles in scipy's convention (``"xyz"`` extrinsic, ``"XYZ"`` intrinsic), then ``t``."""
    try:
        return RigidTransform.from_euler(seq, angles, t, degrees=degrees)
    except ValueError as exc:  # scipy rejects bad sequences / angle counts
        if isinstance(exc, ValidationError):
            raise
        raise ValidationError(
            f"bad Euler angles `seq`={seq!r}, `angles`={angles!r}: {exc}"
        ) from None


def rigid_from_quaternion(quat_xyzw: Any, t: Any = (0.0, 0.0, 0.0)) -> RigidTransform:
    """Unit quaternion ``(qx, qy, qz, qw)`` (scalar last), then translation ``t``."""
    return RigidTransform.from_quaternion(quat_xyzw, t)


def rigid_from_matrix(matrix: Any) -> RigidTransform:
    """(4, 4) homogeneous matrix ``[[R, t], [0, 0, 0, 1]]`` with ``R`` a proper rotation."""
    return RigidTransform.from_matrix(matrix)


MATRIX_TOL = 1e-3  # printed matrices (4 decimals) are orthonormal to about 1e-4


def motion_from_matrix(
    matrix: Any, *, tol: float = MATRIX_TOL, what: str = "the matrix"
) -> RigidTransform | SimilarityTransform:
    """The rigid motion or similarity held by a (4, 4) matrix ``[[s R, t], [0, 0, 0, 1]]``.

    The linear part is accepted when its three singular values agree within ``tol``
    (relative) and its determinant is positive; it is then projected onto the nearest
    scaled rotation (SVD), which removes the rounding of printed matrices.

    Args:
        matrix: (4, 4) array-like.
        tol: relative tolerance on the singular values and on the last row.
        what: how messages name the matrix (e.g. the file it came from).

    Returns:
        a :class:`RigidTransform` when the scale is 1 within ``tol``, else a
        :class:`SimilarityTransform`.

    Raises:
        ValidationError: not (4, 4) finite numbers, a last row other than ``0 0 0 1``, a
            reflection, a singular matrix, or a shear / anisotropic scale.
    """
    M = np.asarray(matrix, dtype=np.float64)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise ValidationError(f"{what} must be a 4x4 matrix of finite numbers")
    if not np.allclose(M[3], [0.0, 0.0, 0.0, 1.0], atol=tol, rtol=0.0):
        row = " ".join(f"{v:.6g}" for v in M[3])
        raise ValidationError(
            f"{what} has last row {row}; a rigid or similarity transform has 0 0 0 1 "
            "(a projective matrix cannot move a point cloud)"
        )
    A = M[:3, :3]
    U, sv, Vt = np.linalg.svd(A)
    if sv[0] <= 0 or sv[-1] <= tol * sv[0]:
        raise ValidationError(f"{what} is singular: its 3x3 part flattens space")
    det = float(np.linalg.det(A))
    if det < 0:
        raise ValidationError(
            f"{what} mirrors space (its 3x3 part has determinant {det:.4g} < 0): "
            "a reflection is not a rigid motion"
        )
    scale = float(np.mean(sv))
    if (sv[0] - sv[-1]) > tol * scale:
        values = ", ".join(f"{v:.6g}" for v in sv)
        raise ValidationError(
            f"{what} is not a rigid motion or similarity: its 3x3 part stretches by "
            f"{values} along its principal axes (a rotation times a scale stretches equally)"
        )
    R = U @ Vt
    if abs(scale - 1.0) <= tol:
        return RigidTransform(R, M[:3, 3])
    return SimilarityTransform(scale, R, M[:3, 3])


def transform(cloud: PointCloud, motion: RigidTransform | SimilarityTransform | Any) -> PointCloud:
    """Apply a rigid/similarity transform, or a (4, 4) matrix ``[[s R, t], [0, 1]]``, to a cloud.

    Points, normals and ``covariance`` attributes follow (see :meth:`PointCloud.transformed`).
    """
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    if not isinstance(motion, RigidTransform | SimilarityTransform):
        M = check_array(motion, "motion", shape=(4, 4), dtype=np.float64)
        if not np.allclose(M[3], [0, 0, 0, 1], atol=1e-9):
            raise ValidationError(f"`motion` last row must be (0, 0, 0, 1), got {M[3].tolist()}")
        motion = SimilarityTransform.from_matrix(M)
    return cloud.transformed(motion)
