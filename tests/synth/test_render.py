"""Rendering: exact depth and geometry per pixel, distortion, exposure, noise, visibility."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError
from meshwright.synth import (
    Lighting,
    cast_rays,
    default_scene,
    expose,
    intrinsics,
    linearize,
    look_at,
    render,
    sphere_scene,
    view_from,
    visible_in_camera,
)

DIST = (-0.15, 0.04, 1e-3, -8e-4, 0.0)


@pytest.fixture(scope="module")
def scene():
    return default_scene()


@pytest.fixture(scope="module")
def camera(scene) -> Camera:
    cam = intrinsics(320, 240, hfov_deg=55.0, cx=163.2, cy=117.9, dist=DIST)
    return view_from(cam, scene.center(), distance=0.75, azimuth_deg=25.0, elevation_deg=50.0)


@pytest.fixture(scope="module")
def rendering(scene, camera):
    return render(scene, camera, noise=1.0, seed=4)


def test_depth_equals_the_closed_form_ray_sphere_distance():
    scene = sphere_scene(0.05, center=(0.01, -0.02, 0.0))
    cam = look_at(intrinsics(160, 120, fx=150.0, dist=DIST), (0.05, -0.25, 0.12), (0.0, 0.0, 0.0))
    r = render(scene, cam)
    v, u = np.mgrid[0:120, 0:160]
    pix = np.column_stack([u.ravel(), v.ravel()]).astype(float)
    o, d = cam.rays(pix)  # core's own undistortion and ray construction
    oc = o - np.array([0.01, -0.02, 0.0])
    b = np.einsum("ij,ij->i", d, oc)
    disc = b * b - (np.einsum("ij,ij->i", oc, oc) - 0.05**2)
    hit = disc >= 0
    t = -b[hit] - np.sqrt(disc[hit])
    z = cam.world_to_camera(o[hit] + t[:, None] * d[hit])[:, 2]
    assert hit.sum() > 2000
    assert np.array_equal(r.mask.ravel(), hit)
    assert np.abs(r.depth.ravel()[hit] - z).max() < 1e-6
    assert np.all(r.depth.ravel()[~hit] == 0)


def test_ground_truth_points_project_to_their_pixels_through_the_distortion(rendering, camera):
    m = rendering.mask
    v, u = np.nonzero(m)
    uv = camera.project(rendering.points[m])
    assert m.mean() > 0.8
    assert np.abs(uv - np.column_stack([u, v])).max() < 1e-6
    z = camera.world_to_camera(rendering.points[m])[:, 2]
    assert np.allclose(rendering.depth[m], z)


def test_ground_truth_points_normals_and_labels_match_the_scene(scene, rendering):
    m = rendering.mask
    pts, lab = rendering.points[m], rendering.labels[m]
    assert set(np.unique(lab)) == {0, 1, 2, 3}
    for i, part in enumerate(scene.parts):
        assert part.surface_distance(pts[lab == i]).max() < 1e-9, scene.part_names[i]
    assert np.allclose(rendering.normals[m], scene.normals(pts, labels=lab))
    assert np.array_equal(rendering.albedo[m], scene.albedo(pts, labels=lab))
    assert np.all(np.isnan(rendering.points[~m]))


def test_image_follows_the_radiometric_model(scene, camera):
    light = Lighting(ambient=0.3, diffuse=0.7)
    a = render(scene, camera, lighting=light)
    b = render(
        scene, camera, lighting=light, exposure=0.6, gamma=1.2, white_balance=(1.1, 1.0, 0.9)
    )
    m = a.mask & (a.image.max(axis=2) < 250)
    la = linearize(a.image[m])
    lb = linearize(b.image[m], exposure=0.6, gamma=1.2, white_balance=(1.1, 1.0, 0.9))
    bright = la > 0.2
    assert np.abs(la[bright] - lb[bright]).max() < 0.02
    # Radiance = albedo x (ambient + diffuse cos): recompute at the pixel centres.
    n = a.normals[m]
    shade = 0.3 + 0.7 * np.maximum(n @ np.asarray(light.direction), 0.0)
    expected = scene.albedo_linear(a.points[m], labels=a.labels[m]) * shade[:, None]
    assert np.abs(la - expected).max() <= 0.5 / 255 + 1e-9


def test_rendering_is_deterministic_and_noise_follows_the_seed(scene, camera, rendering):
    again = render(scene, camera, noise=1.0, seed=4)
    other = render(scene, camera, noise=1.0, seed=5)
    clean = render(scene, camera)
    assert np.array_equal(rendering.image, again.image)
    assert not np.array_equal(rendering.image, other.image)
    assert np.array_equal(rendering.depth, other.depth)
    diff = rendering.image.astype(float) - clean.image.astype(float)
    inner = (clean.image > 5).all(axis=2) & (clean.image < 250).all(axis=2)
    assert diff[inner].std() == pytest.approx(1.0 + 1 / 12, abs=0.15)


def test_supersampling_smooths_the_image_but_keeps_the_geometry(scene, camera):
    small = camera.scaled(0.5)
    one = render(scene, small)
    three = render(scene, small, supersample=3)
    assert np.array_equal(one.depth, three.depth)
    d = np.abs(one.image.astype(float) - three.image.astype(float))
    assert 0 < d.mean() < 20


def test_shadows_darken_exactly_the_points_the_light_cannot_reach(scene, camera):
    small = camera.scaled(0.5)
    light = Lighting(shadows=True)
    lit = render(scene, small, lighting=Lighting(shadows=False))
    shadowed = render(scene, small, lighting=light)
    assert np.all(shadowed.image <= lit.image)
    darker = shadowed.image.astype(int).sum(axis=2) < lit.image.astype(int).sum(axis=2)
    assert darker.sum() > 50
    pts, nrm = lit.points[lit.mask], lit.normals[lit.mask]
    facing = nrm @ np.asarray(light.direction) > 0.05
    blocked = cast_rays(scene, pts + 1e-6 * nrm, np.broadcast_to(light.direction, pts.shape)).hit
    assert np.all(blocked[darker[lit.mask]])
    assert not np.any(darker[lit.mask][facing & ~blocked])


def test_visibility_and_ray_casting(scene, camera):
    sphere = scene.parts[scene.find("sphere")]
    c = np.asarray(sphere.center)
    toward = camera.center - c
    toward /= np.linalg.norm(toward)
    front, back = c + sphere.radius * toward, c - sphere.radius * toward
    seen, _ = visible_in_camera(scene, camera, np.stack([front, back]))
    assert seen.tolist() == [True, False]
    hits = cast_rays(scene, [camera.center, camera.center], [c - camera.center, [0.0, 0.0, 0.0]])
    assert hits.part.tolist() == [scene.find("sphere"), -1]
    assert np.allclose(hits.points[0], front, atol=1e-12)
    assert np.isinf(hits.t[1]) and np.isnan(hits.points[1]).all()


def test_to_pointcloud_keeps_colours_and_pixels(rendering):
    pc = rendering.to_pointcloud()
    assert len(pc) == int(rendering.mask.sum())
    idx = pc.attributes["pixel_index"]
    assert np.array_equal(pc.colors, rendering.image.reshape(-1, 3)[idx])
    assert np.array_equal(pc.points, rendering.points.reshape(-1, 3)[idx])


def test_bad_arguments_raise(scene, camera):
    with pytest.raises(ValidationError, match="Camera"):
        render(scene, "camera")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="supersample"):
        render(scene, camera, supersample=0)
    with pytest.raises(ValidationError, match="exposure"):
        render(scene, camera, exposure=-1.0)
    with pytest.raises(ValidationError, match="rng"):
        expose(np.zeros((2, 3)), noise=1.0)
    with pytest.raises(ValidationError, match="direction"):
        Lighting(direction=(0.0, 0.0, 0.0))
    with pytest.raises(ValidationError, match="origins"):
        cast_rays(scene, np.zeros((2, 2)), np.zeros((2, 3)))
