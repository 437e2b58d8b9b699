"""Mesh quality report: hand-made meshes with known answers, invariances and real meshes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.io import load
from meshwright.surface.quality import (
    corner_angles,
    mesh_quality,
    min_angle_reliability,
)

EQUILATERAL = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, math.sqrt(3) / 2, 0]])


def _cube() -> Mesh:
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    return Mesh(np.asarray(box.vertices, float), np.asarray(box.faces), unit="m")


def _sphere(subdivisions: int = 3, radius: float = 1.0) -> Mesh:
    ico = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return Mesh(np.asarray(ico.vertices, float), np.asarray(ico.faces), unit="m")


def _grid(nx: int, ny: int, spacing: float = 1.0) -> Mesh:
    """Flat (nx x ny)-vertex grid in z = 0, two triangles a cell."""
    x, y = np.meshgrid(np.arange(nx) * spacing, np.arange(ny) * spacing, indexing="xy")
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return Mesh(vertices, faces, unit="m")


def _punch(mesh: Mesh, directions: np.ndarray, cos_limit: float) -> Mesh:
    """Remove the faces whose centroid direction is within acos(cos_limit) of a direction."""
    centres = mesh.triangles().mean(axis=1)
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    near = (centres @ directions.T > cos_limit).any(axis=1)
    return mesh.replace(faces=mesh.faces[~near])


def test_equilateral_triangle_is_perfect() -> None:
    q = mesh_quality(Mesh(EQUILATERAL, np.array([[0, 1, 2]])))
    assert q.reliability == 1.0
    assert q.min_angle_deg["p0"] == pytest.approx(60.0, abs=1e-9)
    assert q.min_angle_deg["mean"] == pytest.approx(60.0, abs=1e-9)
    assert q.edge_ratio == pytest.approx(1.0) and q.area_ratio == pytest.approx(1.0)
    assert q.n_boundary_loops == 1 and q.n_holes == 0  # the border of a disc is no hole
    assert q.euler_characteristic == 1 and q.n_components == 1
    assert q.node_quality == {"mean": 1.0, "min": 1.0, "n_poor_nodes": 0.0, "poor_fraction": 0.0}


def test_sliver_has_zero_reliability() -> None:
    sliver = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 0.01, 0]])  # min angle ~1.15 degrees
    q = mesh_quality(Mesh(sliver, np.array([[0, 1, 2]])))
    assert q.reliability == 0.0
    assert q.min_angle_deg["p0"] == pytest.approx(math.degrees(math.atan(0.02)), rel=1e-9)
    assert q.max_angle_deg["p100"] == pytest.approx(180 - 2 * math.degrees(math.atan(0.02)))
    assert q.node_quality["poor_fraction"] == 1.0 and q.n_degenerate_faces == 0


def test_reliability_counts_eq14_fraction_and_threshold_is_configurable() -> None:
    # 1 equilateral + 1 triangle of minimum angle 20 degrees
    t = math.radians(20)
    second = np.array([[3.0, 0, 0], [4, 0, 0], [3 + math.cos(t) * 1.5, math.sin(t) * 1.5, 0]])
    mesh = Mesh(np.concatenate([EQUILATERAL, second]), np.array([[0, 1, 2], [3, 4, 5]]))
    angles = np.degrees(corner_angles(mesh.vertices, mesh.faces)).min(axis=1)
    assert angles[1] < 30 and angles[1] > 15
    assert mesh_quality(mesh).reliability == 0.5
    assert mesh_quality(mesh, angle_threshold=math.radians(angles[1] - 0.1)).reliability == 1.0
    assert min_angle_reliability(mesh, angle_threshold=math.pi / 3) == 0.5
    assert mesh_quality(mesh).n_components == 2


def test_cube_is_closed_manifold_with_euler_two() -> None:
    q = mesh_quality(_cube())
    assert q.is_closed and q.is_manifold and q.is_edge_manifold
    assert q.euler_characteristic == 2 and q.n_boundary_loops == 0 and q.n_holes == 0
    assert q.n_boundary_edges == 0 and q.n_components == 1
    assert q.n_duplicate_faces == 0 and q.n_degenerate_faces == 0
    assert q.reliability == 1.0  # right isosceles triangles: minimum angle 45 degrees
    assert q.min_angle_deg["p0"] == pytest.approx(45.0)
    assert q.edge_ratio == pytest.approx(math.sqrt(2))
    assert q.area_ratio == pytest.approx(1.0)
    # discrete Gauss-Bonnet: eight corners of deficit pi/2 each = 2 pi chi
    assert q.gaussian_curvature["total_angle_deficit"] == pytest.approx(4 * math.pi)
    assert q.edge_length["min"] == pytest.approx(2.0)
    assert q.edge_length["max"] == pytest.approx(2 * math.sqrt(2))


def test_sphere_gaussian_curvature_is_one_over_r_squared() -> None:
    radius = 0.5
    q = mesh_quality(_sphere(4, radius))
    k = q.gaussian_curvature
    assert k["median"] == pytest.approx(1 / radius**2, rel=0.02)
    assert k["mean"] == pytest.approx(1 / radius**2, rel=0.02)
    assert k["total_angle_deficit"] == pytest.approx(4 * math.pi, abs=1e-9)
    assert q.is_closed and q.euler_characteristic == 2


@pytest.mark.parametrize("n_holes", [1, 2, 3, 5])
def test_punched_sphere_counts_its_holes(n_holes: int) -> None:
    directions = np.array(
        [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float
    )[:n_holes]
    mesh = _punch(_sphere(3), directions, cos_limit=0.95)
    q = mesh_quality(mesh)
    assert q.n_boundary_loops == n_holes
    assert q.n_holes == n_holes  # small punctures of a closed surface: no outer border
    assert q.euler_characteristic == 2 - n_holes
    assert not q.is_closed and q.is_manifold
    assert q.n_unreferenced_vertices > 0  # the punched-out vertices stay in the array
    # every hole has roughly the same perimeter (radius sqrt(1 - 0.95^2) ~ 0.31)
    perims = np.array(q.hole_perimeters)
    assert perims.min() > 1.2 and perims.max() < 2.6
    # Gauss-Bonnet with boundary (pi - angle sum at border vertices)
    assert q.gaussian_curvature["total_angle_deficit"] == pytest.approx(
        2 * math.pi * q.euler_characteristic, abs=1e-9
    )


def test_flat_patch_with_a_hole_has_an_outer_border_and_one_hole() -> None:
    grid = _grid(12, 10)
    centres = grid.triangles().mean(axis=1)
    inside = np.linalg.norm(centres[:, :2] - [5.5, 4.5], axis=1) < 1.6
    q = mesh_quality(grid.replace(faces=grid.faces[~inside]))
    assert q.n_boundary_loops == 2 and q.n_holes == 1
    assert q.euler_characteristic == 0
    assert q.hole_perimeters[0] < 2 * (11 + 9)  # the hole, not the outer border
    full = mesh_quality(grid)
    assert full.n_holes == 0 and full.n_boundary_loops == 1
    assert full.neighbor_angle_ratio["max"] == pytest.approx(1.0)  # all alike
    assert full.gaussian_curvature["abs_mean"] == pytest.approx(0.0, abs=1e-9)


def test_duplicate_degenerate_and_unreferenced_are_counted() -> None:
    cube = _cube()
    v = np.concatenate([cube.vertices, [[5.0, 5, 5], [9.0, 9, 9]]])  # 8: unused, 9: unused
    mid = len(v)
    v = np.concatenate([v, [[1.0, 1.0, 1.0]]])  # midpoint of 0..? used by a collinear face
    f = cube.faces
    extra = np.array(
        [
            f[0],  # exact duplicate
            f[1][::-1],  # flipped duplicate: same vertex set
            [0, 0, 1],  # repeated index
        ]
    )
    # collinear face: two cube corners and their midpoint
    a, b = cube.vertices[0], cube.vertices[7]
    v[mid] = (a + b) / 2
    collinear = np.array([[0, 7, mid]])
    q = mesh_quality(Mesh(v, np.concatenate([f, extra, collinear])))
    assert q.n_duplicate_faces == 2
    assert q.n_degenerate_faces == 2
    assert q.n_unreferenced_vertices == 2
    assert not q.is_edge_manifold and not q.is_manifold
    assert q.reliability == pytest.approx(14 / 16)  # the two degenerate faces fail eq. 14
    assert q.min_angle_deg["p0"] == 0.0
    assert math.isfinite(q.area_ratio)  # degenerate faces are left out of the ratio


def test_non_manifold_edge_and_bow_tie_vertex() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]], float)
    fin = mesh_quality(Mesh(v, np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])))
    assert fin.n_non_manifold_edges == 1 and not fin.is_edge_manifold and not fin.is_manifold
    bow = np.array([[0, 0, 0], [1, 0.5, 0], [1, -0.5, 0], [-1, 0.5, 0], [-1, -0.5, 0]], float)
    q = mesh_quality(Mesh(bow, np.array([[0, 2, 1], [0, 3, 4]])))
    assert q.is_edge_manifold and not q.is_manifold and q.n_non_manifold_vertices == 1
    assert q.n_components == 1  # the two wings share vertex 0


def test_neighbor_ratio_and_node_quality_see_a_bad_node() -> None:
    grid = _grid(5, 5)
    v = np.array(grid.vertices)
    v[12] = [2.0 + 0.95, 2.0 + 0.9, 0.0]  # drag the centre node towards a corner
    q = mesh_quality(grid.replace(vertices=v))
    base = mesh_quality(grid)
    assert q.reliability < base.reliability == 1.0
    assert q.node_quality["min"] < 0.5 <= base.node_quality["min"]
    assert q.node_quality["n_poor_nodes"] >= 1
    assert q.neighbor_angle_ratio["max"] > 2.0


_BASE_MESH = _punch(_sphere(1), np.array([[0.0, 0, 1]]), cos_limit=0.9)
_BASE = mesh_quality(_BASE_MESH)


@pytest.mark.parametrize("seed", range(8))
def test_scale_free_measures_are_similarity_invariant(seed: int) -> None:
    rng = np.random.default_rng(seed)
    scale = float(10 ** rng.uniform(-3, 3))
    R = Rotation.random(random_state=seed).as_matrix()
    moved = _BASE_MESH.replace(
        vertices=scale * _BASE_MESH.vertices @ R.T + rng.uniform(-100, 100, 3)
    )
    a, b = _BASE, mesh_quality(moved)
    assert b.reliability == a.reliability
    assert b.min_angle_deg["p50"] == pytest.approx(a.min_angle_deg["p50"], abs=1e-6)
    assert b.edge_ratio == pytest.approx(a.edge_ratio, rel=1e-9)
    assert b.area_ratio == pytest.approx(a.area_ratio, rel=1e-6)
    assert b.n_holes == a.n_holes == 1 and b.euler_characteristic == a.euler_characteristic
    assert b.gaussian_curvature["median"] == pytest.approx(
        a.gaussian_curvature["median"] / scale**2, rel=1e-6
    )
    assert b.neighbor_angle_ratio["mean"] == pytest.approx(a.neighbor_angle_ratio["mean"])


def test_to_metrics_is_json_ready_with_cli_keys() -> None:
    import json

    cube = _cube()
    q = mesh_quality(cube, reference=cube.replace(vertices=cube.vertices + np.array([0, 0, 0.25])))
    metrics = json.loads(json.dumps(q.to_metrics()))
    for key in ("reliability", "min_angle_deg", "area_ratio", "edge_ratio", "n_faces"):
        assert key in metrics
    assert metrics["n_boundary_loops"] == 0 and metrics["is_manifold"] is True
    assert set(metrics["min_angle_deg"]) == {"p0", "p1", "p5", "p25", "p50", "mean"}
    assert metrics["unit"] == "m"
    # a shifted copy: 0.25 both ways; no key mixes the two directions
    for name in ("to_reference", "from_reference"):
        assert metrics[f"deviation_{name}_max"] == pytest.approx(0.25, rel=1e-6)
        assert 0 < metrics[f"deviation_{name}_rms"] <= 0.25 + 1e-6
        assert metrics["deviation"][name]["max"] == metrics[f"deviation_{name}_max"]
    assert metrics["deviation_hausdorff"] == pytest.approx(0.25, rel=1e-6)
    assert "deviation_rms" not in metrics and "deviation_max" not in metrics


def test_bad_input_is_refused_with_clear_messages() -> None:
    with pytest.raises(ValidationError, match="no faces"):
        mesh_quality(Mesh(EQUILATERAL, np.zeros((0, 3), np.int64)))
    with pytest.raises(ValidationError, match="non-finite"):
        Mesh(np.array([[0.0, 0, 0], [1, np.nan, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
    with pytest.raises(ValidationError, match="must be a Mesh"):
        mesh_quality(EQUILATERAL)  # type: ignore[arg-type]
    tri = Mesh(EQUILATERAL, np.array([[0, 1, 2]]))
    with pytest.raises(ValidationError, match="angle_threshold"):
        mesh_quality(tri, angle_threshold=math.radians(75))
    with pytest.raises(ValidationError, match="angle_threshold"):
        mesh_quality(tri, angle_threshold=0.0)
    with pytest.raises(ValidationError, match="unit"):
        mesh_quality(tri.replace(unit="m"), reference=tri.replace(unit="mm"))


# Real meshes: (file, reliability, manifold, closed, boundary loops, holes, Euler characteristic)
REAL = [
    ("meshes/common3d/fandisk.obj", 0.9940, True, True, 0, 0, 2),
    ("meshes/common3d/igea.ply", 0.9588, True, True, 0, 0, 2),
    ("meshes/common3d/stanford-bunny.obj", 0.9323, True, False, 5, 5, -3),
    ("meshes/common3d/cow.obj", 0.6039, False, True, 0, 0, 1),
    ("meshes/common3d/beetle.obj", 0.3161, False, False, 18, 16, -3),
    ("meshes/spot_textured/spot_triangulated.obj", 0.8373, True, True, 0, 0, 2),
    ("scans/stanford_bunny/reconstruction/bun_zipper.ply", 0.9323, True, False, 5, 5, -3),
]


@pytest.mark.slow
@pytest.mark.parametrize(("name", "rel", "manifold", "closed", "loops", "holes", "chi"), REAL)
def test_real_meshes(
    data_dir: Path,
    name: str,
    rel: float,
    manifold: bool,
    closed: bool,
    loops: int,
    holes: int,
    chi: int,
) -> None:
    mesh = load(data_dir / name)
    q = mesh_quality(mesh)
    assert q.reliability == pytest.approx(rel, abs=5e-5)
    assert q.is_manifold is manifold and q.is_closed is closed
    assert (q.n_boundary_loops, q.n_holes, q.euler_characteristic) == (loops, holes, chi)
    if manifold:  # discrete Gauss-Bonnet needs a manifold
        assert q.gaussian_curvature["total_angle_deficit"] == pytest.approx(
            2 * math.pi * chi, abs=1e-6
        )
    # seed 003 reports 0.538 for its stereo face mesh; these scanned meshes all do better
    # than the pi/6 threshold at the median
    assert q.min_angle_deg["p50"] > 20


def test_all_degenerate_mesh_reports_without_crashing() -> None:
    line = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    q = mesh_quality(Mesh(line, np.array([[0, 1, 2], [0, 0, 1]])))
    assert q.reliability == 0.0 and q.n_degenerate_faces == 2
    assert q.area_ratio == math.inf and q.edge_ratio == math.inf
    assert math.isnan(q.gaussian_curvature["median"]) and q.neighbor_angle_ratio["count"] == 0
    from meshwright.report.metrics import dumps_metrics

    assert '"area_ratio": null' in dumps_metrics(q.to_metrics())  # inf -> null in JSON
