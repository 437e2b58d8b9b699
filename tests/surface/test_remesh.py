"""Isotropic remeshing (pymeshlab): quality rises, geometry and colours stay, bad input refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import Delaunay, cKDTree

from meshwright.core.errors import DegenerateGeometryError, ResourceError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.resources import set_memory_budget
from meshwright.io import load
from meshwright.surface.quality import mesh_quality
from meshwright.surface.remesh import (
    check_remesh_size,
    estimate_face_count,
    isotropic_remesh,
    mean_edge_length,
)


def _random_patch(seed: int = 0, n: int = 400) -> Mesh:
    """A wavy height field over a Delaunay triangulation of random points: many slivers."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 1, (n, 2))
    z = 0.1 * np.sin(3 * xy[:, 0]) * np.cos(2 * xy[:, 1])
    faces = Delaunay(xy).simplices.astype(np.int64)
    colours = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    return Mesh(
        np.c_[xy, z],
        faces,
        vertex_colors=colours,
        vertex_attributes={"label": np.arange(n, dtype=np.int64)},
        face_attributes={"patch": (np.arange(len(faces)) % 3).astype(np.int64)},
        unit="m",
    )


def _sphere() -> Mesh:
    ico = trimesh.creation.icosphere(subdivisions=3)
    v = np.asarray(ico.vertices, float)
    return Mesh(v, np.asarray(ico.faces), vertex_normals=v.copy(), unit="m")


def test_remeshing_raises_reliability_and_keeps_the_surface() -> None:
    patch = _random_patch()
    before = np.array(patch.vertices)
    result = isotropic_remesh(patch, iterations=10)
    q_before, q_after = mesh_quality(patch), mesh_quality(result.mesh)
    assert result.reliability_before == pytest.approx(q_before.reliability)
    assert result.reliability_after == pytest.approx(q_after.reliability)
    assert result.reliability_before < 0.5 and result.reliability_after >= 0.9
    assert result.min_angle_deg_after > result.min_angle_deg_before
    assert q_after.is_manifold and q_after.n_boundary_loops == 1 and q_after.n_holes == 0
    # new vertices lie on the input surface; the input stays almost covered
    assert result.deviation.to_reference.rms < 1e-4
    assert result.deviation.from_reference.p95 < 2e-3
    assert result.target_edge == pytest.approx(mean_edge_length(patch))
    assert result.n_faces_before == patch.n_faces and result.n_faces_after == q_after.n_faces
    assert np.array_equal(patch.vertices, before)  # input untouched
    assert result.mesh.unit == "m"


def test_colours_and_attributes_follow_the_nearest_input() -> None:
    patch = _random_patch(seed=1)
    new = isotropic_remesh(patch, iterations=4).mesh
    _, nearest = cKDTree(patch.vertices).query(new.vertices)
    assert new.vertex_colors is not None
    assert np.array_equal(new.vertex_colors, patch.vertex_colors[nearest])
    assert np.array_equal(new.vertex_attributes["label"], nearest)
    patch_ids = new.face_attributes["patch"]
    assert patch_ids.shape == (new.n_faces,) and set(np.unique(patch_ids)) <= {0, 1, 2}


def test_sphere_hits_the_target_edge_and_normals_are_recomputed() -> None:
    sphere = _sphere()
    result = isotropic_remesh(sphere, target_edge=0.15, iterations=8)
    new = result.mesh
    radius = np.linalg.norm(new.vertices, axis=1)
    assert np.abs(radius - 1).max() < 0.01
    assert mean_edge_length(new) == pytest.approx(0.15, rel=0.2)
    q = mesh_quality(new)
    assert q.is_closed and q.euler_characteristic == 2 and q.reliability > 0.95
    assert new.vertex_normals is not None
    cos = np.einsum("ij,ij->i", new.vertex_normals, new.vertices / radius[:, None])
    assert cos.min() > 0.98  # recomputed from the new faces, still outward
    metrics = result.to_metrics()
    assert metrics["deviation_to_reference_rms"] == result.deviation.to_reference.rms
    assert metrics["deviation_from_reference_max"] == result.deviation.from_reference.max
    assert metrics["deviation_hausdorff"] == result.deviation.hausdorff
    assert "deviation_rms" not in metrics and "deviation_max" not in metrics


