"""Texel samples of a UV atlas: where a texture's colours live on the surface.

- :func:`texel_samples` rasterises every face in UV space: one :class:`TexelSamples` entry per
  texel centre inside a face, with its 3D point, interpolated normal and the surface area it
  stands for, ready for :func:`meshwright.texture.visibility.visibility` and colour blending.
- :func:`sample_texture` (bilinear lookup), :func:`texel_uvs`, :func:`texel_vertex_colours`.
- Re-exported: :func:`~meshwright.texture.atlas_uv.ensure_uvs` and the other UV-atlas
  functions (:mod:`.atlas_uv`), :func:`~meshwright.texture.bake.bake_texture` (:mod:`.bake`),
  which writes the texel colours into the image, fills unseen texels and pads the charts.

Conventions (:class:`meshwright.core.mesh.Mesh`): per-corner ``uvs`` (m, 3, 2), u right, v up;
an image row 0 is at the top, so texel ``(i, j)`` of an ``h x w`` texture has its centre at
``uv = ((j + 0.5) / w, 1 - (i + 0.5) / h)``.

The UV-space rasteriser is numba (:mod:`._uv_raster`): no library lists per-texel fragments
with barycentrics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.resources import check_memory
from meshwright.texture import _uv_raster
from meshwright.texture.atlas_uv import (
    _require_uvs,
    _size,
    _texel_coordinates,
    ensure_uvs,
    mesh_pieces,
    uv_charts,
    uv_claims,
    uv_problem,
    xatlas_uvs,
)
from meshwright.texture.bake import bake_texture
from meshwright.texture.samples import SurfaceSamples

__all__ = [
    "TexelSamples",
    "bake_texture",
    "ensure_uvs",
    "mesh_pieces",
    "sample_texture",
    "texel_samples",
    "texel_uvs",
    "texel_vertex_colours",
    "uv_charts",
    "uv_claims",
    "uv_problem",
    "xatlas_uvs",
]

#: bytes per texel sample: points, normals, barycentrics (3 x 24), area, face (16), ij (16), flag
_BYTES_PER_TEXEL = 105


@dataclass(frozen=True, eq=False)
class TexelSamples:
    """One surface sample per texel of a UV atlas.

    Attributes:
        samples: :class:`~meshwright.texture.samples.SurfaceSamples`: the point on the surface
            at each texel centre (mesh unit), the interpolated unit normal, the surface area the
            texel stands for (the face's area shared by its texels, unit²) and the face index.
        ij: (n, 2) int64 texel (row, column), row 0 at the top of the image.
        size: (height, width) of the texture, texels.
        barycentric: (n, 3) float64 barycentric coordinates of the point in its face (corner
            order of ``mesh.faces``).
        covered: (n,) bool: True where the texel centre lies inside the face; False for the one
            texel given to each face too small in UV space to contain a texel centre (its
            centroid's texel; such a texel may also belong to another face).
        face_chart: (m,) int64 chart label of every face (:func:`uv_charts`): unseen texels
            are filled only from texels of the same chart.
    """

    samples: SurfaceSamples
    ij: np.ndarray
    size: tuple[int, int]
    barycentric: np.ndarray | None = None
    covered: np.ndarray | None = None
    face_chart: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.samples)
        object.__setattr__(
            self, "ij", frozen(check_array(self.ij, "ij", shape=(n, 2), dtype=np.int64))
        )
        height, width = _size(self.size)
        object.__setattr__(self, "size", (height, width))
        if n and (
            self.ij.min() < 0 or self.ij[:, 0].max() >= height or self.ij[:, 1].max() >= width
        ):
            raise ValidationError(f"`ij` must index a {height} x {width} texture")
        if self.barycentric is not None:
            bary = check_array(self.barycentric, "barycentric", shape=(n, 3), dtype=np.float64)
            object.__setattr__(self, "barycentric", frozen(bary))
        if self.covered is not None:
            cov = np.asarray(self.covered, dtype=bool)
            if cov.shape != (n,):
                raise ValidationError(f"`covered` must have shape ({n},), got {cov.shape}")
            object.__setattr__(self, "covered", frozen(cov))
        if self.face_chart is not None:
            chart = np.asarray(self.face_chart, dtype=np.int64)
            if chart.ndim != 1 or (n and self.samples.face.max() >= len(chart)):
                raise ValidationError("`face_chart` must hold a label for every face")
            object.__setattr__(self, "face_chart", frozen(chart))

    def __len__(self) -> int:
        return len(self.samples)


def texel_samples(mesh: Mesh, size: int | tuple[int, int]) -> TexelSamples:
    """Rasterise every face in UV space: one surface sample per texel centre it contains.

    A texel centre exactly on a shared edge belongs to one face only (see
    :mod:`meshwright.texture._uv_raster`). Each face too small in UV space to contain a texel
    centre gets the texel of its UV centroid (``covered`` False), so every face is sampled.
    Parts of faces outside [0, 1]² get no texels.

    Args:
        mesh: a mesh with ``uvs`` (m, 3, 2).
        size: texture side, or (height, width), texels.

    Returns:
        :class:`TexelSamples` (sorted by face): points (n, 3) on the surface, unit normals
        interpolated from the mesh's vertex normals (``computed_vertex_normals``, area-weighted
        unless stored; the face normal where they cancel), area per texel (the face's area
        divided among its texels, so the areas add up to the mesh's area, unit²).

    Raises:
        ValidationError: no UVs, non-finite UVs, a bad size.
        ResourceError: the samples would not fit the memory budget.
    """
    uvs = _require_uvs(mesh)
    height, width = _size(size)
    m = mesh.n_faces
    x, y = _texel_coordinates(uvs, height, width)
    counts = np.asarray(_uv_raster.count_texels(x, y, width, height))
    lonely = np.flatnonzero(counts == 0)
    n_main = int(counts.sum())
    n = n_main + len(lonely)
    check_memory(
        n * _BYTES_PER_TEXEL,
        option=f"--texture-size {max(height, width)}",
        what="the texel samples",
        advice="use a smaller texture",
    )
    offsets = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    corners = np.ascontiguousarray(mesh.triangles())
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    twice_area = np.linalg.norm(cross, axis=1)
    face_normals = np.divide(
        cross, twice_area[:, None], out=np.zeros_like(cross), where=twice_area[:, None] > 0
    )
    corner_normals = np.ascontiguousarray(_vertex_normals(mesh, cross)[mesh.faces])
    ij = np.empty((n, 2), dtype=np.int64)
    bary = np.empty((n, 3))
    points = np.empty((n, 3))
    normals = np.empty((n, 3))
    face = np.empty(n, dtype=np.int64)
    if n_main:
        _uv_raster.fill_texels(
            x, y, width, height, offsets, corners, corner_normals, face_normals,
            face, ij, bary, points, normals,
        )  # fmt: skip
    if len(lonely):
        # faces without a texel centre: the texel of the UV centroid
        cx = x[lonely].mean(axis=1)
        cy = y[lonely].mean(axis=1)
        ij[n_main:, 0] = np.clip(np.rint(cy), 0, height - 1).astype(np.int64)
        ij[n_main:, 1] = np.clip(np.rint(cx), 0, width - 1).astype(np.int64)
        bary[n_main:] = 1.0 / 3.0
        points[n_main:] = corners[lonely].mean(axis=1)
        mixed = corner_normals[lonely].sum(axis=1)
        length = np.linalg.norm(mixed, axis=1, keepdims=True)
        normals[n_main:] = np.where(
            length > 1e-12, mixed / np.maximum(length, 1e-300), face_normals[lonely]
        )
        face[n_main:] = lonely
    per_face = np.maximum(counts, 0)
    per_face[lonely] = 1
    area = (0.5 * twice_area / per_face)[face]
    covered = np.zeros(n, dtype=bool)
    covered[:n_main] = True
    return TexelSamples(
        SurfaceSamples(points, normals, area, face),
        ij,
        (height, width),
        bary,
        covered,
        uv_charts(mesh),
    )


def _vertex_normals(mesh: Mesh, cross: np.ndarray) -> np.ndarray:
    """(n, 3) the mesh's stored vertex normals, else area-weighted ones (as
    ``Mesh.computed_vertex_normals``) from the faces' cross products (m, 3)."""
    if mesh.vertex_normals is not None:
        return np.asarray(mesh.vertex_normals)
    flat = mesh.faces.ravel()
    n = mesh.n_vertices
    summed = np.column_stack(
        [np.bincount(flat, weights=np.repeat(cross[:, k], 3), minlength=n) for k in range(3)]
    )
    length = np.linalg.norm(summed, axis=1, keepdims=True)
    return np.divide(summed, length, out=np.zeros_like(summed), where=length > 0)


def texel_uvs(texels: TexelSamples) -> np.ndarray:
    """(n, 2) float64 UV of each texel centre: ``((j + 0.5) / w, 1 - (i + 0.5) / h)``."""
    height, width = texels.size
    ij = texels.ij
    return np.column_stack([(ij[:, 1] + 0.5) / width, 1.0 - (ij[:, 0] + 0.5) / height])


def texel_vertex_colours(mesh: Mesh, texels: TexelSamples, colours: np.ndarray) -> np.ndarray:
    """Per-vertex colours interpolated at the texels (barycentric in each texel's face).

    Args:
        mesh: the mesh the texels were made from.
        texels: from :func:`texel_samples` (with barycentrics).
        colours: (n_vertices, c) per-vertex values (e.g. RGB 0-255).

    Returns:
        (n_texels, c) float64 interpolated values.
    """
    if texels.barycentric is None:
        raise ValidationError("the texel samples carry no barycentric coordinates")
    values = np.asarray(colours, dtype=np.float64)
    if values.ndim != 2 or len(values) != mesh.n_vertices:
        raise ValidationError(
            f"`colours` must have one row per vertex ({mesh.n_vertices}), got {values.shape}"
        )
    corners = mesh.faces[texels.samples.face]  # (n, 3)
    out = np.zeros((len(texels), values.shape[1]))
    for k in range(3):
        out += texels.barycentric[:, k, None] * values[corners[:, k]]
    return out


def sample_texture(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup of an image at UV coordinates (clamped at the image border).

    Args:
        image: (h, w, c) or (h, w) image, row 0 at the top.
        uv: (..., 2) texture coordinates, u right, v up ([0, 1] spans the image; pixel centres
            at ((j + 0.5) / w, 1 - (i + 0.5) / h)).

    Returns:
        (..., c) (or (...)) float64 values.
    """
    img = np.asarray(image)
    coords = np.asarray(uv, dtype=np.float64)
    if coords.shape[-1] != 2:
        raise ValidationError(f"`uv` must end in 2 coordinates, got shape {coords.shape}")
    h, w = img.shape[:2]
    flat = coords.reshape(-1, 2)
    x = np.clip(flat[:, 0] * w - 0.5, 0.0, w - 1.0)
    y = np.clip((1.0 - flat[:, 1]) * h - 0.5, 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), max(w - 2, 0))
    y0 = np.minimum(np.floor(y).astype(np.int64), max(h - 2, 0))
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx = x - x0
    fy = y - y0
    if img.ndim == 3:
        fx = fx[:, None]
        fy = fy[:, None]
    src = img  # indexed first, then promoted to float64 by the weights
    top = src[y0, x0] * (1.0 - fx) + src[y0, x1] * fx
    bottom = src[y1, x0] * (1.0 - fx) + src[y1, x1] * fx
    out = top * (1.0 - fy) + bottom * fy
    return out.reshape(coords.shape[:-1] + img.shape[2:])
