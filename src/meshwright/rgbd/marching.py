"""Surfaces of a :class:`~meshwright.rgbd.tsdf.TSDFVolume`: marching cubes and zero-level points.

The allocated blocks are grouped into chunks of ``CHUNK^3`` blocks; each chunk is gathered
into a dense volume one voxel larger than the chunk (so every cell lies in exactly one chunk)
together with a mask of the cells whose 8 voxels were all observed (weight > 0), and
scikit-image's ``marching_cubes`` (Lewiner) runs on it at the zero level. Vertices are then
welded across chunks by their lattice position (a vertex sits on a lattice edge, at a position
both chunks compute from the same two voxel values), degenerate triangles dropped, and the
vertices get normals (normalised tsdf gradient) and colours (trilinear) from the volume.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.core.resources import check_memory
from meshwright.rgbd import _tsdf_kernels as kern

if TYPE_CHECKING:  # pragma: no cover
    from meshwright.rgbd.tsdf import TSDFVolume

CHUNK = 4  # blocks per chunk edge


def _empty_mesh() -> Mesh:
    return Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), unit="m")


def _chunk_surfaces(volume: TSDFVolume) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (voxel units, global lattice) and faces of all chunks, not yet welded."""
    from skimage.measure import marching_cubes

    grid, origin, tsdf, weight, _, coords = volume._state()
    B = volume.block
    size = CHUNK * B + 1
    chunks = np.unique(coords // CHUNK, axis=0)
    verts: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    offset = 0
    for ch in chunks:
        start = (ch * CHUNK * B).astype(np.int64)
        vol, mask = kern.gather_chunk(grid, origin, volume._shift, tsdf, weight, start, size)
        if not mask.any():
            continue
        inside = vol < 0
        if not inside.any() or inside.all():
            continue
        try:
            v, f, _, _ = marching_cubes(vol, 0.0, mask=mask, gradient_direction="descent")
        except (ValueError, RuntimeError):  # no crossing inside the masked cells
            continue
        if len(f) == 0:
            continue
        verts.append(v.astype(np.float64) + start)
        faces.append(f.astype(np.int64) + offset)
        offset += len(v)
    if not faces:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(verts), np.concatenate(faces)


def _weld(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge the copies of each vertex (one per chunk that holds its lattice edge).

    A vertex lies on the lattice edge from ``floor(v)`` along the axis of its fractional
    coordinate (on a lattice point: any edge there, they all coincide); the key packs both.
    """
    base = np.floor(verts)
    frac = verts - base
    axis = np.argmax(frac, axis=1)
    ijk = base.astype(np.int64)
    ijk -= ijk.min(axis=0)
    span = ijk.max(axis=0) + 1
    key = ((ijk[:, 0] * span[1] + ijk[:, 1]) * span[2] + ijk[:, 2]) * 3 + axis
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    f = inverse.reshape(-1)[faces]
    good = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[good]
    used = np.zeros(len(first), dtype=bool)
    used[f.ravel()] = True
    remap = np.cumsum(used) - 1
    return verts[first][used], remap[f]


def extract_mesh(volume: TSDFVolume) -> Mesh:
    """Marching-cubes mesh of ``volume`` (see the module docstring), metres."""
    if volume.n_blocks == 0:
        return _empty_mesh()
    B = volume.block
    # a surface crosses a block in about 2 B^2 cells; ~150 bytes per vertex on the way
    check_memory(
        float(volume.n_blocks) * 2 * B * B * 150.0,
        option=f"--voxel {volume.voxel:g}",
        what=f"the mesh of {volume.n_blocks} TSDF blocks",
        advice="use larger voxels",
    )
    verts, faces = _chunk_surfaces(volume)
    if len(faces) == 0:
        return _empty_mesh()
    verts, faces = _weld(verts, faces)
    points = verts * volume.voxel
    normals, colors, ok = _vertex_attributes(volume, points)
    mesh = Mesh(points, faces, vertex_colors=colors if volume.color else None, unit="m")
    if not ok.all():  # at the edge of the observed region: the normal of the faces around
        normals[~ok] = mesh.computed_vertex_normals()[~ok]
    return mesh.replace(vertex_normals=normals)


def _vertex_attributes(
    volume: TSDFVolume, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    grid, origin, tsdf, weight, color, _ = volume._state()
    return kern.sample_points(
        grid, origin, volume._shift, tsdf, weight, color, volume.color,
        np.ascontiguousarray(points), volume.voxel,
    )  # fmt: skip


def extract_cloud(volume: TSDFVolume) -> PointCloud:
    """The welded marching-cubes vertices with normals (tsdf gradient) and colours, metres."""
    mesh = extract_mesh(volume)
    if mesh.n_vertices == 0:
        return PointCloud(np.zeros((0, 3)), unit="m")
    normals = mesh.vertex_normals
    assert normals is not None
    return PointCloud(mesh.vertices, mesh.vertex_colors, normals, unit="m")
