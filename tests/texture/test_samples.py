"""Vertex samples: positions, area-weighted normals, the area each vertex stands for."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.synth.scene import sphere_scene
from meshwright.texture.samples import SurfaceSamples, vertex_samples


def _cube() -> Mesh:
    v = np.array(
        [[x, y, z] for x in (0.0, 2.0) for y in (0.0, 2.0) for z in (0.0, 2.0)], dtype=np.float64
    )
    faces = []
    for axis in range(3):
        for side in (0.0, 2.0):
            quad = [i for i in range(8) if v[i, axis] == side]
            a, b, c, d = quad  # corners of a square, in binary order: a-b-d-c around it
            faces += [[a, b, d], [a, d, c]]
    f = np.array(faces, dtype=np.int64)
    # orient every face outwards
    centre = v.mean(axis=0)
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    inward = np.einsum("ij,ij->i", n, tri.mean(axis=1) - centre) < 0
    f[inward] = f[inward][:, [0, 2, 1]]
    return Mesh(v, f)


def test_vertex_samples_of_a_cube() -> None:
    cube = _cube()
    s = vertex_samples(cube)
    assert len(s) == 8
    assert np.array_equal(s.points, cube.vertices)
    assert np.array_equal(s.face, np.full(8, -1))
    assert s.area.sum() == pytest.approx(cube.area()) and cube.area() == pytest.approx(24.0)
    # each corner: the diagonal direction (by symmetry of area weighting, whatever the split)
    diag = (cube.vertices - 1.0) / np.sqrt(3.0)
    assert np.einsum("ij,ij->i", s.normals, diag).min() > 0.9
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1.0)
    with pytest.raises(ValueError):
        s.points[0, 0] = 1.0  # read-only


def test_vertex_samples_use_stored_normals_and_areas_match_the_sphere() -> None:
    mesh = sphere_scene(radius=0.5).mesh(0.02)
    assert mesh.vertex_normals is not None
    s = vertex_samples(mesh)
    radial = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    assert np.abs(s.normals - radial).max() < 1e-9  # the analytic normals the mesh stores
    assert s.area.sum() == pytest.approx(mesh.area(), rel=1e-12)
    assert s.area.sum() == pytest.approx(4 * np.pi * 0.25, rel=5e-3)
    bare = vertex_samples(mesh.replace(vertex_normals=None))
    assert np.einsum("ij,ij->i", bare.normals, radial).min() > 0.99  # area-weighted from faces


def test_unreferenced_vertices_get_zero_area_and_normal() -> None:
    mesh = Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]], float), [[0, 1, 2]])
    s = vertex_samples(mesh)
    assert s.area.tolist() == pytest.approx([1 / 6, 1 / 6, 1 / 6, 0.0])
    assert np.allclose(s.normals[:3], [0, 0, 1]) and np.array_equal(s.normals[3], [0, 0, 0])


def test_surface_samples_validation() -> None:
    with pytest.raises(ValidationError, match="normals"):
        SurfaceSamples(np.zeros((3, 3)), np.zeros((2, 3)), np.zeros(3), np.zeros(3, int))
    with pytest.raises(ValidationError, match="face"):
        SurfaceSamples(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3), np.zeros(3))
    with pytest.raises(ValidationError, match="area"):
        SurfaceSamples(np.zeros((1, 3)), np.zeros((1, 3)), -np.ones(1), np.zeros(1, int))
