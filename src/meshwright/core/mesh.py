"""``Mesh``: a triangle mesh with optional vertex colours/normals and a UV-mapped texture."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from meshwright.core.checks import check_array
from meshwright.core.errors import ValidationError
from meshwright.core.linalg import rows_times
from meshwright.core.pointcloud import PointCloud, check_attributes

if TYPE_CHECKING:  # pragma: no cover
    import open3d
    import trimesh

    from meshwright.core.transform import RigidTransform, SimilarityTransform


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh.

    Attributes:
        vertices: (n, 3) float64, finite, in ``unit``.
        faces: (m, 3) int64 vertex indices, counter-clockwise seen from outside.
        vertex_colors: (n, 3) uint8 RGB, or None.
        vertex_normals: (n, 3) float64, or None.
        uvs: (m, 3, 2) float64 per-corner texture coordinates (u right, v up, [0, 1]), or None.
        texture: (h, w, 3) uint8 RGB image (row 0 at the top), or None; needs ``uvs``.
        vertex_attributes / face_attributes: named arrays with first dimension n / m.
        unit: length unit, or None.
        meta: free-form metadata.
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_colors: np.ndarray | None = None
    vertex_normals: np.ndarray | None = None
    uvs: np.ndarray | None = None
    texture: np.ndarray | None = None
    vertex_attributes: Mapping[str, np.ndarray] = field(default_factory=dict)
    face_attributes: Mapping[str, np.ndarray] = field(default_factory=dict)
    unit: str | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        v = check_array(self.vertices, "vertices", shape=(None, 3), dtype=np.float64)
        faces_in = np.asarray(self.faces)
        if faces_in.size == 0:
            faces_in = faces_in.reshape(0, 3)
        f = check_array(faces_in, "faces", shape=(None, 3), dtype=np.int64)
        n, m = v.shape[0], f.shape[0]
        if m and (f.min() < 0 or f.max() >= n):
            raise ValidationError(
                f"`faces` index vertices 0..{n - 1}, got indices in [{f.min()}, {f.max()}]"
            )
        set_ = object.__setattr__
        set_(self, "vertices", v)
        set_(self, "faces", f)
        if self.vertex_colors is not None:
            set_(
                self,
                "vertex_colors",
                check_array(self.vertex_colors, "vertex_colors", shape=(n, 3), dtype=np.uint8),
            )
        if self.vertex_normals is not None:
            set_(
                self,
                "vertex_normals",
                check_array(self.vertex_normals, "vertex_normals", shape=(n, 3), dtype=np.float64),
            )
        if self.uvs is not None:
            set_(self, "uvs", check_array(self.uvs, "uvs", shape=(m, 3, 2), dtype=np.float64))
        if self.texture is not None:
            if self.uvs is None:
                raise ValidationError("`texture` needs per-corner `uvs` of shape (m, 3, 2)")
            tex = np.asarray(self.texture)
            if tex.ndim == 2:
                tex = np.repeat(tex[:, :, None], 3, axis=2)
            set_(
                self, "texture", check_array(tex, "texture", shape=(None, None, 3), dtype=np.uint8)
            )
            if min(self.texture.shape[:2]) == 0:
                raise ValidationError("`texture` must not be empty")
        set_(self, "vertex_attributes", check_attributes(self.vertex_attributes, n, "vertex"))
        set_(self, "face_attributes", check_attributes(self.face_attributes, m, "face"))
        set_(self, "meta", MappingProxyType(dict(self.meta)))

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    def triangles(self) -> np.ndarray:
        """(m, 3, 3) float64 corner coordinates of every face."""
        return self.vertices[self.faces]

    def face_normals(self) -> np.ndarray:
        """(m, 3) float64 unit face normals (zero for degenerate faces)."""
        tri = self.triangles()
        nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(nrm, axis=1, keepdims=True)
        return np.divide(nrm, length, out=np.zeros_like(nrm), where=length > 0)

    def face_areas(self) -> np.ndarray:
        """(m,) float64 triangle areas in unit²."""
        tri = self.triangles()
        return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)

    def area(self) -> float:
        """Total surface area in unit²."""
        return float(self.face_areas().sum())

    def computed_vertex_normals(self) -> np.ndarray:
        """(n, 3) float64 area-weighted vertex normals (the stored ones if present)."""
        if self.vertex_normals is not None:
            return np.asarray(self.vertex_normals)
        tri = self.triangles()
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        vn = np.zeros_like(self.vertices)
        for k in range(3):
            np.add.at(vn, self.faces[:, k], fn)
        length = np.linalg.norm(vn, axis=1, keepdims=True)
        return np.divide(vn, length, out=np.zeros_like(vn), where=length > 0)

    def bounds(self) -> np.ndarray:
        """(2, 3) float64 min and max corner."""
        if self.n_vertices == 0:
            raise ValidationError("an empty mesh has no bounds")
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def replace(self, **changes: Any) -> Mesh:
        """Return a copy with the given fields replaced."""
        return dataclasses.replace(self, **changes)

    def transformed(self, transform: RigidTransform | SimilarityTransform) -> Mesh:
        """Return the mesh moved by ``transform`` (normals rotate with it)."""
        normals = (
            None if self.vertex_normals is None else rows_times(self.vertex_normals, transform.R.T)
        )
        return self.replace(vertices=transform.apply(self.vertices), vertex_normals=normals)

    def to_pointcloud(self) -> PointCloud:
        """The vertices as a point cloud (colours, normals, attributes and meta kept)."""
        return PointCloud(
            self.vertices,
            self.vertex_colors,
            self.vertex_normals,
            dict(self.vertex_attributes),
            self.unit,
            dict(self.meta),
        )

    def to_trimesh(self) -> trimesh.Trimesh:
        """Convert to ``trimesh.Trimesh`` (vertex colours kept; no processing or merging)."""
        import trimesh

        kwargs: dict[str, Any] = {}
        if self.vertex_colors is not None:
            kwargs["vertex_colors"] = np.asarray(self.vertex_colors)
        if self.vertex_normals is not None:
            kwargs["vertex_normals"] = np.asarray(self.vertex_normals)
        return trimesh.Trimesh(
            np.array(self.vertices), np.array(self.faces), process=False, **kwargs
        )

    @classmethod
    def from_trimesh(cls, tm: trimesh.Trimesh, *, unit: str | None = None) -> Mesh:
        """Convert from ``trimesh.Trimesh`` (vertex colours if it has them)."""
        colors = None
        visual = getattr(tm, "visual", None)
        if visual is not None and getattr(visual, "kind", None) == "vertex":
            colors = np.asarray(visual.vertex_colors)[:, :3]
        return cls(
            np.asarray(tm.vertices, dtype=np.float64), np.asarray(tm.faces), colors, unit=unit
        )

    def to_open3d(self) -> open3d.geometry.TriangleMesh:
        """Convert to ``open3d.geometry.TriangleMesh``."""
        import open3d as o3d

        tm = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(np.array(self.vertices)),
            o3d.utility.Vector3iVector(np.array(self.faces, dtype=np.int32)),
        )
        if self.vertex_colors is not None:
            tm.vertex_colors = o3d.utility.Vector3dVector(np.array(self.vertex_colors) / 255.0)
        if self.vertex_normals is not None:
            tm.vertex_normals = o3d.utility.Vector3dVector(np.array(self.vertex_normals))
        return tm

    @classmethod
    def from_open3d(cls, tm: open3d.geometry.TriangleMesh, *, unit: str | None = None) -> Mesh:
        """Convert from ``open3d.geometry.TriangleMesh``."""
        colors = (
            np.clip(np.round(np.asarray(tm.vertex_colors) * 255), 0, 255).astype(np.uint8)
            if tm.has_vertex_colors()
            else None
        )
        normals = np.asarray(tm.vertex_normals).copy() if tm.has_vertex_normals() else None
        return cls(
            np.asarray(tm.vertices).copy(),
            np.asarray(tm.triangles).astype(np.int64),
            colors,
            normals,
            unit=unit,
        )

    def __repr__(self) -> str:
        extras = [
            n
            for n, v in (
                ("vertex_colors", self.vertex_colors),
                ("vertex_normals", self.vertex_normals),
                ("uvs", self.uvs),
                ("texture", self.texture),
            )
            if v is not None
        ]
        unit = f", unit={self.unit!r}" if self.unit else ""
        return f"Mesh(n_vertices={self.n_vertices}, n_faces={self.n_faces}{unit}, fields={extras})"
