"""Texture mapping at seed 002's scale: five photos onto a ~260k-vertex face mesh.

Run: ``.venv/bin/python benchmarks/bench_texture.py [TEXTURE_SIZE]`` (default 4096).

Input, generated before any timing (its time is printed, not counted):

- the mesh: meshwright.synth's face scene (a face relief on a ground disc, metres)
  triangulated at 0.64 mm: 259,678 vertices and 518,208 triangles (seed 002's laser scan:
  261,760 vertices, 485,711 triangles), vertex colours = the true albedo; UVs = the planar
  projection of the scan onto the xy plane (the scene is a height field: the scanner grid's
  own parameterisation, no fold, one chart), so every method gets the same atlas and no
  method pays for UV charting here;
- five 1162 x 778 photos (seed 002's Nikon D200 frames) from seed 002's five directions
  (front, left, right, chin side, forehead side; :func:`meshwright.synth.photos.
  default_photo_cameras`, distortion set to zero because Open3D's projection has none),
  rendered by :func:`meshwright.synth.mesh_photos.mesh_photos` (exact ray casting of the mesh)
  with exposure gains U(0.8, 1.2) (photo 0 at 1) and 1 DN sensor noise.

Timed, once each (the reference takes minutes at 4096):

- ``open3d``: ``open3d.t.geometry.TriangleMesh.project_images_to_albedo`` (Open3D 0.20:
  images, (3, 3) intrinsics, (4, 4) world-to-camera extrinsics, ``tex_size``), with the
  mesh's UVs as its ``texture_uvs``; the conversion to Open3D tensors is not timed;
- ``meshwright``: :func:`run_meshwright` (the texture pipeline on the same mesh, photos and
  cameras).

Prints the time of each, the ratio meshwright / Open3D (< 1: meshwright is faster), the texture
size, and the PSNR of each result against the true albedo at the vertices that some photo sees
(Open3D corrects no exposure differences, so its PSNR shows what they cost). Goals (issue 11):
per-vertex colours <= 2 s on 2 cores, <= 5 s including a 4096 x 4096 texture.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

RESOLUTION = 0.00064  # metres: edge length of the face scene's triangulation
WIDTH, HEIGHT = 1162, 778  # pixels: seed 002's photos
N_PHOTOS = 5
NOISE = 1.0  # DN


def make_input() -> tuple[Any, tuple[np.ndarray, ...], tuple[Any, ...], Any]:
    """The mesh (vertex albedo and planar UVs), the photos, their cameras, and the photo set
    (exposures and per-pixel ground truth)."""
    from meshwright.synth.mesh_photos import mesh_photos
    from meshwright.synth.photos import default_photo_cameras
    from meshwright.synth.scene import face_scene

    scene = face_scene()
    mesh = scene.mesh(RESOLUTION)
    lo = mesh.vertices[:, :2].min(axis=0)
    span = float((mesh.vertices[:, :2].max(axis=0) - lo).max())
    uv = (mesh.vertices[:, :2] - lo) / span
    corners = uv[mesh.faces]
    d1, d2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    assert np.all(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] > 0), "planar UVs fold"
    mesh = mesh.replace(uvs=corners)
    cameras = tuple(
        c.replace(dist=np.zeros(5))
        for c in default_photo_cameras(scene, n_photos=N_PHOTOS, width=WIDTH, height=HEIGHT)
    )
    photos = mesh_photos(mesh, cameras, noise=NOISE, seed=2)
    return mesh, photos.images, cameras, photos


def vertex_uvs(mesh: Any) -> np.ndarray:
    """(n, 2) UV of every vertex (the planar UVs are the same at every corner of a vertex)."""
    uv = np.zeros((mesh.n_vertices, 2))
    uv[mesh.faces.ravel()] = mesh.uvs.reshape(-1, 2)
    return uv


def seen_vertices(mesh: Any, photos: Any) -> np.ndarray:
    """(n,) bool: a vertex of a face that some photo's pixel centre sees."""
    seen = np.zeros(mesh.n_vertices, dtype=bool)
    for r in photos.renderings:
        seen[np.unique(mesh.faces[r.face[r.mask]])] = True
    return seen


