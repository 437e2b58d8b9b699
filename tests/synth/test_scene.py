"""Scenes: analytic parts, the ground-truth mesh, surface sampling, albedo, presets, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from meshwright.core.errors import ValidationError
from meshwright.synth import (
    Box,
    FaceRelief,
    Ground,
    Scene,
    Sphere,
    default_scene,
    face_scene,
    plane_scene,
    sphere_scene,
)
from meshwright.synth.face import LANDMARKS


@pytest.fixture(scope="module")
def scene() -> Scene:
    return default_scene()


@pytest.fixture(scope="module")
def mesh(scene: Scene):
    return scene.mesh(resolution=0.004)


def _edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0, return_counts=True)


def test_mesh_vertices_lie_on_the_analytic_surfaces(scene, mesh):
    labels = mesh.vertex_attributes["part"]
    for i, part in enumerate(scene.parts):
        sel = labels == i
        assert sel.sum() > 100, scene.part_names[i]
        assert part.surface_distance(mesh.vertices[sel]).max() < 1e-12


def test_mesh_is_manifold_and_face_meets_ground_without_a_gap(scene, mesh):
    edges, count = _edges(mesh.faces)
    assert count.max() == 2
    boundary = edges[count == 1]
    labels = mesh.vertex_attributes["part"][boundary]
    # Open boundaries: only the ground's outer circle and the box's open bottom.
    ground, face, box = scene.find("ground"), scene.find("face"), scene.find("box")
    assert set(np.unique(labels)) == {ground, box}
    assert not np.any(labels == face)
    ring = mesh.vertices[boundary[labels[:, 0] == ground].ravel()]
    assert np.allclose(np.hypot(ring[:, 0], ring[:, 1]), scene.parts[ground].radius)
    bottom = mesh.vertices[boundary[labels[:, 0] == box].ravel()]
    assert np.allclose(bottom[:, 2], 0.0, atol=1e-15)


def test_mesh_faces_point_outwards_and_normals_are_analytic(scene, mesh):
    assert mesh.face_areas().min() > 0
    vn = mesh.vertex_normals
    assert np.allclose(np.linalg.norm(vn, axis=1), 1.0)
    outward = (mesh.face_normals() * vn[mesh.faces].mean(axis=1)).sum(axis=1)
    assert outward.min() > 0.3  # > 0 everywhere; creases (face rim, box edges) average normals
    sphere = scene.find("sphere")
    sel = mesh.vertex_attributes["part"] == sphere
    radial = (mesh.vertices[sel] - scene.parts[sphere].center) / scene.parts[sphere].radius
    assert np.abs(vn[sel] - radial).max() < 1e-12


def test_mesh_is_cached_and_colours_come_from_the_albedo(scene, mesh):
    assert scene.mesh(resolution=0.004) is mesh
    labels = mesh.vertex_attributes["part"]
    assert np.array_equal(mesh.vertex_colors, scene.albedo(mesh.vertices, labels=labels))
    assert mesh.unit == "m"
    assert mesh.face_attributes["part"].shape == (mesh.n_faces,)


def test_sample_surface_points_are_on_the_visible_surface(scene):
    pc = scene.sample_surface(20000, seed=3)
    assert len(pc) == 20000 and pc.unit == "m"
    part = pc.attributes["part"]
    for i, p in enumerate(scene.parts):
        sel = part == i
        assert p.surface_distance(pc.points[sel]).max() < 1e-12
        assert np.allclose(pc.normals[sel], p.normals_at(pc.points[sel]))
    assert not scene.hidden(pc.points, part).any()
    ground = part == scene.find("ground")
    face, box = scene.parts[scene.find("face")], scene.parts[scene.find("box")]
    assert np.all(face.footprint_radius(pc.points[ground]) > 1.0)
    local = box.to_local(pc.points[ground])
    assert not np.any(np.all(np.abs(local[:, :2]) < box.half[:2], axis=1))
    # The box bottom is hidden by the ground.
    box_pts = box.to_local(pc.points[part == scene.find("box")])
    assert box_pts[:, 2].min() > -box.half[2] + 1e-12


def test_sample_surface_is_uniform_over_the_visible_area(scene):
    n = 40000
    pc = scene.sample_surface(n, seed=0)
    g, f, s, b = scene.parts
    visible = np.array(
        [
            g.area() - math.pi * np.prod(f.semi_axes) - b.size[0] * b.size[1],
            f.area(),
            s.area(),
            b.area() - b.size[0] * b.size[1],
        ]
    )
    expected = n * visible / visible.sum()
    counts = np.bincount(pc.attributes["part"], minlength=4)
    assert np.all(np.abs(counts - expected) < 4.0 * np.sqrt(expected))


def test_sampling_is_deterministic_in_the_seed(scene):
    a = scene.sample_surface(500, seed=11)
    b = scene.sample_surface(500, seed=11)
    c = scene.sample_surface(500, seed=12)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.colors, b.colors)
    assert not np.array_equal(a.points, c.points)


def test_labels_recover_the_part_of_sampled_points(scene):
    pc = scene.sample_surface(5000, seed=5)
    assert np.mean(scene.label(pc.points) == pc.attributes["part"]) > 0.999


def test_albedo_distinguishes_parts_and_depends_on_the_texture_seed(scene):
    pc = scene.sample_surface(8000, seed=1)
    part = pc.attributes["part"]
    # A 5-nearest-neighbour colour classifier tells the parts apart.
    half = len(part) // 2
    tree = cKDTree(pc.colors[:half].astype(float))
    _, nn = tree.query(pc.colors[half:].astype(float), k=5)
    votes = part[:half][nn]
    guess = np.array([np.bincount(v, minlength=4).argmax() for v in votes])
    for i in range(4):
        sel = part[half:] == i
        assert np.mean(guess[sel] == i) > 0.8, scene.part_names[i]
    # Texture detail: neighbouring ground points 2 mm apart differ.
    p = np.array([[0.3, -0.3, 0.0], [0.302, -0.3, 0.0]])
    assert np.any(scene.albedo(p)[0] != scene.albedo(p)[1])
    other = default_scene(texture_seed=1)
    assert not np.array_equal(
        scene.albedo(pc.points, labels=part), other.albedo(pc.points, labels=part)
    )
    assert scene.albedo(pc.points).dtype == np.uint8


def test_face_relief_formula_landmarks_and_gradient():
    face = FaceRelief(center=(0.01, -0.02), semi_axes=(0.1, 0.13), height=0.05, yaw=0.3)
    marks = face.landmarks()
    assert list(marks) == list(LANDMARKS)
    pts = np.stack(list(marks.values()))
    assert face.surface_distance(pts).max() < 1e-15
    assert marks["nose_tip"][2] > marks["eye_left"][2] > 0
    # Analytic gradient against central differences.
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.07, 0.07, size=(200, 2))
    h, gx, gy = face.height_and_gradient(xy[:, 0], xy[:, 1])
    e = 1e-7
    hx = (
        face.height_and_gradient(xy[:, 0] + e, xy[:, 1])[0]
        - face.height_and_gradient(xy[:, 0] - e, xy[:, 1])[0]
    ) / (2 * e)
    hy = (
        face.height_and_gradient(xy[:, 0], xy[:, 1] + e)[0]
        - face.height_and_gradient(xy[:, 0], xy[:, 1] - e)[0]
    ) / (2 * e)
    inside = face.footprint_radius(np.column_stack([xy, h])) < 0.99
    assert np.allclose(gx[inside], hx[inside], atol=1e-6)
    assert np.allclose(gy[inside], hy[inside], atol=1e-6)
    assert np.all(h[~inside | (h > 0)] >= 0)


def test_presets():
    s = sphere_scene()
    assert s.parts[0].radius == pytest.approx(0.01805)
    assert s.part_names == ("sphere",)
    on_ground = sphere_scene(0.02, center=(0.0, 0.0, 0.02), ground=True)
    assert on_ground.parts[1].height == pytest.approx(0.0)
    assert face_scene().part_names == ("ground", "face")
    assert plane_scene().part_names == ("ground",)
    assert default_scene().part_names == ("ground", "face", "sphere", "box")
    two = Scene((Sphere(), Sphere(center=(1, 0, 0))))
    assert two.part_names == ("sphere", "sphere_1")


def test_bad_scenes_and_inputs_raise(scene):
    with pytest.raises(ValidationError, match="at least one"):
        Scene(())
    with pytest.raises(ValidationError, match="at most one Ground"):
        Scene((Ground(), Ground()))
    with pytest.raises(ValidationError, match="inside the ground disc"):
        Scene((Ground(radius=0.1), FaceRelief()))
    with pytest.raises(ValidationError, match="sit on the ground"):
        Scene((Ground(), FaceRelief(base=0.1)))
    with pytest.raises(ValidationError, match="Ground, FaceRelief"):
        Scene(("sphere",))  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="radius"):
        Sphere(radius=-1.0)
    with pytest.raises(ValidationError, match="size"):
        Box(size=(0.1, 0.0, 0.1))
    with pytest.raises(ValidationError, match="center"):
        Sphere(center=(0.0, np.nan, 0.0))
    with pytest.raises(ValidationError, match="`n`"):
        scene.sample_surface(-1)
    with pytest.raises(ValidationError, match="resolution"):
        scene.mesh(resolution=0.0)
    with pytest.raises(ValidationError, match="points"):
        scene.albedo(np.zeros((3, 2)))
    with pytest.raises(ValidationError, match="non-finite"):
        scene.label(np.full((2, 3), np.nan))
    with pytest.raises(ValidationError, match="labels"):
        scene.albedo(np.zeros((2, 3)), labels=np.array([0, 9]))
