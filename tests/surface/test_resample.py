"""Regular resampling mesh (seed 000): exact on quadrics, noise reduction against ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.surface.resample import grid_faces, projection_frame, resample_mesh


def surface(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Ground truth height field, mm: a gentle slope with a 3 mm bump."""
    return 3.0 * np.exp(-((x - 40) ** 2 + (y - 40) ** 2) / (2 * 10.0**2)) + 0.02 * x


def noisy_cloud(seed: int = 1, n: int = 40_000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points on [0, 80]² mm with 0.1 mm Gaussian noise and 2 % outliers of ±2 mm."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 80, (n, 2))
    noise = rng.normal(0, 0.1, n)
    outlier = rng.random(n) < 0.02
    noise[outlier] += rng.choice([-2.0, 2.0], int(outlier.sum()))
    return np.column_stack([xy, surface(xy[:, 0], xy[:, 1]) + noise]), noise, outlier


def vertex_rms(mesh_vertices: np.ndarray) -> float:
    v = mesh_vertices
    return float(np.sqrt(np.mean((v[:, 2] - surface(v[:, 0], v[:, 1])) ** 2)))


def test_quadric_surface_is_reproduced_exactly() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(-5, 5, (3000, 2))
    z = 0.3 * xy[:, 0] ** 2 - 0.2 * xy[:, 0] * xy[:, 1] + 0.1 * xy[:, 1] + 2.0
    cloud = PointCloud(np.column_stack([xy, z]), unit="mm")
    mesh, stats = resample_mesh(cloud, spacing=1.0, plane="xy", radius=1.5)
    v = mesh.vertices
    truth = 0.3 * v[:, 0] ** 2 - 0.2 * v[:, 0] * v[:, 1] + 0.1 * v[:, 1] + 2.0
    interior = (np.abs(v[:, :2]) < 4).all(axis=1)
    assert np.abs(v[interior, 2] - truth[interior]).max() < 1e-9
    assert mesh.unit == "mm" and stats.unit == "mm"
    assert stats.n_rejected == 0 and stats.iterations == 1
    assert mesh.n_faces == stats.n_faces and mesh.n_vertices == stats.n_nodes
    # the grid steps are the spacing: the node coordinates sit on a 1 mm lattice
    frac = (v[:, :2] - v[:, :2].min(axis=0)) / 1.0
    assert np.abs(frac - np.round(frac)).max() < 1e-9
    # counter-clockwise seen from +z
    assert (mesh.face_normals()[:, 2] > 0).all()
    assert mesh.vertex_attributes["support"].min() >= 6


def test_noise_reduction_against_ground_truth() -> None:
    pts, noise, outlier = noisy_cloud()
    raw_rms = float(np.sqrt(np.mean(noise**2)))
    plain, plain_stats = resample_mesh(pts, spacing=2.0, plane="xy", radius=3.0)
    cleaned, stats = resample_mesh(pts, spacing=2.0, plane="xy", radius=3.0, deviation=0.3)
    assert raw_rms == pytest.approx(0.30, abs=0.02)
    # measured: 0.298 raw, 0.053 resampled, 0.0185 resampled with rejection
    assert vertex_rms(plain.vertices) < 0.07
    assert vertex_rms(cleaned.vertices) < 0.025
    assert plain_stats.n_rejected == 0
    # every ±2 mm outlier is rejected, and few good points with them
    assert int(outlier.sum()) <= stats.n_rejected <= int(outlier.sum()) + 0.01 * len(pts)
    assert stats.deviation_max <= 0.3 and stats.iterations >= 2
    assert stats.deviation_rms == pytest.approx(0.1, abs=0.01)  # the Gaussian noise left


def test_fitted_plane_is_invariant_under_rigid_motion() -> None:
    pts, _, _ = noisy_cloud(seed=3, n=20_000)
    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R = q * np.sign(np.linalg.det(q))
    motion = RigidTransform(R, rng.normal(size=3) * 100)
    moved = PointCloud(pts).transformed(motion)
    mesh, stats = resample_mesh(moved, spacing=2.0, plane="fit", radius=3.0, deviation=0.3)
    back = motion.inverse().apply(mesh.vertices)
    assert vertex_rms(back) < 0.04  # measured 0.033 (20k points; 0.0185 with 40k)
    assert stats.n_rejected > 0


def test_nodes_without_support_are_left_out() -> None:
    rng = np.random.default_rng(2)
    xy = rng.uniform(0, 40, (20_000, 2))
    xy = xy[np.hypot(xy[:, 0] - 20, xy[:, 1] - 20) > 8]  # a hole of radius 8 mm
    mesh, _ = resample_mesh(np.column_stack([xy, np.zeros(len(xy))]), spacing=1.0, plane="xy")
    r = np.hypot(mesh.vertices[:, 0] - 20, mesh.vertices[:, 1] - 20)
    assert r.min() > 7.5  # nodes may fit up to half a radius inside the border
    assert np.abs(mesh.vertices[:, 2]).max() < 1e-12


def test_input_is_not_mutated() -> None:
    pts, _, _ = noisy_cloud(n=5_000)
    copy = pts.copy()
    resample_mesh(pts, spacing=4.0, plane="fit", deviation=0.3)
    assert np.array_equal(pts, copy)


def test_grid_faces_skip_missing_nodes() -> None:
    present = np.ones((3, 3), dtype=bool)
    assert len(grid_faces(present)) == 8
    present[1, 1] = False
    assert len(grid_faces(present)) == 2  # only the two cells' far triangles avoid the centre


def test_projection_frame_is_right_handed() -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(100, 3)) * [5, 3, 0.1]
    frame = projection_frame(pts, [0, 0, -1])
    assert np.allclose(frame.axes @ frame.axes.T, np.eye(3))
    assert np.linalg.det(frame.axes) == pytest.approx(1.0)
    assert np.allclose(frame.to_world(frame.to_local(pts)), pts)


