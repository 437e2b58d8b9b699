"""Photos of a mesh: the ray-cast renderer against independent per-pixel checks.

The checks do not reuse the renderer's own formulas: the colour is recomputed from the pixel's
ray (``Camera.rays``) cut with the seen face's plane, area-ratio barycentrics and scipy's
bilinear ``map_coordinates``; masks and depths come from a small z-buffer rasteriser of the
projected triangles (pixel centre inside the projected triangle, perspective-correct depth).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

import meshwright.io
from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.io._images import read_texture
from meshwright.synth.mesh_photos import (
    cameras_around,
    mesh_photos,
    render_mesh,
    render_mesh_colours,
    sample_texture,
)
from meshwright.synth.render import Lighting, linearize, pixel_grid
from meshwright.synth.scene import sphere_scene


def _spot(data_dir: Path) -> Mesh:
    folder = data_dir / "meshes" / "spot_textured"
    mesh = meshwright.io.load(folder / "spot_triangulated.obj")
    assert isinstance(mesh, Mesh)
    return mesh.replace(texture=read_texture(folder / "spot_texture.png"), meta={})


def _expected_colours(mesh: Mesh, camera: Camera, face: np.ndarray) -> tuple[np.ndarray, ...]:
    """Texture colour at each hit pixel, recomputed from the ray and the seen face's plane."""
    pix = pixel_grid(camera.width, camera.height)[face.ravel() >= 0]
    f = face.ravel()[face.ravel() >= 0]
    o, d = camera.rays(pix)
    tri = mesh.triangles()[f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    t = np.einsum("ij,ij->i", nrm, tri[:, 0] - o) / np.einsum("ij,ij->i", nrm, d)
    p = o + t[:, None] * d
    # barycentrics by sub-triangle areas (signed along the face normal)
    area = np.einsum("ij,ij->i", nrm, nrm)
    w = np.stack(
        [
            np.einsum("ij,ij->i", np.cross(tri[:, (k + 1) % 3] - p, tri[:, (k + 2) % 3] - p), nrm)
            / area
            for k in range(3)
        ],
        axis=1,
    )
    w = np.clip(w, 0.0, None)
    w /= w.sum(axis=1, keepdims=True)
    assert mesh.uvs is not None and mesh.texture is not None
    uv = np.einsum("ij,ijk->ik", w, mesh.uvs[f])
    h, wd = mesh.texture.shape[:2]
    rows = (1.0 - uv[:, 1]) * h - 0.5
    cols = uv[:, 0] * wd - 0.5
    tex = mesh.texture.astype(np.float64)
    colour = np.stack(
        [map_coordinates(tex[:, :, c], [rows, cols], order=1, mode="nearest") for c in range(3)],
        axis=1,
    )
    return colour, p, pix


@pytest.mark.slow
def test_spot_photos_match_the_texture_up_to_the_exposure(data_dir: Path) -> None:
    spot = _spot(data_dir)
    cams = cameras_around(spot, 4, up=(0, 1, 0), dist=(-0.08, 0.02, 0.001, -0.001, 0.0))
    gains = [1.0, 0.8, 1.2, 0.9]
    wb = [[1.0, 1.0, 1.0], [1.05, 1.0, 0.95], [0.9, 1.0, 1.1], [1.0, 0.97, 1.0]]
    photos = mesh_photos(spot, cams, gains=gains, white_balance=wb)
    assert photos.gammas.tolist() == [1.0] * 4 and photos.noise == 0.0
    worst = 0.0
    for i, (cam, r) in enumerate(zip(photos.cameras, photos.renderings, strict=True)):
        assert 0.1 < r.mask.mean() < 0.3  # spot fills part of every photo
        np.testing.assert_array_equal(r.mask, r.face >= 0)
        colour, p, pix = _expected_colours(spot, cam, r.face)
        # the hit point lies on the pixel's ray (distortion included) and is the renderer's
        np.testing.assert_allclose(r.points[r.mask], p, atol=1e-9)
        np.testing.assert_allclose(cam.project(p), pix, atol=1e-6)
        np.testing.assert_allclose(r.albedo[r.mask], colour, atol=1e-6)
        expected = np.clip(colour * gains[i] * np.asarray(wb[i]), 0.0, 255.0)
        err = np.abs(photos.images[i][r.mask].astype(np.float64) - expected)
        worst = max(worst, float(err.max()))
        assert err.max() <= 0.5 + 1e-6  # uint8 rounding only
        assert np.all(photos.images[i][~r.mask] == 0)  # black background
        # linearize undoes the exposure up to the rounding
        lin = linearize(photos.images[i][r.mask], exposure=gains[i], white_balance=wb[i])
        unclipped = np.all(expected < 254.5, axis=1)
        bound = 0.5 / (gains[i] * np.asarray(wb[i])) + 1e-6
        assert np.all((np.abs(255 * lin - colour) <= bound)[unclipped])
    assert worst > 0.3  # the check is not vacuous: rounding errors are seen


def _zbuffer(mesh: Mesh, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(h, w) depth (inf where empty) and face of the nearest projected triangle per pixel
    centre; for an undistorted camera."""
    assert not np.any(camera.dist)
    uv, z = camera.project(mesh.vertices, return_depth=True)
    assert np.all(z > 0)
    h, w = camera.height, camera.width
    depth = np.full((h, w), np.inf)
    face = np.full((h, w), -1, dtype=np.int64)
    for fi, tri in enumerate(mesh.faces):
        q = uv[tri]
        lo = np.maximum(np.ceil(q.min(axis=0)), 0).astype(int)
        hi = np.minimum(np.floor(q.max(axis=0)), [w - 1, h - 1]).astype(int)
        if np.any(hi < lo):
            continue
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        px = np.column_stack([xs.ravel(), ys.ravel()]).astype(np.float64)
        a, b, c = q
        den = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1])
        if den == 0:
            continue
        l0 = ((b[1] - c[1]) * (px[:, 0] - c[0]) + (c[0] - b[0]) * (px[:, 1] - c[1])) / den
        l1 = ((c[1] - a[1]) * (px[:, 0] - c[0]) + (a[0] - c[0]) * (px[:, 1] - c[1])) / den
        l2 = 1.0 - l0 - l1
        inside = (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
        if not inside.any():
            continue
        zi = 1.0 / (l0 / z[tri[0]] + l1 / z[tri[1]] + l2 / z[tri[2]])[inside]
        cx, cy = px[inside, 0].astype(int), px[inside, 1].astype(int)
        nearer = zi < depth[cy, cx]
        depth[cy[nearer], cx[nearer]] = zi[nearer]
        face[cy[nearer], cx[nearer]] = fi
    return depth, face


@pytest.mark.slow
def test_spot_masks_and_depths_agree_with_a_projection_zbuffer(data_dir: Path) -> None:
    spot = _spot(data_dir)
    cams = cameras_around(spot, 3, up=(0, 1, 0), width=320, height=240, start_deg=20.0)
    for cam in cams:
        r = render_mesh(spot, cam)
        depth, face = _zbuffer(spot, cam)
        ref_mask = np.isfinite(depth)
        # pixel centres within float32 precision of a silhouette edge may differ, no more
        assert np.count_nonzero(r.mask != ref_mask) <= 3
        both = r.mask & ref_mask
        assert both.sum() > 0.1 * cam.width * cam.height
        np.testing.assert_allclose(r.depth[both], depth[both], rtol=1e-9)
        # the same face, except where the pixel's hit point lies on an edge shared by two
        assert np.mean(r.face[both] == face[both]) > 0.995


def test_vertex_colours_and_lambert_shading_on_a_sphere() -> None:
    scene = sphere_scene(0.05)
    mesh = scene.mesh(0.002)
    assert mesh.vertex_colors is not None
    mesh = mesh.replace(vertex_normals=None)
    cam = cameras_around(mesh, 1, width=160, height=120, elevations_deg=(20.0,))[0]
    light = Lighting(direction=(0.3, -0.8, 0.5), ambient=0.2, diffuse=0.8)
    r = render_mesh(mesh, cam, lighting=light, exposure=0.9)
    assert r.meta["colour"] == "vertex" and r.meta["shading"] == "lambert"
    m = r.mask
    # the hits lie on the sphere to the chord error of a 2 mm triangulation
    radius = np.linalg.norm(r.points[m], axis=1)
    assert np.abs(radius - 0.05).max() < 2e-5
    # shading follows the analytic normal
    n_true = r.points[m] / radius[:, None]
    want = 0.2 + 0.8 * np.maximum(n_true @ np.asarray(light.direction), 0.0)
    assert np.abs(r.shade[m] - want).max() < 5e-3
    # albedo = interpolated vertex colours, within the colour range of the seen face
    cols = mesh.vertex_colors[mesh.faces[r.face[m]]].astype(np.float64)
    assert np.all(r.albedo[m] >= cols.min(axis=1) - 1e-9)
    assert np.all(r.albedo[m] <= cols.max(axis=1) + 1e-9)
    value = np.clip(0.9 * r.albedo[m] * r.shade[m, None], 0, 255)
    assert np.abs(r.image[m] - value).max() <= 0.5 + 1e-6
    # the unlit colours of the model, as a report compares them with a photo
    image, mask = render_mesh_colours(mesh, cam)
    np.testing.assert_array_equal(mask, m)
    assert np.abs(image[m] - r.albedo[m]).max() <= 0.5 + 1e-6 and not image[~m].any()


def test_cameras_around_see_the_whole_mesh() -> None:
    mesh = sphere_scene(0.05, center=(0.1, -0.2, 0.3)).mesh(0.005)
    cams = cameras_around(mesh, 6, up=(0, 1, 0), width=300, height=200, dist=(-0.05, 0, 0, 0, 0))
    centre = mesh.vertices.min(axis=0) / 2 + mesh.vertices.max(axis=0) / 2
    dists = [np.linalg.norm(c.center - centre) for c in cams]
    np.testing.assert_allclose(dists, dists[0])
    heights = {round(float((c.center - centre) @ [0, 1, 0]) / dists[0], 6) for c in cams}
    assert heights == {round(np.sin(np.radians(30.0)), 6), round(np.sin(np.radians(-10.0)), 6)}
    for cam in cams:
        np.testing.assert_allclose(cam.project(centre[None])[0], [cam.cx, cam.cy], atol=1e-9)
        assert cam.in_image(cam.project(mesh.vertices)).all()
    assert [c.name for c in cams] == [f"photo_{k:02d}" for k in range(6)]


def test_default_gains_and_sample_texture_convention() -> None:
    mesh = sphere_scene(0.05).mesh(0.01)
    cams = cameras_around(mesh, 4, width=40, height=30)
    photos = mesh_photos(mesh, cams, noise=1.0, seed=3)
    assert photos.gains[0] == 1.0 and np.all((photos.gains >= 0.8) & (photos.gains <= 1.2))
    assert len(set(photos.gains.tolist())) == 4
    # noise: the same rendering without noise differs by about 1 DN
    quiet = mesh_photos(mesh, cams, gains=photos.gains)
    diff = photos.images[1].astype(float) - quiet.images[1]
    assert 0.6 < diff[photos.masks[1]].std() < 1.4
    # texel (row, col) centre sits at u = (col + 0.5) / w, v = 1 - (row + 0.5) / h
    tex = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    uv = np.array([[(2 + 0.5) / 5, 1 - (1 + 0.5) / 4], [0.0, 1.0], [1.2, -0.3]])
    got = sample_texture(tex, uv)
    np.testing.assert_array_equal(got, [tex[1, 2], tex[0, 0], tex[3, 4]])
    half = sample_texture(tex, [[(2 + 1.0) / 5, 1 - (1 + 0.5) / 4]])
    np.testing.assert_allclose(half[0], (tex[1, 2].astype(float) + tex[1, 3]) / 2)


def test_bad_input_gets_clear_errors() -> None:
    bare = Mesh(np.eye(3), [[0, 1, 2]])
    cam = cameras_around(bare, 1, width=20, height=10)[0]
    with pytest.raises(ValidationError, match="neither a texture"):
        render_mesh(bare, cam)
    with pytest.raises(ValidationError, match="no faces"):
        render_mesh(Mesh(np.eye(3), np.zeros((0, 3))), cam)
    with pytest.raises(ValidationError, match="no texture"):
        render_mesh(bare.replace(vertex_colors=np.zeros((3, 3))), cam, colour="texture")
    with pytest.raises(ValidationError, match="`gains`"):
        mesh_photos(bare.replace(vertex_colors=np.zeros((3, 3))), [cam], gains=[0.0])
    with pytest.raises(ValidationError, match="`n`"):
        cameras_around(bare, 0)
