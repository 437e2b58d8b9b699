"""Seed 004's nodal grid mesh: criteria A/B/C on hand-made ties, the weld-bead plate."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.nodal import (
    equilateral_faces,
    equilateral_grid,
    nodal_grid_mesh,
    on_grid_line,
    select_nodal_points,
)

NODE = np.zeros((1, 2))
ORIGIN = np.zeros(2)


def pick(points: list[list[float]], **options: float) -> int:
    """Index of the point the single node at the origin (t = 1) selects."""
    chosen = select_nodal_points(
        np.array(points, dtype=np.float64), NODE, spacing=1.0, origin=ORIGIN, **options
    )
    return int(chosen[0])


def test_nearest_point_wins() -> None:
    assert pick([[0.5, 0.5], [0.1, -0.2], [-0.3, 0.0]]) == 1
    assert pick([[1.2, 0.0], [0.0, 1.01]]) == -1  # nothing inside the circle of radius t


def test_criterion_a_higher_y() -> None:
    # five points at equal distance 0.4 in different triangles (seed 004, Fig. 4b)
    angles = np.deg2rad([-100.0, -30.0, 20.0, 75.0, 200.0])
    points = (0.4 * np.column_stack([np.cos(angles), np.sin(angles)])).tolist()
    assert pick(points) == 3
    assert pick([[0.2, -0.2], [0.2, 0.2]]) == 1


def test_criterion_b_inside_a_triangle() -> None:
    # same horizontal line, distances equal within the tolerance: the point on the grid line
    # through (1, 0) loses to the one inside a triangle even though its x is higher (C)
    on_line = [1.0 - 0.1 / np.sqrt(3.0), 0.1]
    inside = [-0.93, 0.11]
    assert on_grid_line(np.array([on_line, inside]), ORIGIN, 1.0, 1e-9).tolist() == [True, False]
    assert pick([on_line, inside], tie_tolerance=0.05) == 1
    assert pick([inside, on_line], tie_tolerance=0.05) == 0


def test_criterion_c_higher_x() -> None:
    assert pick([[-0.3, 0.1], [0.3, 0.1]]) == 1
    assert pick([[0.3, 0.1], [-0.3, 0.1]]) == 0
    # mirror pair on the grid lines through the node: both on lines, C decides
    s = 0.5
    pair = [[-s / 2, s * np.sqrt(3) / 2], [s / 2, s * np.sqrt(3) / 2]]
    assert pick(pair) == 1


def test_a_point_serves_one_node_only() -> None:
    nodes = np.array([[0.0, 0.0], [1.0, 0.0]])
    uv = np.array([[0.4, 0.0], [0.9, 0.5]])
    chosen = select_nodal_points(uv, nodes, spacing=1.0, origin=ORIGIN)
    # both want point 0 (0.4 and 0.6 away); the closer node 0 keeps it, node 1 takes point 1
    assert chosen.tolist() == [0, 1]
    chosen = select_nodal_points(uv[:1], nodes, spacing=1.0, origin=ORIGIN)
    assert chosen.tolist() == [0, -1]


def test_grid_is_equilateral_and_encloses_the_rectangle() -> None:
    lo, hi = np.array([0.0, 0.0]), np.array([74.0, 54.0])
    nodes, origin, (rows, cols) = equilateral_grid(lo, hi, 4.0)
    faces = equilateral_faces(rows, cols)
    edges = np.linalg.norm(nodes[faces] - nodes[np.roll(faces, 1, axis=1)], axis=2)
    assert np.allclose(edges, 4.0)
    assert len(faces) == 2 * (rows - 1) * (cols - 1)
    # parallelogram with a 60 degree angle around the rectangle
    bottom, top = nodes[:cols], nodes[-cols:]
    assert bottom[0, 0] <= 0 and top[0, 0] <= 0 and bottom[-1, 0] >= 74 and top[-1, 0] >= 74
    assert top[0, 1] >= 54 and np.isclose(top[0, 0] - bottom[0, 0], top[0, 1] / np.sqrt(3))
    assert on_grid_line(nodes, origin, 4.0, 1e-9).all()


def weld_bead_plate(n: int = 99_278, noise: float = 0.05, seed: int = 4) -> PointCloud:
    """Seed 004's object: 74 x 54 mm plate with a 12 mm high bead along x (mm)."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, 74, n), rng.uniform(0, 54, n)
    return PointCloud(
        np.column_stack([x, y, bead(x, y) + rng.normal(0, noise, n)]),
        colors=rng.integers(0, 256, (n, 3)).astype(np.uint8),
        unit="mm",
    )