def test_bad_input() -> None:
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0, 10, (500, 2)), np.zeros(500)])
    with pytest.raises(TooFewPointsError, match="at least 3 points"):
        resample_mesh(pts[:2], spacing=1.0)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValidationError, match="`spacing`"):
            resample_mesh(pts, spacing=bad)
    with pytest.raises(ValidationError, match="`deviation`"):
        resample_mesh(pts, spacing=1.0, deviation=0.0)
    line = np.column_stack([np.arange(50.0), 2 * np.arange(50.0), np.arange(50.0)])
    with pytest.raises(DegenerateGeometryError, match="line"):
        resample_mesh(line, spacing=1.0)
    with pytest.raises(DegenerateGeometryError, match="line"):  # a vertical wall seen edge-on
        resample_mesh(
            np.column_stack([pts[:, 0], np.zeros(500), pts[:, 1]]), spacing=1.0, plane="xy"
        )
    with pytest.raises(DegenerateGeometryError, match="identical"):
        resample_mesh(np.ones((10, 3)), spacing=1.0)
    nan = pts.copy()
    nan[3, 2] = np.nan
    with pytest.raises(ValidationError, match="non-finite"):
        resample_mesh(nan, spacing=1.0)
    with pytest.raises(ValidationError, match="`plane`"):
        resample_mesh(pts, spacing=1.0, plane="yz")
    with pytest.raises(TooFewPointsError, match="larger `spacing`"):
        resample_mesh(pts, spacing=0.1)


def test_colours_are_neighbour_means() -> None:
    rng = np.random.default_rng(4)
    xy = rng.uniform(0, 20, (8000, 2))
    red = np.where(xy[:, 0] < 10, 200, 20).astype(np.uint8)
    colors = np.column_stack([red, np.full(8000, 50, np.uint8), np.full(8000, 90, np.uint8)])
    cloud = PointCloud(np.column_stack([xy, np.zeros(8000)]), colors=colors)
    mesh, _ = resample_mesh(cloud, spacing=2.0, plane="xy")
    assert mesh.vertex_colors is not None
    left = mesh.vertices[:, 0] < 8
    right = mesh.vertices[:, 0] > 12
    assert (mesh.vertex_colors[left, 0] == 200).all() and (mesh.vertex_colors[right, 0] == 20).all()
    assert (mesh.vertex_colors[:, 1:] == [50, 90]).all()
