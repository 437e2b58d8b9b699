"""``SurfaceSamples``: the surface points that visibility and colour sampling work on.

A texture is computed at sample points on the mesh: one per vertex for per-vertex colours
(seed 002 colours the vertices of the face scan, eq. 2.17), one per covered texel for a texture
atlas (:func:`meshwright.texture.atlas.texel_samples`). Each sample carries its position, unit
normal (for the viewing-angle weight of eq. 2.18 and the back-face test), the surface area it
stands for (for coverage figures) and the face it lies on (-1 for vertex samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh

__all__ = ["SurfaceSamples", "vertex_samples"]


@dataclass(frozen=True, eq=False)
class SurfaceSamples:
    """Points on a mesh surface with normals and the area each stands for.

    Attributes:
        points: (n, 3) float64 positions, mesh unit.
        normals: (n, 3) float64 unit normals (area-weighted vertex normals for vertex samples,
            face or interpolated normals for texel samples); zero rows where undefined.
        area: (n,) float64 surface area each sample stands for, mesh unit².
        face: (n,) int64 index of the face the sample lies on, -1 for vertex samples.
    """

    points: np.ndarray
    normals: np.ndarray
    area: np.ndarray
    face: np.ndarray

    def __post_init__(self) -> None:
        pts = check_array(self.points, "points", shape=(None, 3), dtype=np.float64)
        n = len(pts)
        nrm = check_array(self.normals, "normals", shape=(n, 3), dtype=np.float64)
        area = check_array(self.area, "area", shape=(n,), dtype=np.float64)
        face = np.asarray(self.face)
        if face.shape != (n,) or not (np.issubdtype(face.dtype, np.integer) or (face.size == 0)):
            raise ValidationError(
                f"`face` must be an ({n},) integer array, got shape {face.shape} {face.dtype}"
            )
        if n and (area < 0).any():
            raise ValidationError("`area` must be >= 0")
        for name, arr in (("points", pts), ("normals", nrm), ("area", area)):
            object.__setattr__(self, name, frozen(arr))
        object.__setattr__(self, "face", frozen(face.astype(np.int64, copy=False)))

    def __len__(self) -> int:
        return int(self.points.shape[0])


def vertex_samples(mesh: Mesh) -> SurfaceSamples:
    """One sample per mesh vertex.

    Args:
        mesh: the mesh (its faces define normals and areas).

    Returns:
        :class:`SurfaceSamples` with ``n_vertices`` samples: the vertices, their unit normals
        (the mesh's stored vertex normals if it has them, else area-weighted face normals),
        area = 1/3 of the adjacent faces' areas (unit²; 0 for vertices in no face) and
        ``face`` = -1.
    """
    v = mesh.vertices
    f = mesh.faces
    n = len(v)
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    e1, e2 = p1 - p0, p2 - p0
    cross = np.empty_like(e1)  # (m, 3), |.| = 2 x the face area
    cross[:, 0] = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
    cross[:, 1] = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
    cross[:, 2] = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    third = np.sqrt(np.einsum("ij,ij->i", cross, cross)) / 6.0
    area = np.zeros(n)
    for k in range(3):
        area += np.bincount(f[:, k], weights=third, minlength=n)
    if mesh.vertex_normals is not None:
        normals = np.array(mesh.vertex_normals, dtype=np.float64)
    else:
        normals = np.zeros((n, 3))
        for k in range(3):
            for j in range(3):
                normals[:, j] += np.bincount(f[:, k], weights=cross[:, j], minlength=n)
    length = np.sqrt(np.einsum("ij,ij->i", normals, normals))[:, None]
    normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    return SurfaceSamples(v, normals, area, np.full(n, -1, dtype=np.int64))
