"""Organised-grid meshing: planted grids with known triangle counts, holes, long edges, bunny."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.io.range_grid import read_range_grid
from meshwright.surface.grid_mesh import cloud_to_grid, organised_grid_mesh


def _plane_grid(h: int, w: int, step: float = 1.0) -> np.ndarray:
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    return np.dstack([u * step, -v * step, 0.1 * u * v * step])


def test_full_grid_gives_two_triangles_per_block_facing_the_viewer() -> None:
    grid = _plane_grid(5, 7)
    mesh = organised_grid_mesh(grid, unit="mm")
    assert mesh.n_vertices == 35
    assert mesh.n_faces == 2 * 4 * 6
    assert mesh.unit == "mm"
    np.testing.assert_array_equal(mesh.vertex_attributes["grid_index"], np.arange(35))
    np.testing.assert_array_equal(mesh.vertices, grid.reshape(-1, 3))
    assert (mesh.face_normals()[:, 2] > 0).all()  # row 0 on top, viewer at +z
    assert np.isclose(mesh.face_areas(), 0.5, atol=0.5).all()
    # each edge shared by at most two faces and every interior edge by exactly two
    edges = np.sort(mesh.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert counts.max() == 2
    assert (counts == 1).sum() == 2 * (4 + 6)  # the boundary


def test_shorter_diagonal_is_chosen() -> None:
    grid = np.zeros((2, 2, 3))
    grid[0, 0], grid[0, 1] = (0, 0, 0), (1, 0, 0)
    grid[1, 0], grid[1, 1] = (0, -1, 0), (3, -1, 0)  # a-d long, b-c short
    mesh = organised_grid_mesh(grid)
    assert mesh.n_faces == 2
    edges = {
        tuple(sorted(e)) for f in mesh.faces for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))
    }
    assert (1, 2) in edges and (0, 3) not in edges


def test_holes_three_valid_cells_give_one_triangle() -> None:
    grid = _plane_grid(4, 4)
    grid[1, 1] = np.nan  # touches 4 blocks -> each has 3 valid cells
    colors = np.arange(48, dtype=np.uint8).reshape(4, 4, 3)
    mesh = organised_grid_mesh(grid, colors=colors)
    assert mesh.n_faces == 2 * 9 - 4
    assert mesh.n_vertices == 15
    gi = mesh.vertex_attributes["grid_index"]
    assert 5 not in gi
    np.testing.assert_array_equal(mesh.vertex_colors, colors.reshape(-1, 3)[gi])
    np.testing.assert_array_equal(mesh.vertices, grid.reshape(-1, 3)[gi])
    assert (mesh.face_normals()[:, 2] > 0).all()
    assert mesh.meta["n_valid_cells"] == 15


def test_max_edge_drops_jumps() -> None:
    grid = _plane_grid(6, 6, step=0.01)
    grid[:, 3:, 2] += 0.5  # a 0.5 m step between columns 2 and 3
    mesh = organised_grid_mesh(grid, max_edge=0.05)
    assert mesh.meta["removed_long_edge"] == 2 * 5
    assert mesh.n_faces == 2 * 25 - 10
    p = mesh.triangles()
    longest = np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2).max()
    assert longest <= 0.05


def test_input_not_mutated_and_errors() -> None:
    grid = _plane_grid(3, 3)
    before = grid.copy()
    organised_grid_mesh(grid, max_edge=10.0)
    np.testing.assert_array_equal(grid, before)
    with pytest.raises(ValidationError, match=r"\(h, w, 3\)"):
        organised_grid_mesh(np.zeros((4, 3)))
    with pytest.raises(ValidationError, match="max_edge"):
        organised_grid_mesh(grid, max_edge=0.0)
    with pytest.raises(ValidationError, match="colors"):
        organised_grid_mesh(grid, colors=np.zeros((3, 3), np.uint8))
    bad = grid.copy()
    bad[0, 0, 0] = np.inf
    with pytest.raises(ValidationError, match="infinite"):
        organised_grid_mesh(bad)
    with pytest.raises(TooFewPointsError, match="three valid"):
        organised_grid_mesh(np.full((5, 5, 3), np.nan))
    with pytest.raises(TooFewPointsError, match="max_edge"):
        organised_grid_mesh(grid, max_edge=0.5)
    with pytest.raises(TooFewPointsError, match="2 x 2"):
        organised_grid_mesh(np.zeros((1, 5, 3)))


def test_organised_cloud_round_trip() -> None:
    grid = _plane_grid(3, 4)
    keep = np.array([0, 1, 2, 3, 4, 6, 7, 8, 9, 10, 11])
    cloud = PointCloud(
        grid.reshape(-1, 3)[keep],
        colors=np.full((11, 3), 7, np.uint8),
        attributes={"pixel_index": keep},
        meta={"grid_shape": (3, 4)},
    )
    back, colors = cloud_to_grid(cloud)
    assert np.isnan(back[1, 1]).all()
    np.testing.assert_array_equal(back.reshape(-1, 3)[keep], cloud.points)
    assert colors is not None and colors[0, 0, 0] == 7
    with pytest.raises(ValidationError, match="not organised"):
        cloud_to_grid(PointCloud(np.zeros((3, 3))))


def test_bunny_range_grid_mesh(data_dir: Path) -> None:
    grid = read_range_grid(data_dir / "scans" / "stanford_bunny" / "bun000.ply")
    mesh = organised_grid_mesh(grid, max_edge=0.002, unit="m")
    # nearly every one of the 40,256 samples is used; about two triangles per sample
    assert 39_000 < mesh.n_vertices <= 40_256
    assert 1.8 < mesh.n_faces / mesh.n_vertices < 2.0
    # the front of the bunny faces the scanner (+z in the scan frame)
    assert (mesh.face_normals()[:, 2] > 0).mean() > 0.9
    edges = np.linalg.norm(mesh.triangles() - np.roll(mesh.triangles(), 1, axis=1), axis=2)
    assert edges.max() <= 0.002
