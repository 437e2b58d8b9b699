"""Marching cubes and implicit sampling: sphere radius within a voxel, closed and outward meshes,
grid-to-world mapping, both inside conventions, and errors."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.surface.ball_pivoting import boundary_edge_count
from meshwright.surface.implicit import (
    ImplicitGrid,
    marching_cubes,
    mesh_implicit,
    sample_implicit,
)

CENTRE = np.array([0.3, -0.2, 0.1])


def _sphere_sdf(radius: float):  # type: ignore[no-untyped-def]
    def f(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        return np.sqrt((x - CENTRE[0]) ** 2 + (y - CENTRE[1]) ** 2 + (z - CENTRE[2]) ** 2) - radius

    return f


def _signed_volume(tri: np.ndarray) -> float:
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


@pytest.mark.parametrize("spacing", [0.05, (0.04, 0.05, 0.07)])
def test_sphere_radius_within_a_voxel(spacing: object) -> None:
    radius = 0.5
    bounds = np.stack([CENTRE - 0.7, CENTRE + 0.7])
    mesh = mesh_implicit(_sphere_sdf(radius), bounds=bounds, spacing=spacing, unit="m")
    step = float(np.max(spacing))
    r = np.linalg.norm(mesh.vertices - CENTRE, axis=1)
    assert np.abs(r - radius).max() < step  # within a voxel...
    assert abs(r.mean() - radius) < 0.1 * step  # ...and unbiased
    assert boundary_edge_count(mesh.faces) == 0
    tri = mesh.triangles() - CENTRE
    assert _signed_volume(tri) == pytest.approx(4 / 3 * np.pi * radius**3, rel=0.02)
    assert mesh.vertex_normals is not None
    radial = (mesh.vertices - CENTRE) / r[:, None]
    assert np.einsum("ij,ij->i", mesh.vertex_normals, radial).min() > 0.95
    assert mesh.unit == "m"


def test_density_field_with_inside_above() -> None:
    grid = sample_implicit(
        lambda x, y, z: np.exp(
            -((x - CENTRE[0]) ** 2 + (y - CENTRE[1]) ** 2 + (z - CENTRE[2]) ** 2)
        ),
        bounds=[CENTRE - 1.0, CENTRE + 1.0],
        spacing=0.05,
    )
    level = float(np.exp(-0.25))  # the sphere of radius 0.5
    mesh = marching_cubes(grid, level=level, inside="above")
    r = np.linalg.norm(mesh.vertices - CENTRE, axis=1)
    assert np.abs(r - 0.5).max() < 0.05
    assert _signed_volume(mesh.triangles() - CENTRE) > 0
    centres = mesh.triangles().mean(axis=1) - CENTRE
    assert np.mean(np.einsum("ij,ij->i", mesh.face_normals(), centres) > 0) == 1.0


def test_raw_array_with_origin_and_spacing_maps_to_world() -> None:
    # a plane x = 1.25 in a field sampled with origin (1, 2, 3) and spacing (0.1, 0.2, 0.3)
    origin = np.array([1.0, 2.0, 3.0])
    step = np.array([0.1, 0.2, 0.3])
    i = np.meshgrid(np.arange(6), np.arange(4), np.arange(5), indexing="ij")[0]
    field = origin[0] + i * step[0] - 1.25
    mesh = marching_cubes(field.astype(np.float64), origin=origin, spacing=step)
    np.testing.assert_allclose(mesh.vertices[:, 0], 1.25, atol=1e-9)
    assert mesh.vertices[:, 1].min() == pytest.approx(2.0)
    assert mesh.vertices[:, 1].max() == pytest.approx(2.0 + 3 * 0.2)
    assert mesh.vertices[:, 2].max() == pytest.approx(3.0 + 4 * 0.3)
    # outward = towards larger values (x > 1.25 is outside for inside="below")
    assert np.all(mesh.face_normals()[:, 0] > 0.99)


def test_sample_implicit_grid_layout() -> None:
    grid = sample_implicit(
        lambda x, y, z: x + 10 * y + 100 * z, bounds=[[0, 0, 0], [1.0, 0.5, 0.2]], spacing=0.1
    )
    assert grid.values.shape == (11, 6, 3)
    assert grid.values[3, 2, 1] == pytest.approx(0.3 + 2.0 + 10.0)
    np.testing.assert_array_equal(grid.origin, [0, 0, 0])
    np.testing.assert_array_equal(grid.spacing, [0.1, 0.1, 0.1])


def test_level_outside_the_range() -> None:
    field = np.random.default_rng(0).uniform(size=(4, 4, 4))
    with pytest.raises(ValidationError, match=r"`level` 2 is outside the field's range"):
        marching_cubes(field, level=2.0)


def test_bad_fields_and_options() -> None:
    with pytest.raises(ValidationError, match="at least 2 samples along each axis"):
        marching_cubes(np.zeros((1, 4, 4)))
    with pytest.raises(ValidationError, match="must have shape"):
        marching_cubes(np.zeros((4, 4)))
    nan = np.zeros((3, 3, 3))
    nan[1, 1, 1] = np.nan
    with pytest.raises(ValidationError, match="non-finite"):
        marching_cubes(nan)
    field = np.linspace(-1, 1, 27).reshape(3, 3, 3)
    with pytest.raises(ValidationError, match="`spacing`"):
        marching_cubes(field, spacing=0.0)
    with pytest.raises(ValidationError, match="`inside`"):
        marching_cubes(field, inside="left")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="`origin`"):
        marching_cubes(field, origin=(0.0, 1.0))


def test_bad_sampling_input() -> None:
    with pytest.raises(ValidationError, match="max corner must exceed"):
        sample_implicit(lambda x, y, z: x, bounds=[[0, 0, 0], [1, 0, 1]], spacing=0.1)
    with pytest.raises(ValidationError, match="too large"):
        sample_implicit(lambda x, y, z: x, bounds=[[0, 0, 0], [1, 1, 1]], spacing=1e-4)
    with pytest.raises(ValidationError, match="shaped like its inputs"):
        sample_implicit(lambda x, y, z: np.zeros(3), bounds=[[0, 0, 0], [1, 1, 1]], spacing=0.5)
    with pytest.raises(ValidationError, match="non-finite"):
        sample_implicit(
            lambda x, y, z: np.where(x > 0, x, np.nan), bounds=[[-1, 0, 0], [1, 1, 1]], spacing=0.5
        )


def test_grid_checks_its_fields() -> None:
    with pytest.raises(ValidationError, match="`origin`"):
        ImplicitGrid(np.zeros((2, 2, 2)), np.zeros(2), np.ones(3))
