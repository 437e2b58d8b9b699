"""Rigid and similarity transforms of 3D points: ``x' = s R x + t``.

Conventions: rotations act on column vectors; ``a @ b`` applies ``b`` first, then ``a``.
Quaternions are ``(qx, qy, qz, qw)`` (scipy's scalar-last order, as in TUM files).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from meshwright.core.checks import check_array, check_positive, check_rotation
from meshwright.core.errors import ValidationError
from meshwright.core.linalg import rows_times


def _apply_points(points: Any, scale: float, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    pts = check_array(points, "points", shape=(None, 3), dtype=np.float64, finite=False)
    return scale * rows_times(pts, R.T) + t


@dataclass(frozen=True)
class RigidTransform:
    """A rigid motion ``x' = R x + t``.

    Attributes:
        R: (3, 3) float64 rotation matrix.
        t: (3,) float64 translation, in the unit of the points.

    Example:
        >>> T = RigidTransform.from_euler("z", [90], degrees=True)
        >>> np.round(T.apply([[1.0, 0.0, 0.0]]), 6).tolist()
        [[0.0, 1.0, 0.0]]
    """

    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "R", check_rotation(self.R, "R"))
        object.__setattr__(self, "t", check_array(self.t, "t", shape=(3,), dtype=np.float64))

    @classmethod
    def identity(cls) -> RigidTransform:
        return cls()

    @classmethod
    def from_matrix(cls, matrix: Any) -> RigidTransform:
        """Build from a (4, 4) homogeneous matrix whose last row is (0, 0, 0, 1)."""
        M = check_array(matrix, "matrix", shape=(4, 4), dtype=np.float64)
        if not np.allclose(M[3], [0, 0, 0, 1], atol=1e-9):
            raise ValidationError(f"`matrix` last row must be (0, 0, 0, 1), got {M[3].tolist()}")
        return cls(M[:3, :3], M[:3, 3])

    @classmethod
    def from_quaternion(cls, quat_xyzw: Any, t: Any = (0.0, 0.0, 0.0)) -> RigidTransform:
        """Build from a unit quaternion ``(qx, qy, qz, qw)`` and translation ``t``."""
        q = check_array(quat_xyzw, "quaternion", shape=(4,), dtype=np.float64)
        norm = np.linalg.norm(q)
        if abs(norm - 1.0) > 1e-3:
            raise ValidationError(f"`quaternion` must have unit norm, got |q| = {norm:.6f}")
        return cls(Rotation.from_quat(np.array(q) / norm).as_matrix(), t)

    @classmethod
    def from_euler(
        cls, seq: str, angles: Any, t: Any = (0.0, 0.0, 0.0), *, degrees: bool = False
    ) -> RigidTransform:
        """Build from Euler angles (scipy convention, ``seq`` such as ``"xyz"``)."""
        return cls(Rotation.from_euler(seq, angles, degrees=degrees).as_matrix(), t)

    @classmethod
    def from_rotvec(cls, rotvec: Any, t: Any = (0.0, 0.0, 0.0)) -> RigidTransform:
        """Build from an axis-angle vector (radians) and translation."""
        rv = check_array(rotvec, "rotvec", shape=(3,), dtype=np.float64)
        return cls(Rotation.from_rotvec(np.array(rv)).as_matrix(), t)

    def as_matrix(self) -> np.ndarray:
        """(4, 4) float64 homogeneous matrix."""
        M = np.eye(4)
        M[:3, :3] = self.R
        M[:3, 3] = self.t
        return M

    def as_quaternion(self) -> np.ndarray:
        """(4,) unit quaternion ``(qx, qy, qz, qw)`` with ``qw >= 0``."""
        q = Rotation.from_matrix(np.array(self.R)).as_quat()
        return q if q[3] >= 0 else -q

    def as_rotvec(self) -> np.ndarray:
        """(3,) axis-angle vector in radians."""
        return Rotation.from_matrix(np.array(self.R)).as_rotvec()

    def apply(self, points: Any) -> np.ndarray:
        """Transform (n, 3) points; returns a new (n, 3) float64 array."""
        return _apply_points(points, 1.0, self.R, self.t)

    def apply_vectors(self, vectors: Any) -> np.ndarray:
        """Rotate (n, 3) direction vectors (normals) without translating them."""
        v = check_array(vectors, "vectors", shape=(None, 3), dtype=np.float64, finite=False)
        return rows_times(v, self.R.T)

    def inverse(self) -> RigidTransform:
        return RigidTransform(self.R.T, -self.R.T @ self.t)

    def compose(self, other: RigidTransform) -> RigidTransform:
        """``self ∘ other``: apply ``other`` first, then ``self``."""
        return RigidTransform(self.R @ other.R, self.R @ other.t + self.t)

    def __matmul__(self, other: RigidTransform) -> RigidTransform:
        if isinstance(other, SimilarityTransform):
            return SimilarityTransform(1.0, self.R, self.t) @ other
        if not isinstance(other, RigidTransform):
            return NotImplemented
        return self.compose(other)

    def rotation_angle(self) -> float:
        """Rotation angle in radians (0..pi)."""
        return float(np.linalg.norm(self.as_rotvec()))

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, RigidTransform)
            and not isinstance(other, SimilarityTransform)
            and np.array_equal(self.R, other.R)
            and np.array_equal(self.t, other.t)
        )

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class SimilarityTransform:
    """A similarity ``x' = s R x + t`` (rigid motion plus uniform scale ``s > 0``)."""

    s: float = 1.0
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "s", check_positive(self.s, "s"))
        object.__setattr__(self, "R", check_rotation(self.R, "R"))
        object.__setattr__(self, "t", check_array(self.t, "t", shape=(3,), dtype=np.float64))

    @classmethod
    def from_matrix(cls, matrix: Any) -> SimilarityTransform:
        """Build from a (4, 4) matrix ``[[s R, t], [0, 1]]``."""
        M = check_array(matrix, "matrix", shape=(4, 4), dtype=np.float64)
        A = M[:3, :3]
        s = float(np.cbrt(np.linalg.det(A)))
        if s <= 0:
            raise ValidationError("`matrix` must have a positive-determinant linear part")
        return cls(s, A / s, M[:3, 3])

    def as_matrix(self) -> np.ndarray:
        M = np.eye(4)
        M[:3, :3] = self.s * self.R
        M[:3, 3] = self.t
        return M

    def apply(self, points: Any) -> np.ndarray:
        """Transform (n, 3) points; returns a new (n, 3) float64 array."""
        return _apply_points(points, self.s, self.R, self.t)

    def inverse(self) -> SimilarityTransform:
        return SimilarityTransform(1.0 / self.s, self.R.T, -(self.R.T @ self.t) / self.s)

    def compose(self, other: SimilarityTransform | RigidTransform) -> SimilarityTransform:
        """``self ∘ other``: apply ``other`` first."""
        o = (
            other
            if isinstance(other, SimilarityTransform)
            else SimilarityTransform(1.0, other.R, other.t)
        )
        return SimilarityTransform(self.s * o.s, self.R @ o.R, self.s * (self.R @ o.t) + self.t)

    def __matmul__(self, other: object) -> SimilarityTransform:
        if not isinstance(other, SimilarityTransform | RigidTransform):
            return NotImplemented
        return self.compose(other)

    def rigid(self) -> RigidTransform:
        """The rigid part (drops the scale)."""
        return RigidTransform(self.R, self.t)

    __hash__ = None  # type: ignore[assignment]
