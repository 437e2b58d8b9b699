"""Two-step adaptive meshing (seed 000): threshold reached, fewer triangles than uniform."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.evaluate.distances import point_to_mesh_distances
from meshwright.surface.adaptive import adaptive_mesh
from meshwright.surface.resample import resample_mesh


def relief(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """80 x 60 mm flat plate with a 5 mm bump and a 3 mm ridge (heights in mm)."""
    bump = 5.0 * np.exp(-((x - 25) ** 2 + (y - 30) ** 2) / (2 * 6.0**2))
    ridge = 3.0 * np.exp(-((x - 0.3 * y - 50) ** 2) / (2 * 2.5**2))
    return bump + ridge


def lattice(step: float = 0.4) -> np.ndarray:
    x, y = np.meshgrid(np.arange(0, 80 + 1e-9, step), np.arange(0, 60 + 1e-9, step))
    x, y = x.ravel(), y.ravel()
    return np.column_stack([x, y, relief(x, y)])


@pytest.mark.slow
def test_adaptive_reaches_threshold_with_fewer_triangles_than_uniform() -> None:
    pts = lattice()
    threshold = 0.05
    mesh, stats = adaptive_mesh(
        PointCloud(pts, unit="mm"), max_deviation=threshold, plane="xy", initial_spacing=5.0
    )
    assert stats.converged and stats.max_deviation <= threshold
    assert point_to_mesh_distances(pts, mesh).max() <= threshold + 1e-5
    assert mesh.unit == "mm" and mesh.n_faces == stats.n_faces
    # uniform resampling meshes, finer and finer, until they reach the same max deviation
    uniform_faces = None
    for k in range(20, 40):
        spacing = 20.0 / k  # grid nodes on the plate's borders
        uniform, _ = resample_mesh(pts, spacing=spacing, plane="xy", radius=1.5 * spacing)
        if point_to_mesh_distances(pts, uniform).max() <= threshold:
            uniform_faces = uniform.n_faces
            break
    assert uniform_faces is not None
    # measured: 2,983 adaptive vs 12,696 uniform faces (ratio 4.3)
    assert uniform_faces / mesh.n_faces > 3.0


def test_detail_gets_dense_triangles_flat_zones_stay_rough() -> None:
    pts = lattice(step=0.5)
    mesh, stats = adaptive_mesh(pts, max_deviation=0.05, plane="xy", initial_spacing=10.0)
    assert stats.converged
    v = mesh.vertices
    near_ridge = np.abs(v[:, 0] - 0.3 * v[:, 1] - 50) < 5
    flat = (np.abs(v[:, 0] - 0.3 * v[:, 1] - 50) > 12) & (np.hypot(v[:, 0] - 25, v[:, 1] - 30) > 22)
    # vertex density per mm² (band width 10 mm, length ~63 mm) against the flat remainder
    ridge_density = near_ridge.sum() / (10 * 62.6)
    flat_area = (
        np.count_nonzero(
            (np.abs(pts[:, 0] - 0.3 * pts[:, 1] - 50) > 12)
            & (np.hypot(pts[:, 0] - 25, pts[:, 1] - 30) > 22)
        )
        * 0.25
    )
    assert ridge_density > 20 * flat.sum() / flat_area
    # the first record is the rough mesh; the counts grow pass by pass
    its = stats.iterations
    assert its[0].n_faces == stats.n_rough_faces and its[0].n_inserted > 0
    assert [it.n_vertices for it in its] == sorted(it.n_vertices for it in its)
    assert its[-1].n_above == 0 and its[-1].n_inserted == 0


def test_inserted_vertices_are_cloud_points() -> None:
    pts = lattice(step=1.0)
    mesh, _ = adaptive_mesh(pts, max_deviation=0.1, plane="xy", initial_spacing=10.0)
    source = mesh.vertex_attributes["source_index"]
    inserted = source >= 0
    assert inserted.sum() > 50
    assert np.array_equal(mesh.vertices[inserted], pts[source[inserted]])
    colors = np.random.default_rng(0).integers(0, 256, (len(pts), 3)).astype(np.uint8)
    coloured, _ = adaptive_mesh(
        PointCloud(pts, colors=colors), max_deviation=0.1, plane="xy", initial_spacing=10.0
    )
    src = coloured.vertex_attributes["source_index"]
    assert coloured.vertex_colors is not None
    assert np.array_equal(coloured.vertex_colors[src >= 0], colors[src[src >= 0]])
    assert (mesh.face_normals()[:, 2] > 0).all()  # counter-clockwise seen from +z


def test_flat_plate_needs_no_refinement() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 50, (5000, 2))
    z = 0.1 * xy[:, 0] - 0.05 * xy[:, 1] + 3
    mesh, stats = adaptive_mesh(np.column_stack([xy, z]), max_deviation=1e-6, plane="fit")
    # the rough mesh is exact inside; only border points beyond its nodes get inserted
    assert stats.converged and stats.max_deviation <= 1e-6
    inserted = int((mesh.vertex_attributes["source_index"] >= 0).sum())
    assert inserted < 0.02 * mesh.n_vertices
    assert stats.iterations[0].max_deviation > 1e-6  # those border points
    assert stats.initial_spacing == pytest.approx(np.ptp(xy, axis=0).max() / 16, rel=0.01)


def test_iteration_limit_and_noise_report() -> None:
    pts = lattice(step=1.0)
    rough, stats0 = adaptive_mesh(pts, max_deviation=0.05, plane="xy", max_iterations=0)
    assert not stats0.converged and len(stats0.iterations) == 1
    assert rough.n_faces == stats0.n_rough_faces and stats0.max_deviation > 0.05
    rng = np.random.default_rng(1)
    noisy = pts + np.column_stack([np.zeros((len(pts), 2)), rng.normal(0, 0.01, len(pts))])
    _, stats = adaptive_mesh(noisy, max_deviation=0.05, plane="xy", initial_spacing=5.0)
    assert stats.converged and stats.rms_deviation < 0.02  # noise 0.01 mm; measured 0.013
    metrics = stats.as_metrics()
    assert metrics["max_deviation"]["unit"] == "" and metrics["converged"] is True  # no unit
    assert len(metrics["iterations"]) == len(stats.iterations)


def test_bad_input() -> None:
    pts = lattice(step=2.0)
    with pytest.raises(TooFewPointsError, match="at least 3 points"):
        adaptive_mesh(pts[:2], max_deviation=0.1)
    for bad in (0.0, -0.1, float("inf")):
        with pytest.raises(ValidationError, match="`max_deviation`"):
            adaptive_mesh(pts, max_deviation=bad)
    with pytest.raises(ValidationError, match="`initial_spacing`"):
        adaptive_mesh(pts, max_deviation=0.1, initial_spacing=-1.0)
    line = np.column_stack([np.arange(20.0), np.arange(20.0), np.zeros(20)])
    with pytest.raises(DegenerateGeometryError, match="line"):
        adaptive_mesh(line, max_deviation=0.1)
    nan = pts.copy()
    nan[0, 0] = np.nan
    with pytest.raises(ValidationError, match="non-finite"):
        adaptive_mesh(nan, max_deviation=0.1)


def test_fitted_plane_under_rigid_motion() -> None:
    pts = lattice(step=1.0)
    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    motion = RigidTransform(q * np.sign(np.linalg.det(q)), rng.normal(size=3) * 50)
    moved = PointCloud(pts).transformed(motion)
    mesh, stats = adaptive_mesh(moved, max_deviation=0.1, plane="fit", initial_spacing=5.0)
    assert stats.converged
    assert point_to_mesh_distances(moved.points, mesh).max() <= 0.1 + 1e-5


def test_long_empty_triangles_over_a_gap_are_dropped() -> None:
    x, y = np.meshgrid(np.arange(0, 60.1, 0.5), np.arange(0, 60.1, 0.5))
    x, y = x.ravel(), y.ravel()
    keep = ~((x > 20) & (y > 20) & (y < 40))  # a C-shaped plate: the bay is empty
    pts = np.column_stack([x[keep], y[keep], 0.05 * np.sin(x[keep] / 3)])
    mesh, stats = adaptive_mesh(pts, max_deviation=0.01, plane="xy", initial_spacing=5.0)
    bridged, plain = adaptive_mesh(
        pts, max_deviation=0.01, plane="xy", initial_spacing=5.0, drop_empty=False
    )
    assert stats.converged and plain.converged and plain.n_dropped == 0

    def in_bay(m: object) -> int:
        c = m.triangles().mean(axis=1)  # type: ignore[attr-defined]
        return int(((c[:, 0] > 22) & (c[:, 1] > 22) & (c[:, 1] < 38)).sum())

    assert in_bay(bridged) > 0 and in_bay(mesh) == 0
    assert stats.n_dropped == bridged.n_faces - mesh.n_faces > 0
    assert stats.converged and point_to_mesh_distances(pts, mesh).max() <= 0.01 + 1e-5
