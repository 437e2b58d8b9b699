"""``PointCloud``: points with optional colours, normals and named per-point attributes.

Well-known attribute names (used across meshwright; any other name is allowed):

- ``covariance``: (n, 3, 3) float64, per-point covariance from forward intersection (unit²).
- ``timestamp``: (n,) float64 seconds, for dynamic (4D) clouds (seed 000, example 3).
- ``track_id``: (n,) int64, trajectory / edge id a point belongs to (seed 000 examples 2, 3).
- ``frame``: (n,) int64, frame number within a track.
- ``intensity``, ``curvature``, ``pixel_index`` (flat index into an organised grid).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import ValidationError
from meshwright.core.linalg import rows_times

if TYPE_CHECKING:  # pragma: no cover
    import open3d

    from meshwright.core.transform import RigidTransform, SimilarityTransform


def check_attributes(
    attributes: Mapping[str, Any] | None, n: int, owner: str
) -> Mapping[str, np.ndarray]:
    """Validate named per-element arrays: each must be numeric with first dimension ``n``."""
    out: dict[str, np.ndarray] = {}
    for name, value in (attributes or {}).items():
        if not isinstance(name, str) or not name:
            raise ValidationError(f"{owner} attribute names must be non-empty strings")
        arr = np.asarray(value)
        if arr.dtype == object or arr.ndim == 0 or arr.shape[0] != n:
            raise ValidationError(
                f"{owner} attribute `{name}` must have first dimension {n}, "
                f"got shape {tuple(arr.shape)}"
            )
        if name == "covariance" and arr.shape[1:] != (3, 3):
            raise ValidationError(
                f"{owner} attribute `covariance` must have shape ({n}, 3, 3), "
                f"got {tuple(arr.shape)}"
            )
        out[name] = frozen(arr)
    return MappingProxyType(out)


@dataclass(frozen=True, eq=False)
class PointCloud:
    """An unordered set of 3D points.

    Attributes:
        points: (n, 3) float64 coordinates, finite, in ``unit``.
        colors: (n, 3) uint8 RGB, or None.
        normals: (n, 3) float64 unit normals, or None.
        attributes: named per-point arrays with first dimension n (see module docstring).
        unit: length unit of the coordinates ("m", "mm", ...), or None if unknown.
        meta: free-form metadata (e.g. ``{"grid_shape": (480, 640)}`` for organised clouds).

    Example:
        >>> pc = PointCloud(np.zeros((4, 3)), unit="m")
        >>> len(pc), pc.points.dtype.name
        (4, 'float64')
    """

    points: np.ndarray
    colors: np.ndarray | None = None
    normals: np.ndarray | None = None
    attributes: Mapping[str, np.ndarray] = field(default_factory=dict)
    unit: str | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        pts = check_array(self.points, "points", shape=(None, 3), dtype=np.float64)
        n = pts.shape[0]
        object.__setattr__(self, "points", pts)
        if self.colors is not None:
            object.__setattr__(
                self, "colors", check_array(self.colors, "colors", shape=(n, 3), dtype=np.uint8)
            )
        if self.normals is not None:
            object.__setattr__(
                self,
                "normals",
                check_array(self.normals, "normals", shape=(n, 3), dtype=np.float64),
            )
        object.__setattr__(self, "attributes", check_attributes(self.attributes, n, "point"))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_points(self) -> int:
        return len(self)

    @property
    def is_empty(self) -> bool:
        return len(self) == 0

    def bounds(self) -> np.ndarray:
        """(2, 3) float64: min and max corner. Raises for an empty cloud."""
        if self.is_empty:
            raise ValidationError("an empty point cloud has no bounds")
        return np.stack([self.points.min(axis=0), self.points.max(axis=0)])

    def replace(self, **changes: Any) -> PointCloud:
        """Return a copy with the given fields replaced (the original is unchanged)."""
        return dataclasses.replace(self, **changes)

    def with_attribute(self, name: str, values: Any) -> PointCloud:
        """Return a copy with attribute ``name`` set to ``values`` (n, ...)."""
        return self.replace(attributes={**self.attributes, name: values})

    def select(self, index: Any) -> PointCloud:
        """Return the points picked by a boolean mask (n,) or an integer index array."""
        idx = np.asarray(index)
        if idx.dtype == bool and idx.shape != (len(self),):
            raise ValidationError(
                f"boolean `index` must have shape ({len(self)},), got {idx.shape}"
            )
        if idx.dtype != bool and not np.issubdtype(idx.dtype, np.integer):
            raise ValidationError("`index` must be a boolean mask or integer indices")
        return PointCloud(
            self.points[idx],
            None if self.colors is None else self.colors[idx],
            None if self.normals is None else self.normals[idx],
            {k: v[idx] for k, v in self.attributes.items()},
            self.unit,
            {k: v for k, v in self.meta.items() if k != "grid_shape"},
        )

    def transformed(self, transform: RigidTransform | SimilarityTransform) -> PointCloud:
        """Return the cloud moved by ``transform``: points, normals and covariances follow."""
        pts = transform.apply(self.points)
        normals = None if self.normals is None else rows_times(self.normals, transform.R.T)
        attrs = dict(self.attributes)
        if "covariance" in attrs:
            s = getattr(transform, "s", 1.0)
            A = s * transform.R
            attrs["covariance"] = np.einsum("ij,njk,lk->nil", A, attrs["covariance"], A)
        return self.replace(points=pts, normals=normals, attributes=attrs)

    @staticmethod
    def concatenate(clouds: list[PointCloud]) -> PointCloud:
        """Stack clouds; colours/normals/attributes are kept only where every cloud has them."""
        if not clouds:
            raise ValidationError("`clouds` must hold at least one point cloud")
        units = {c.unit for c in clouds}
        if len(units) > 1:
            raise ValidationError(
                f"cannot concatenate clouds in different units: {sorted(map(str, units))}"
            )
        colors = (
            np.concatenate([c.colors for c in clouds])
            if all(c.colors is not None for c in clouds)
            else None
        )
        normals = (
            np.concatenate([c.normals for c in clouds])
            if all(c.normals is not None for c in clouds)
            else None
        )
        common = set.intersection(*(set(c.attributes) for c in clouds))
        attrs = {k: np.concatenate([c.attributes[k] for c in clouds]) for k in sorted(common)}
        return PointCloud(
            np.concatenate([c.points for c in clouds]), colors, normals, attrs, clouds[0].unit
        )

    def to_open3d(self) -> open3d.geometry.PointCloud:
        """Convert to ``open3d.geometry.PointCloud`` (colours scaled to [0, 1])."""
        import open3d as o3d

        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(self.points)))
        if self.colors is not None:
            pc.colors = o3d.utility.Vector3dVector(self.colors.astype(np.float64) / 255.0)
        if self.normals is not None:
            pc.normals = o3d.utility.Vector3dVector(np.array(self.normals))
        return pc

    @classmethod
    def from_open3d(cls, pc: open3d.geometry.PointCloud, *, unit: str | None = None) -> PointCloud:
        """Convert from ``open3d.geometry.PointCloud``."""
        colors = (
            np.clip(np.round(np.asarray(pc.colors) * 255.0), 0, 255).astype(np.uint8)
            if pc.has_colors()
            else None
        )
        normals = np.asarray(pc.normals).copy() if pc.has_normals() else None
        return cls(np.asarray(pc.points).copy(), colors, normals, unit=unit)

    def __repr__(self) -> str:
        extras = [
            n for n, v in (("colors", self.colors), ("normals", self.normals)) if v is not None
        ]
        extras += list(self.attributes)
        unit = f", unit={self.unit!r}" if self.unit else ""
        return f"PointCloud(n={len(self)}{unit}, fields={extras})"