def bead(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    d = (y - 27.0 - 2.0 * np.sin(x / 12.0)) / 12.0
    return np.where(np.abs(d) < 1, 12.0 * (1 - d * d) ** 2, 0.0)


def test_weld_bead_plate_4mm_grid() -> None:
    cloud = weld_bead_plate()
    mesh, stats = nodal_grid_mesh(cloud, spacing=4.0)
    # measured: 476 grid nodes, 340 placed, 608 faces, RMS 0.171 mm, max 0.79 mm
    assert stats.n_points == 99_278 and stats.n_grid_nodes == 476
    assert 320 <= stats.n_nodes <= 360 and stats.n_points_used == mesh.n_vertices
    assert stats.rms < 0.25 and stats.max_distance < 1.2
    assert mesh.unit == "mm" and stats.n_faces == mesh.n_faces
    # every vertex is an original point, colours follow; one point per node
    index = mesh.vertex_attributes["point_index"]
    assert np.array_equal(mesh.vertices, cloud.points[index])
    assert cloud.colors is not None and mesh.vertex_colors is not None
    assert np.array_equal(mesh.vertex_colors, cloud.colors[index])
    assert len(np.unique(index)) == len(index)
    assert (mesh.face_normals()[:, 2] > 0).all()
    # each vertex lies within t of its grid node
    nodes, _, _ = equilateral_grid(
        cloud.points[:, :2].min(axis=0), cloud.points[:, :2].max(axis=0), 4.0
    )
    node_xy = nodes[mesh.vertex_attributes["grid_node"]]
    assert np.linalg.norm(mesh.vertices[:, :2] - node_xy, axis=1).max() <= 4.0
    # vertices keep the measured depths: their error against the true bead is the noise
    err = mesh.vertices[:, 2] - bead(mesh.vertices[:, 0], mesh.vertices[:, 1])
    assert np.sqrt(np.mean(err**2)) < 0.07


def test_finer_grid_and_fitted_plane() -> None:
    cloud = weld_bead_plate(n=30_000, noise=0.0, seed=1)
    _, coarse_stats = nodal_grid_mesh(cloud, spacing=4.0)
    _, fine_stats = nodal_grid_mesh(cloud, spacing=2.0)
    assert fine_stats.n_nodes > 3.5 * coarse_stats.n_nodes
    assert fine_stats.rms < 0.5 * coarse_stats.rms
    tilted, tilted_stats = nodal_grid_mesh(cloud, spacing=2.0, plane="fit")
    assert tilted_stats.rms < 1.5 * fine_stats.rms
    metrics = tilted_stats.as_metrics()
    assert metrics["rms"]["unit"] == "mm" and metrics["n_nodes"] == tilted.n_vertices


def test_bad_input() -> None:
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0, 10, (500, 2)), np.zeros(500)])
    with pytest.raises(TooFewPointsError, match="at least 3 points"):
        nodal_grid_mesh(pts[:2], spacing=1.0)
    for bad in (0.0, -4.0, float("nan")):
        with pytest.raises(ValidationError, match="`spacing`"):
            nodal_grid_mesh(pts, spacing=bad)
    line = np.column_stack([np.arange(30.0), np.arange(30.0), np.arange(30.0)])
    with pytest.raises(DegenerateGeometryError, match="line"):
        nodal_grid_mesh(line, spacing=1.0)
    nan = pts.copy()
    nan[7, 1] = np.nan
    with pytest.raises(ValidationError, match="non-finite"):
        nodal_grid_mesh(nan, spacing=1.0)
    sparse = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]])
    with pytest.raises(TooFewPointsError, match="`spacing`"):
        nodal_grid_mesh(sparse, spacing=1.0)
    with pytest.raises(ValidationError, match="larger"):
        nodal_grid_mesh(pts, spacing=1e-4)


def test_fitted_depth_reduces_the_noise() -> None:
    cloud = weld_bead_plate(noise=0.2, seed=6)
    seed_mesh, seed_stats = nodal_grid_mesh(cloud, spacing=4.0)
    fit_mesh, fit_stats = nodal_grid_mesh(cloud, spacing=4.0, depth="fit")

    def vertex_error(mesh_vertices: np.ndarray) -> float:
        v = mesh_vertices
        return float(np.sqrt(np.mean((v[:, 2] - bead(v[:, 0], v[:, 1])) ** 2)))

    # measured: 0.195 mm (the noise) with the seed's point depths, 0.032 mm fitted
    assert vertex_error(seed_mesh.vertices) == pytest.approx(0.2, abs=0.03)
    assert vertex_error(fit_mesh.vertices) < 0.05
    assert fit_stats.n_refitted == fit_mesh.n_vertices and seed_stats.n_refitted == 0
    # same nodes, same points in the plane: only the depths change
    assert np.array_equal(fit_mesh.faces, seed_mesh.faces)
    assert np.allclose(fit_mesh.vertices[:, :2], seed_mesh.vertices[:, :2], atol=1e-9)
    with pytest.raises(ValidationError, match="`depth`"):
        nodal_grid_mesh(cloud, spacing=4.0, depth="mean")
