"""The Kinect thesis' objects as synthetic scenes: sizes, viewpoints, the bucket's cone."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.synth.frustum import Frustum
from meshwright.synth.raycast import cast_rays
from meshwright.synth.scene import Scene
from meshwright.synth.seed_objects import (
    NAMES,
    THESIS_TABLE,
    seed_cameras,
    seed_object_parts,
    seed_scene,
)


@pytest.mark.parametrize("name", ["chair", "sofa"])
def test_object_sizes_are_the_thesis(name: str) -> None:
    scene = seed_scene(name)
    b = np.stack([scene.parts[i].bounds() for i in seed_object_parts(name)])
    size = b[:, 1].max(axis=0) - b[:, 0].min(axis=0)
    np.testing.assert_allclose(size, THESIS_TABLE[name].size, atol=1e-9)


def test_bucket_size() -> None:
    bucket = seed_scene("bucket").parts[1]
    assert isinstance(bucket, Frustum)
    L, W, H = THESIS_TABLE["bucket"].size
    assert (2 * bucket.top_radius, 2 * bucket.bottom_radius, bucket.height) == (L, W, H)


@pytest.mark.parametrize("name", NAMES)
def test_one_camera_per_thesis_scan(name: str) -> None:
    cams = seed_cameras(name)
    assert len(cams) == THESIS_TABLE[name].scans
    assert all((c.width, c.height) == (640, 480) for c in cams)
    # the optical axis of every scan meets the scene within the Kinect's range (0.8-3.5 m),
    # on the object for the objects
    scene = seed_scene(name)
    hits = cast_rays(scene, np.array([c.center for c in cams]), np.array([c.R[2] for c in cams]))
    assert np.all((hits.t > 0.8) & (hits.t < 3.5)), hits.t
    if THESIS_TABLE[name].kind == "object":
        assert set(hits.part.tolist()) <= set(seed_object_parts(name))


def test_unknown_name() -> None:
    with pytest.raises(ValidationError, match="unknown seed scene 'table'; choose one of chair"):
        seed_scene("table")


def test_frustum_rays_hit_its_surface() -> None:
    f = Frustum(center=(0.1, -0.2), base=0.0, bottom_radius=0.15, top_radius=0.2, height=0.3)
    rng = np.random.default_rng(0)
    target = f.sample(2000, rng)
    origin = target + rng.normal(size=(2000, 3)) * 0.5 + [0, 0, 1.0]
    d = (target - origin) / np.linalg.norm(target - origin, axis=1, keepdims=True)
    t, normals = f.intersect(origin, d)
    hit = np.isfinite(t)
    assert hit.mean() > 0.99  # every ray aimed at a surface point hits the surface
    p = origin[hit] + t[hit, None] * d[hit]
    assert np.abs(f.surface_distance(p)).max() < 1e-9
    # the first hit is never beyond the aimed-at point
    assert np.all(t[hit] <= np.linalg.norm(target - origin, axis=1)[hit] + 1e-9)
    np.testing.assert_allclose(np.linalg.norm(normals[hit], axis=1), 1.0)


def test_frustum_sampling_area_and_mesh() -> None:
    f = Frustum(bottom_radius=0.15, top_radius=0.2, height=0.3)
    pts = f.sample(5000, np.random.default_rng(1))
    assert np.abs(f.surface_distance(pts)).max() < 1e-12
    verts, faces = f.mesh(0.01)
    assert np.abs(f.surface_distance(verts)).max() < 1e-12
    tri = verts[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    assert area.sum() == pytest.approx(f.area(), rel=2e-3)
    # the solid: inside negative, outside positive
    assert f.solid_sdf(np.array([[0.0, 0.0, 0.1]]))[0] < 0
    assert f.solid_sdf(np.array([[0.3, 0.0, 0.1]]))[0] > 0


def test_bucket_hides_the_floor_under_it() -> None:
    scene = seed_scene("bucket")
    cloud = scene.sample_surface(20000)
    floor = cloud.points[cloud.attributes["part"] == 0]
    assert np.hypot(floor[:, 0], floor[:, 1]).min() >= THESIS_TABLE["bucket"].size[1] / 2 - 1e-9
    hits = cast_rays(scene, np.array([[0.0, 0.0, 1.0]]), np.array([[0.0, 0.0, -1.0]]))
    assert hits.part[0] == 1 and hits.t[0] == pytest.approx(0.99)  # the raised bottom


def test_scene_accepts_a_frustum() -> None:
    mesh = Scene((Frustum(),)).mesh(0.01)
    assert mesh.n_faces > 0 and set(np.unique(mesh.face_attributes["part"])) == {0}