def psnr(colours: np.ndarray, truth: np.ndarray) -> float:
    """PSNR in dB of (n, 3) colours against (n, 3) true colours, 0..255."""
    mse = float(np.mean((np.asarray(colours, np.float64) - np.asarray(truth, np.float64)) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(255.0**2 / mse)


def run_open3d(
    mesh: Any, images: Sequence[np.ndarray], cameras: Sequence[Any], size: int
) -> tuple[float, np.ndarray]:
    """Time ``project_images_to_albedo``: (seconds, (size, size, 3) uint8 texture)."""
    import open3d as o3d

    tmesh = o3d.t.geometry.TriangleMesh()
    tmesh.vertex.positions = o3d.core.Tensor(mesh.vertices.astype(np.float32))
    tmesh.triangle.indices = o3d.core.Tensor(mesh.faces.astype(np.int32))
    tmesh.triangle.texture_uvs = o3d.core.Tensor(mesh.uvs.astype(np.float32))
    imgs = [o3d.t.geometry.Image(o3d.core.Tensor(np.ascontiguousarray(im))) for im in images]
    intrinsics = [o3d.core.Tensor(c.K) for c in cameras]
    extrinsics = []
    for c in cameras:
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = c.R, c.t
        extrinsics.append(o3d.core.Tensor(pose))
    t0 = time.perf_counter()
    albedo = tmesh.project_images_to_albedo(imgs, intrinsics, extrinsics, size, True)
    seconds = time.perf_counter() - t0
    return seconds, np.asarray(albedo.as_tensor().numpy())[:, :, :3]


# ----------------------------------------------------------------------------------------------
# meshwright half: THE LEAD REPLACES THIS FUNCTION when meshwright.texture lands.
def run_meshwright(
    mesh: Any, photos: Sequence[np.ndarray], cameras: Sequence[Any], size: int = 4096
) -> Any:
    """Texture ``mesh`` from ``photos`` (n (778, 1162, 3) uint8) and their ``cameras`` with
    meshwright's texture layer, as the pipeline does it (visibility, colours, radiometric
    correction, smooth blending, fill; then the atlas on ``mesh.uvs``: texel samples, their
    colours from the vertices' visibility (the pipeline's choice for triangles this small in
    the photos), bake). Returns the mesh with vertex colours and the texture; prints the
    time of the per-vertex part and of the atlas part."""
    from meshwright.texture.atlas import bake_texture, texel_samples
    from meshwright.texture.blend import blend, blend_weights
    from meshwright.texture.colours import sample_colours
    from meshwright.texture.fill import fill_unseen
    from meshwright.texture.radiometric import apply_radiometric, radiometric_gains
    from meshwright.texture.samples import vertex_samples
    from meshwright.texture.texel_colours import texel_colours_from_vertices
    from meshwright.texture.visibility import visibility

    bare = mesh.replace(vertex_colors=None)
    t0 = time.perf_counter()
    vis = visibility(bare, cameras, vertex_samples(bare))
    raw = sample_colours(photos, vis)
    weights = blend_weights(vis, "smooth")
    radio = radiometric_gains(raw, weights)
    colours, seen = blend(apply_radiometric(raw, radio), weights)
    filled, _ = fill_unseen(bare, colours, seen)
    t_vertex = time.perf_counter() - t0
    t0 = time.perf_counter()
    texels = texel_samples(bare, size)
    col_t, seen_t = texel_colours_from_vertices(
        bare, texels, vis.pixels, weights, photos, radio=radio
    )
    image = bake_texture(texels, col_t, seen_t)
    t_atlas = time.perf_counter() - t0
    print(
        f"  meshwright per-vertex colours {t_vertex:6.2f} s (goal <= 2 s); atlas {size}x{size} "
        f"{t_atlas:6.2f} s; both {t_vertex + t_atlas:6.2f} s (goal <= 5 s)"
    )
    return bare.replace(
        vertex_colors=np.clip(np.rint(filled), 0, 255).astype(np.uint8), texture=image
    )


# ----------------------------------------------------------------------------------------------


def main() -> None:
    from meshwright.synth.mesh_photos import sample_texture

    size = int(sys.argv[1]) if len(sys.argv) > 1 else 4096
    t0 = time.perf_counter()
    mesh, images, cameras, photos = make_input()
    t_data = time.perf_counter() - t0
    truth = np.asarray(mesh.vertex_colors, dtype=np.float64)
    seen = seen_vertices(mesh, photos)
    uv = vertex_uvs(mesh)
    print(
        f"input: {mesh.n_vertices:,} vertices, {mesh.n_faces:,} triangles, {len(images)} photos "
        f"{WIDTH}x{HEIGHT}, gains {np.round(photos.gains, 3).tolist()}; "
        f"{seen.mean():.1%} of the vertices seen; generated in {t_data:.1f} s (not timed)"
    )

    t_o3d, tex = run_open3d(mesh, images, cameras, size)
    o3d_psnr = psnr(sample_texture(tex, uv)[seen], truth[seen])
    print(
        f"  open3d project_images_to_albedo {t_o3d:8.2f} s   texture {tex.shape[1]}x"
        f"{tex.shape[0]}   PSNR vs albedo {o3d_psnr:.2f} dB"
    )

    t0 = time.perf_counter()
    result = run_meshwright(mesh, images, cameras, size)
    t_ours = time.perf_counter() - t0
    if result is None:
        print("  meshwright: not built yet")
        return
    parts = [f"  meshwright {t_ours:8.2f} s   ratio {t_ours / t_o3d:.3f}"]
    if getattr(result, "vertex_colors", None) is not None:
        parts.append(f"vertex PSNR {psnr(result.vertex_colors[seen], truth[seen]):.2f} dB")
    if getattr(result, "texture", None) is not None:
        ours = result.texture
        parts.append(f"texture {ours.shape[1]}x{ours.shape[0]}")
        if result.uvs is not None and result.uvs.shape == mesh.uvs.shape:
            baked = sample_texture(ours, vertex_uvs(result))
            parts.append(f"texture PSNR {psnr(baked[seen], truth[seen]):.2f} dB")
    print("   ".join(parts))


if __name__ == "__main__":
    main()
