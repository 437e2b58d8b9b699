"""2.5D Delaunay: planted height fields, agreement with Qhull, rigid invariance, filters, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, Delaunay
from scipy.spatial.transform import Rotation

from meshwright.core.errors import (
    DegenerateGeometryError,
    TooFewPointsError,
    ValidationError,
)
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.delaunay import delaunay_25d, projection_plane, spatial_order


def _height(xy: np.ndarray) -> np.ndarray:
    return 0.2 * np.sin(2.0 * xy[:, 0]) * np.cos(1.5 * xy[:, 1])


def _samples(n: int, seed: int = 0) -> np.ndarray:
    xy = np.random.default_rng(seed).random((n, 2)) * 2.0 - 1.0
    return np.column_stack([xy, _height(xy)])


def _face_set(mesh: Mesh) -> set[tuple[int, ...]]:
    pid = mesh.vertex_attributes["point_index"]
    return {tuple(t) for t in np.sort(pid[mesh.faces], axis=1).tolist()}


def _heights_on_mesh(mesh: Mesh, xy: np.ndarray) -> np.ndarray:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
    )
    rays = np.zeros((len(xy), 6), np.float32)
    rays[:, :2], rays[:, 2], rays[:, 5] = xy, 10.0, -1.0
    return 10.0 - scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)


def test_planted_height_field_count_and_vertical_error() -> None:
    pts = _samples(4000)
    mesh = delaunay_25d(pts, plane="xy")
    hull = len(ConvexHull(pts[:, :2]).vertices)
    assert mesh.n_vertices == 4000
    assert mesh.n_faces == 2 * 4000 - 2 - hull  # Euler for a triangulated point set
    np.testing.assert_array_equal(mesh.vertices, pts[mesh.vertex_attributes["point_index"]])
    assert (mesh.face_normals()[:, 2] > 0).all()
    # linear interpolation error of a smooth field: well below the 1e-2 relief at this density
    q = np.random.default_rng(1).random((2000, 2)) * 1.6 - 0.8
    err = np.abs(_heights_on_mesh(mesh, q) - _height(q))
    assert err.max() < 2e-3
    assert np.median(err) < 2e-4


def test_same_triangles_as_qhull() -> None:
    pts = _samples(3000, seed=2)
    ours = _face_set(delaunay_25d(pts, plane="xy"))
    qhull = {tuple(t) for t in np.sort(Delaunay(pts[:, :2]).simplices, axis=1).tolist()}
    assert ours == qhull


@pytest.mark.slow
@given(seed=st.integers(0, 2**32 - 1))
def test_rigid_motion_invariance_with_fitted_plane(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = _samples(60, seed=seed % 1000)
    R = Rotation.random(random_state=rng).as_matrix()
    moved = pts @ R.T + rng.normal(size=3) * 10.0
    a = delaunay_25d(pts, plane="fit")
    b = delaunay_25d(moved, plane="fit")
    assert _face_set(a) == _face_set(b)


def test_colours_normals_attributes_follow_points() -> None:
    pts = _samples(500)
    rng = np.random.default_rng(3)
    cloud = PointCloud(
        pts,
        colors=rng.integers(0, 256, (500, 3)).astype(np.uint8),
        normals=np.tile([0.0, 0.0, 1.0], (500, 1)),
        attributes={"intensity": rng.random(500)},
        unit="m",
    )
    mesh = delaunay_25d(cloud, viewpoint=np.array([0.0, 0.0, -5.0]))
    pid = mesh.vertex_attributes["point_index"]
    assert mesh.unit == "m"
    assert cloud.colors is not None
    np.testing.assert_array_equal(mesh.vertex_colors, cloud.colors[pid])
    np.testing.assert_array_equal(
        mesh.vertex_attributes["intensity"], cloud.attributes["intensity"][pid]
    )
    assert mesh.vertex_normals is not None
    # the fitted normal was turned towards the viewpoint below: faces face down
    assert mesh.meta["plane_normal"][2] < 0
    assert (mesh.face_normals()[:, 2] < 0).all()


def test_filters_report_their_counts() -> None:
    # two terraces 1 apart in z: the triangles between them are steep walls with long edges
    xy = np.random.default_rng(4).random((3000, 2))
    z = np.where(xy[:, 0] < 0.5, 0.0, 1.0)
    mesh_all = delaunay_25d(np.column_stack([xy, z]), plane="xy")
    walls = np.ptp(mesh_all.vertices[mesh_all.faces][:, :, 2], axis=1) > 0
    n_walls = int(walls.sum())
    assert n_walls > 20
    by_angle = delaunay_25d(np.column_stack([xy, z]), plane="xy", max_normal_angle=60.0)
    assert by_angle.meta["removed_normal_angle"] == n_walls
    assert by_angle.n_faces == mesh_all.n_faces - n_walls
    tri = mesh_all.triangles()
    longest = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    n_long = int((longest > 0.5).sum())  # the walls and a few long hull slivers
    assert n_long >= n_walls
    by_edge = delaunay_25d(np.column_stack([xy, z]), plane="xy", max_edge=0.5)
    assert by_edge.meta["removed_max_edge"] == n_long
    both = delaunay_25d(np.column_stack([xy, z]), plane="xy", max_edge=0.5, max_normal_angle=60)
    assert both.meta["removed_max_edge"] == n_long
    assert both.meta["removed_normal_angle"] == 0  # counted in turn: the walls are gone
    eye = np.array([0.25, 0.5, 1.0])
    by_view = delaunay_25d(np.column_stack([xy, z]), plane="xy", viewpoint=eye, max_view_angle=85.0)
    assert by_view.meta["removed_view_angle"] >= n_walls
    assert by_view.meta["plane_normal"] == [0.0, 0.0, 1.0]


def test_duplicates_dropped_or_refused() -> None:
    pts = _samples(200)
    dup = np.vstack([pts, pts[:5], pts[:3] + np.array([0.0, 0.0, 0.5])])  # also overhangs: same xy
    mesh = delaunay_25d(dup, plane="xy")
    assert mesh.meta["n_duplicate_points"] == 8
    assert mesh.n_vertices == 200
    kept_xy = {tuple(p) for p in mesh.vertices[:, :2].tolist()}
    assert kept_xy == {tuple(p) for p in pts[:, :2].tolist()}
    with pytest.raises(DegenerateGeometryError, match="8 points project onto the same"):
        delaunay_25d(dup, plane="xy", on_duplicate="raise")


def test_given_plane_and_projection_frame() -> None:
    pts = _samples(300)
    side = pts[:, [0, 2, 1]]  # the relief standing in the xz plane
    mesh = delaunay_25d(side, plane=(np.zeros(3), np.array([0.0, -2.0, 0.0])))
    assert mesh.meta["plane_normal"] == [0.0, -1.0, 0.0]
    assert mesh.n_vertices == 300
    frame = projection_plane(pts, "fit")
    np.testing.assert_allclose(np.cross(*frame.axes), frame.normal, atol=1e-12)
    assert frame.normal[2] > 0.9
    order = spatial_order(pts[:, :2])
    np.testing.assert_array_equal(np.sort(order), np.arange(300))


@pytest.mark.parametrize(
    ("points", "error", "message"),
    [
        (np.zeros((2, 3)), TooFewPointsError, "at least 3 points, got 2"),
        (np.zeros((0, 3)), TooFewPointsError, "got 0"),
        (np.array([[0, 0, 0], [1, 1, 5], [2, 2, 1], [3, 3, 0.0]]), DegenerateGeometryError, "line"),
        (np.ones((5, 3)), DegenerateGeometryError, "one point"),
        (np.array([[0, 0, 0], [1, 0, np.nan], [0, 1, 0.0]]), ValidationError, "non-finite"),
        (np.zeros((4, 2)), ValidationError, r"\(\*, 3\)"),
    ],
)
def test_degenerate_input_errors(points: np.ndarray, error: type, message: str) -> None:
    with pytest.raises(error, match=message):
        delaunay_25d(points, plane="xy")


def test_fitted_plane_of_collinear_points_and_bad_options() -> None:
    line = np.outer(np.arange(10.0), [1.0, 2.0, 3.0])
    with pytest.raises(DegenerateGeometryError, match="line"):
        delaunay_25d(line)
    pts = _samples(50)
    with pytest.raises(ValidationError, match="viewpoint"):
        delaunay_25d(pts, max_view_angle=80.0)
    with pytest.raises(ValidationError, match="plane"):
        delaunay_25d(pts, plane="yz")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="non-zero"):
        delaunay_25d(pts, plane=(np.zeros(3), np.zeros(3)))
    with pytest.raises(ValidationError, match="max_edge"):
        delaunay_25d(pts, max_edge=-1.0)
    with pytest.raises(ValidationError, match="degrees"):
        delaunay_25d(pts, max_normal_angle=400.0)
    with pytest.raises(TooFewPointsError, match="removed by the filters"):
        delaunay_25d(pts, max_edge=1e-6)


def test_input_cloud_not_mutated() -> None:
    pts = _samples(100)
    before = pts.copy()
    delaunay_25d(pts, max_edge=0.5)
    np.testing.assert_array_equal(pts, before)


def test_bunny_scan_matches_its_range_grid_mesh(data_dir: Path) -> None:
    from meshwright.io.range_grid import read_range_grid
    from meshwright.surface.grid_mesh import organised_grid_mesh

    path = data_dir / "scans" / "stanford_bunny" / "bun000.ply"
    grid = read_range_grid(path)
    pts = grid[np.isfinite(grid).all(axis=2)]
    # the scanner looks along -z: a 2.5D mesh over the xy plane, seen from +z
    mesh = delaunay_25d(
        pts, plane="xy", max_edge=0.002, viewpoint=np.array([0.0, 0.0, 1.0]), max_view_angle=85
    )
    reference = organised_grid_mesh(grid, max_edge=0.002)
    assert mesh.meta["n_points"] == 40256
    assert abs(mesh.n_faces / reference.n_faces - 1.0) < 0.05
    assert mesh.meta["removed_max_edge"] > 0 and mesh.meta["removed_view_angle"] > 0
    assert (mesh.face_normals()[:, 2] > 0).all()


@given(
    coords=st.lists(
        st.tuples(st.integers(-3, 3), st.integers(-3, 3), st.integers(-3, 3)),
        min_size=0,
        max_size=25,
    ),
    plane=st.sampled_from(["xy", "fit"]),
)
def test_small_degenerate_sets_give_a_mesh_or_a_clear_error(
    coords: list[tuple[int, int, int]], plane: str
) -> None:
    pts = np.array(coords, dtype=np.float64).reshape(-1, 3)
    try:
        mesh = delaunay_25d(pts, plane=plane)  # type: ignore[arg-type]
    except (TooFewPointsError, DegenerateGeometryError):
        return
    assert mesh.n_faces >= 1
    assert (mesh.face_areas() > 0).all()
    n_unique = len(np.unique(mesh.vertices, axis=0))
    assert n_unique == mesh.n_vertices
