"""The Kinect thesis' model (``--method seed``) on synthetic scans of its chair and bucket."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.cloud.downsample import grid_downsample
from meshwright.cloud.merge import merge
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.evaluate.distances import point_to_mesh_distances
from meshwright.rgbd.seed_model import DEFAULT_VOXEL, seed_model
from meshwright.surface.delaunay import delaunay_25d
from meshwright.surface.deviation import sample_surface_points
from tests.rgbd._seed_scans import clouds, scan, true_visible_object


def _surface_error(name: str, mesh) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    truth = scan(name).scene.mesh(0.005)
    d = point_to_mesh_distances(sample_surface_points(mesh, 30000, seed=1), truth)
    return float(np.median(d)), float(np.percentile(d, 95))


def _coverage(name: str, mesh) -> float:  # type: ignore[no-untyped-def]
    """Share of the object surface the scans saw that lies within 1 cm of the mesh."""
    seen = true_visible_object(scan(name))
    seen = seen[np.random.default_rng(0).choice(len(seen), 20000, replace=False)]
    return float(np.mean(point_to_mesh_distances(seen, mesh) < 0.01))


def test_chair_single_scan_within_a_few_mm() -> None:
    s = scan("chair")
    mesh, info = seed_model(clouds(s), object_mode=True, poses=s.poses)
    median, p95 = _surface_error("chair", mesh)
    # measured 0.9 mm / 3.4 mm (Kinect sigma 3.2 mm at 1.5 m)
    assert median < 0.002
    assert p95 < 0.006
    assert info["triangles"] == mesh.n_faces > 5000
    assert mesh.vertex_colors is not None and len(mesh.vertex_colors) == mesh.n_vertices
    # the seat's purple and the backrest's yellow survive on the vertices
    assert mesh.vertex_colors.std(axis=0).max() > 20
    assert info["removed_normal_angle"] > 0
    assert _coverage("chair", mesh) > 0.8


@pytest.mark.parametrize("triangulation", ["stitched", "per_view"])
def test_bucket_three_scans_within_a_few_mm(triangulation: str) -> None:
    s = scan("bucket")
    mesh, _ = seed_model(clouds(s), object_mode=True, poses=s.poses, triangulation=triangulation)
    median, p95 = _surface_error("bucket", mesh)
    # measured: stitched 0.5 / 1.7 mm, per view 0.5 / 1.6 mm
    assert median < 0.002
    assert p95 < 0.005
    assert set(np.unique(mesh.vertex_attributes["scan"])) == {0, 1, 2}


def test_per_view_covers_what_the_single_projection_folds_away() -> None:
    s = scan("bucket")
    stitched, _ = seed_model(clouds(s), object_mode=True, poses=s.poses)
    per_view, _ = seed_model(clouds(s), object_mode=True, poses=s.poses, triangulation="per_view")
    cover_stitched, cover_view = _coverage("bucket", stitched), _coverage("bucket", per_view)
    # one base plane for three views around the bucket: its walls fold over each other and
    # their triangles go; each scan in its own image keeps them
    assert cover_view > 0.9
    assert cover_view > cover_stitched + 0.2


@pytest.mark.parametrize("name", ["chair", "bucket", "sofa"])
def test_sampled_share_near_the_thesis(name: str) -> None:
    s = scan(name)
    _, info = seed_model(clouds(s), object_mode=True, poses=s.poses)
    share = info["sampled_points"] / info["raw_points"]
    # the thesis: 17.7 %, 19.7 %, 20.3 %; here at 7 mm: 20.8 %, 20.7 %, 22.3 %
    assert 0.15 < share < 0.25, share
    assert info["voxel"] == DEFAULT_VOXEL
    assert info["raw_points"] == sum(int((f.depth > 0).sum()) for f in s.sequence.frames)
    assert set(info["stages_s"]) == {"stitch", "downsample", "noise", "isolate", "delaunay",
                                     "filter"}  # fmt: skip
    assert info["runtime_s"] >= sum(info["stages_s"].values())


def test_3d_grid_thins_the_stitched_cloud() -> None:
    s = scan("bucket")
    scans = clouds(s)
    _, per_scan = seed_model(scans, object_mode=True, poses=s.poses)
    _, in_3d = seed_model(scans, object_mode=True, poses=s.poses, grid="3d")
    expected = len(grid_downsample(merge(scans), DEFAULT_VOXEL, axes="xyz")[0])
    assert in_3d["sampled_points"] == expected
    assert (per_scan["grid"], in_3d["grid"]) == ("scan", "3d")
    # without poses the 3D grid is the only one
    _, no_poses = seed_model(scans, object_mode=True)
    assert no_poses["grid"] == "3d" and no_poses["sampled_points"] == expected
    with pytest.raises(ValidationError, match="grid='scan' needs `poses`"):
        seed_model(scans, grid="scan")


def _step_cloud() -> PointCloud:
    """A 2.5D ridge on a 1 cm grid (60 x 60): z = 0.1 m for |x| < 5 cm, else 0; its two walls
    rise 10 cm over 1 cm (84 deg from the base plane)."""
    g = np.arange(-0.3, 0.3, 0.01) + 0.005
    x, y = np.meshgrid(g, g)
    ridge = np.abs(x) < 0.05
    z = np.where(ridge, 0.1, 0.0)
    colors = np.where(ridge[..., None], [200, 30, 30], [30, 30, 200]).reshape(-1, 3)
    return PointCloud(np.column_stack([x.ravel(), y.ravel(), z.ravel()]), colors.astype(np.uint8))


def test_triangles_facing_away_are_removed() -> None:
    cloud = _step_cloud()
    opts = {"voxel": 0.001, "noise_threshold": None, "outlier_std": None, "max_edge": 1.0}
    mesh, info = seed_model([cloud], max_normal_angle_deg=80.0, **opts)  # type: ignore[arg-type]
    # independently: the full triangulation and the angle of each normal to the base plane's
    full = delaunay_25d(cloud, plane="fit")
    normal = np.asarray(full.meta["plane_normal"])
    cos = np.abs(full.face_normals() @ normal)
    steep = int((cos < np.cos(np.radians(80.0))).sum())
    assert steep == 2 * 2 * 59  # two walls, one quad each per grid row
    assert info["removed_normal_angle"] == steep
    assert info["triangles"] == full.n_faces - steep
    kept_cos = np.abs(mesh.face_normals() @ normal)
    assert kept_cos.min() > np.cos(np.radians(80.0))
    # kept: the two flat halves, each with its own colour
    assert set(map(tuple, mesh.vertex_colors)) == {(200, 30, 30), (30, 30, 200)}
    _, info_all = seed_model([cloud], max_normal_angle_deg=None, **opts)  # type: ignore[arg-type]
    assert info_all["triangles"] == full.n_faces
    assert info_all["removed_normal_angle"] == 0


def test_long_edges_are_removed() -> None:
    cloud = _step_cloud()
    far = cloud.points.copy()
    far[:, 2] = 0.0
    far[:, 0] = np.where(far[:, 0] >= 0, far[:, 0] + 0.2, far[:, 0])  # a 20 cm gap in x
    cloud = cloud.replace(points=far)
    _, info = seed_model(
        [cloud], voxel=0.001, noise_threshold=None, outlier_std=None, max_normal_angle_deg=None,
        max_edge=0.05,
    )  # fmt: skip
    assert info["removed_max_edge"] == 2 * 59


def test_bad_input() -> None:
    empty = PointCloud(np.zeros((0, 3)))
    with pytest.raises(ValidationError, match="at least one point cloud"):
        seed_model([])
    with pytest.raises(TooFewPointsError, match="the scans hold no point"):
        seed_model([empty, empty])
    with pytest.raises(ValidationError, match=r"`clouds\[0\]` must be a PointCloud"):
        seed_model([np.zeros((5, 3))])  # type: ignore[list-item]
    s = scan("chair")
    scans = clouds(s)
    with pytest.raises(TooFewPointsError, match=r"farther than the noise threshold 0\.5 m"):
        seed_model(scans, noise_threshold=0.5)
    with pytest.raises(ValidationError, match="'per_view' needs `poses`"):
        seed_model(scans, triangulation="per_view")
    with pytest.raises(ValidationError, match="holds 2 poses for 1 clouds"):
        seed_model(scans, poses=[np.eye(4), np.eye(4)])
    with pytest.raises(ValidationError, match="max_normal_angle_deg"):
        seed_model(scans, max_normal_angle_deg=200.0)
    with pytest.raises(ValidationError, match="voxel"):
        seed_model(scans, voxel=0.0)


def test_object_mode_without_an_object() -> None:
    rng = np.random.default_rng(0)
    floor = np.column_stack([rng.uniform(-1, 1, (4000, 2)), rng.normal(0, 0.001, 4000)])
    with pytest.raises(TooFewPointsError, match="no object on it"):
        seed_model([PointCloud(floor)], voxel=0.001, noise_threshold=None, object_mode=True)
