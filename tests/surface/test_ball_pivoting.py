"""Ball pivoting: a sampled sphere comes out (nearly) closed, interpolating the points; fields
follow the vertices; radii defaults and errors."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.ball_pivoting import ball_pivoting_mesh, boundary_edge_count
from meshwright.surface.poisson import mean_spacing


def _sphere(n: int, seed: int = 0, radius: float = 1.0) -> np.ndarray:
    p = np.random.default_rng(seed).normal(size=(n, 3))
    return radius * p / np.linalg.norm(p, axis=1, keepdims=True)


def test_sampled_sphere_is_nearly_closed_and_interpolates_the_points() -> None:
    p = _sphere(3000, radius=0.05)
    cloud = PointCloud(p, normals=p / 0.05, unit="m")
    mesh = ball_pivoting_mesh(cloud)
    stats = mesh.meta["ball_pivoting"]
    np.testing.assert_array_equal(mesh.vertices, p)  # vertices are the input points
    assert stats["radii"] == pytest.approx([f * mean_spacing(p) for f in (1.0, 2.0, 4.0)])
    # closed surface of genus 0 over n points: 2n - 4 faces, no boundary
    assert stats["n_boundary_edges"] <= 0.01 * mesh.n_faces
    assert mesh.n_faces >= 0.99 * (2 * len(p) - 4)
    assert stats["n_unused_points"] == 0
    # the faces are wound consistently with the outward normals
    centres = mesh.triangles().mean(axis=1)
    outward = np.einsum("ij,ij->i", mesh.face_normals(), centres) > 0
    assert outward.mean() > 0.99
    assert mesh.area() == pytest.approx(4 * np.pi * 0.05**2, rel=0.02)
    assert mesh.unit == "m"


def test_one_small_radius_leaves_holes_that_are_counted() -> None:
    p = _sphere(2000, seed=1)
    spacing = mean_spacing(p)
    mesh = ball_pivoting_mesh(PointCloud(p, normals=p), radii=[0.9 * spacing])
    stats = mesh.meta["ball_pivoting"]
    assert stats["radii"] == [pytest.approx(0.9 * spacing)]
    assert stats["n_boundary_edges"] == boundary_edge_count(mesh.faces) > 50
    assert stats["n_unused_points"] > 0


def test_colours_attributes_and_estimated_normals_follow() -> None:
    p = _sphere(2000, seed=2)
    colors = (np.abs(p) * 255).astype(np.uint8)
    ids = np.arange(len(p), dtype=np.int64)
    cloud = PointCloud(p, colors, attributes={"track_id": ids})
    mesh = ball_pivoting_mesh(cloud, viewpoint=None)
    np.testing.assert_array_equal(mesh.vertex_colors, colors)
    np.testing.assert_array_equal(mesh.vertex_attributes["track_id"], ids)
    assert mesh.meta["ball_pivoting"]["normals"] == "estimated+propagated"
    assert mesh.vertex_normals is not None
    assert np.mean(np.einsum("ij,ij->i", mesh.vertex_normals, p) > 0) > 0.99
    assert mesh.meta["ball_pivoting"]["n_boundary_edges"] <= 0.02 * mesh.n_faces


def test_boundary_edge_count_of_simple_meshes() -> None:
    assert boundary_edge_count(np.array([[0, 1, 2]])) == 3
    assert boundary_edge_count(np.array([[0, 1, 2], [0, 2, 3]])) == 4
    tetra = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    assert boundary_edge_count(tetra) == 0
    assert boundary_edge_count(np.zeros((0, 3), dtype=np.int64)) == 0


def test_radii_far_too_small_give_a_clear_error() -> None:
    p = _sphere(500)
    with pytest.raises(DegenerateGeometryError, match=r"formed no triangle.*mean point spacing"):
        ball_pivoting_mesh(PointCloud(p, normals=p), radii=[1e-6])


@pytest.mark.parametrize("radii", [[], [0.1, -1.0], [np.nan], "big"])
def test_bad_radii(radii: object) -> None:
    p = _sphere(100)
    with pytest.raises(ValidationError, match="`radii`"):
        ball_pivoting_mesh(PointCloud(p, normals=p), radii=radii)


def test_too_few_and_degenerate_points() -> None:
    with pytest.raises(TooFewPointsError, match="ball pivoting needs at least 10 points"):
        ball_pivoting_mesh(PointCloud(_sphere(4)))
    t = np.linspace(0, 1, 40)
    with pytest.raises(DegenerateGeometryError, match="one line"):
        ball_pivoting_mesh(PointCloud(np.c_[t, t, t]))
    with pytest.raises(ValidationError, match="non-finite"):
        ball_pivoting_mesh(PointCloud(np.full((20, 3), np.nan)))


def test_invariant_under_a_rigid_motion() -> None:
    from scipy.spatial.transform import Rotation

    from meshwright.core.transform import RigidTransform

    p = _sphere(2000, seed=5)
    cloud = PointCloud(p, normals=p)
    motion = RigidTransform(
        Rotation.from_rotvec([0.3, -0.5, 0.9]).as_matrix(), np.array([10.0, -3.0, 2.0])
    )
    moved = ball_pivoting_mesh(cloud.transformed(motion))
    here = ball_pivoting_mesh(cloud)
    assert {tuple(f) for f in np.sort(here.faces, axis=1).tolist()} == {
        tuple(f) for f in np.sort(moved.faces, axis=1).tolist()
    }
    np.testing.assert_allclose(moved.vertices, motion.apply(p), atol=1e-12)