def test_feature_edges_of_a_cube_stay_sharp() -> None:
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    cube = Mesh(np.asarray(box.vertices, float), np.asarray(box.faces), unit="m")
    result = isotropic_remesh(cube, target_edge=0.25, iterations=8, feature_angle_deg=30)
    v = result.mesh.vertices
    assert np.abs(np.abs(v).max(axis=1) - 1).max() < 1e-6  # every vertex on a face of the cube
    corners = np.asarray(box.vertices)
    assert cKDTree(v).query(corners)[0].max() < 1e-6  # the eight corners survive
    assert result.n_faces_after > 20 * cube.n_faces
    assert result.deviation.hausdorff < 1e-5


def test_texture_is_reported_as_dropped() -> None:
    sphere = _sphere()
    uvs = np.zeros((sphere.n_faces, 3, 2))
    textured = sphere.replace(uvs=uvs, texture=np.zeros((4, 4, 3), np.uint8))
    result = isotropic_remesh(textured, iterations=2)
    assert result.dropped == ("uvs", "texture") and result.mesh.uvs is None


def test_bad_input_is_refused() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]], float)
    fin = Mesh(v, np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]))
    with pytest.raises(DegenerateGeometryError, match="edge-manifold"):
        isotropic_remesh(fin)
    with pytest.raises(ValidationError, match="faces"):
        isotropic_remesh(Mesh(v, np.zeros((0, 3), np.int64)))
    sphere = _sphere()
    with pytest.raises(ValidationError, match="iterations"):
        isotropic_remesh(sphere, iterations=0)
    with pytest.raises(ValidationError, match="target_edge"):
        isotropic_remesh(sphere, target_edge=-1.0)
    with pytest.raises(ValidationError, match="feature_angle_deg"):
        isotropic_remesh(sphere, feature_angle_deg=200)
    with pytest.raises(ValidationError, match="must be a Mesh"):
        isotropic_remesh(v)  # type: ignore[arg-type]


def test_a_tiny_target_edge_is_refused_before_any_work() -> None:
    sphere = _sphere()  # unit sphere, area ~4 pi
    area = float(sphere.face_areas().sum())
    faces = estimate_face_count(sphere, 0.01)
    assert faces == np.ceil(1.2 * area / (np.sqrt(3) / 4 * 1e-4))
    with pytest.raises(ResourceError) as err:
        isotropic_remesh(sphere, target_edge=1e-4)
    text = str(err.value)
    # 1.2 * 12.5 / (0.433 * 1e-8) = 3.5e9 faces: over the memory budget or the face limit
    assert "`target_edge` 0.0001 m" in text and "use `target_edge` of at least" in text
    smallest = float(text.split("of at least ")[1].split(" m")[0])
    assert estimate_face_count(sphere, smallest * 1.001) <= 5_000_000
    with pytest.raises(ResourceError, match="more than the limit of 1,000"):
        isotropic_remesh(sphere, target_edge=0.05, max_faces=1000)
    with pytest.raises(ResourceError, match="would need about"):
        set_memory_budget("1M")
        try:
            check_remesh_size(sphere, 0.05, max_faces=None)
        finally:
            set_memory_budget(None)
    assert check_remesh_size(sphere, 0.2) == estimate_face_count(sphere, 0.2)


@pytest.mark.slow
def test_bun_zipper_reaches_reliability_095(data_dir: Path) -> None:
    """Seed 003 reached 0.538; after isotropic remeshing the bunny passes 0.95."""
    bunny = load(data_dir / "scans/stanford_bunny/reconstruction/bun_zipper.ply")
    result = isotropic_remesh(bunny, iterations=3)
    assert result.reliability_before == pytest.approx(0.9323, abs=1e-4)
    assert result.reliability_after >= 0.95
    q = mesh_quality(result.mesh)
    assert q.is_manifold and q.n_holes == 5  # the base holes are not closed by remeshing
    # metres: new vertices are reprojected onto the original (to_reference RMS ~3.5e-9 m);
    # the original's vertices stay within ~23 micrometres RMS of the new surface
    assert result.deviation.to_reference.rms < 1e-6
    assert result.deviation.from_reference.rms < 5e-5
    assert result.deviation.hausdorff < 1e-3
