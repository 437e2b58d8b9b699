"""Down-sampling: Open3D agreement for voxels, seed 001 grid mode, random and even spacing."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree

from meshwright.cloud.downsample import (
    farthest_point_downsample,
    grid_downsample,
    random_downsample,
    voxel_downsample,
)
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.synth import default_scene


@pytest.fixture(scope="module")
def scene_cloud() -> PointCloud:
    return default_scene().sample_surface(20_000, seed=4)


def _sorted_rows(a: np.ndarray) -> np.ndarray:
    return a[np.lexsort(a.T[::-1])]


@pytest.mark.parametrize("voxel", [0.005, 0.02, 0.1])
def test_voxel_matches_open3d(scene_cloud: PointCloud, voxel: float) -> None:
    ours, where = voxel_downsample(scene_cloud, voxel)
    ref = scene_cloud.to_open3d().voxel_down_sample(voxel)
    assert len(ours) == len(ref.points)
    order_ours = np.lexsort(ours.points.T[::-1])
    ref_pts = np.asarray(ref.points)
    order_ref = np.lexsort(ref_pts.T[::-1])
    np.testing.assert_allclose(ours.points[order_ours], ref_pts[order_ref], rtol=0, atol=1e-9)
    assert ours.normals is not None and ours.colors is not None
    # Open3D leaves the mean normal unnormalised; ours is re-normalised
    ref_n = np.asarray(ref.normals)[order_ref]
    ref_n = ref_n / np.linalg.norm(ref_n, axis=1)[:, None]
    np.testing.assert_allclose(ours.normals[order_ours], ref_n, rtol=0, atol=1e-9)
    ref_rgb = np.asarray(ref.colors)[order_ref] * 255.0
    assert np.abs(ours.colors[order_ours].astype(float) - ref_rgb).max() <= 0.5 + 1e-9
    # every input point maps to the centroid of its group
    assert where.shape == (len(scene_cloud),) and where.max() == len(ours) - 1
    for j in (0, len(ours) // 2, len(ours) - 1):
        np.testing.assert_allclose(
            ours.points[j], scene_cloud.points[where == j].mean(axis=0), atol=1e-12
        )


def test_voxel_attributes_follow(scene_cloud: PointCloud) -> None:
    cloud = scene_cloud.with_attribute("intensity", scene_cloud.points[:, 2] * 10.0)
    out, where = voxel_downsample(cloud, 0.05)
    j = int(where[123])
    members = np.flatnonzero(where == j)
    assert out.attributes["intensity"][j] == pytest.approx(
        cloud.attributes["intensity"][members].mean(), abs=1e-12
    )
    # integer labels: the first (lowest-index) member's value
    assert out.attributes["part"][j] == cloud.attributes["part"][members[0]]
    assert out.attributes["part"].dtype == np.int64
    assert out.normals is not None
    assert np.allclose(np.linalg.norm(out.normals, axis=1), 1.0)
    assert out.unit == "m"


def test_voxel_invariant_under_translation_by_voxels(scene_cloud: PointCloud) -> None:
    # the grid is anchored at the cloud's minimum: any translation leaves the groups unchanged
    shift = RigidTransform(np.eye(3), np.array([0.123, -4.56, 7.0]))
    a, wa = voxel_downsample(scene_cloud, 0.02)
    b, wb = voxel_downsample(scene_cloud.transformed(shift), 0.02)
    assert len(a) == len(b)
    assert np.mean(wa == wb) > 0.999  # floor() at exact bounds may move a few points
    matched = np.flatnonzero(np.bincount(wa[wa != wb], minlength=len(a)) == 0)
    np.testing.assert_allclose(b.points[matched] - shift.t, a.points[matched], atol=1e-9)


def test_grid_seed_mode_brute_force() -> None:
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 1, (2_000, 3))
    cloud = PointCloud(pts, colors=rng.integers(0, 256, (2_000, 3)).astype(np.uint8))
    out, keep = grid_downsample(cloud, 0.1)
    cells = np.floor(pts[:, :2] / 0.1).astype(int)
    expected = []
    for cell in {tuple(c) for c in cells}:
        members = np.flatnonzero((cells == cell).all(axis=1))
        mean_z = pts[members, 2].mean()
        expected.append(members[np.argmin(np.abs(pts[members, 2] - mean_z))])
    assert keep.tolist() == sorted(expected)
    np.testing.assert_array_equal(out.points, pts[keep])
    assert out.colors is not None and cloud.colors is not None
    np.testing.assert_array_equal(out.colors, cloud.colors[keep])


def test_grid_xyz_nearest_cell_centre() -> None:
    rng = np.random.default_rng(6)
    pts = rng.uniform(-1, 1, (3_000, 3))
    _, keep = grid_downsample(PointCloud(pts), 0.25, axes="xyz")
    cells = np.floor(pts / 0.25).astype(int)
    assert len(keep) == len({tuple(c) for c in cells})
    for i in keep[:40]:
        members = np.flatnonzero((cells == cells[i]).all(axis=1))
        centre = (cells[i] + 0.5) * 0.25
        assert i == members[np.argmin(np.linalg.norm(pts[members] - centre, axis=1))]


def test_grid_keeps_one_point_per_column_on_a_height_field(scene_cloud: PointCloud) -> None:
    out, _ = grid_downsample(scene_cloud, 0.02)
    cells = np.floor(out.points[:, :2] / 0.02).astype(int)
    assert len({tuple(c) for c in cells}) == len(out)
    assert 0.1 * len(scene_cloud) < len(out) < len(scene_cloud)


def test_random(scene_cloud: PointCloud) -> None:
    a, ia = random_downsample(scene_cloud, 500, seed=3)
    _, ib = random_downsample(scene_cloud, 500, seed=3)
    np.testing.assert_array_equal(ia, ib)
    assert len(np.unique(ia)) == 500 and np.all(np.diff(ia) > 0)
    assert a.normals is not None and scene_cloud.normals is not None
    np.testing.assert_array_equal(a.normals, scene_cloud.normals[ia])
    assert len(random_downsample(scene_cloud, fraction=0.25)[0]) == 5_000
    assert len(random_downsample(scene_cloud, 10**9)[0]) == len(scene_cloud)
    assert len(random_downsample(scene_cloud, 0)[0]) == 0


def test_farthest_point_matches_open3d_and_spreads(scene_cloud: PointCloud) -> None:
    sub = scene_cloud.select(np.arange(5_000))
    out, idx = farthest_point_downsample(sub, 300)
    ref = np.asarray(sub.to_open3d().farthest_point_down_sample(300).points)
    np.testing.assert_array_equal(_sorted_rows(out.points), _sorted_rows(ref))
    assert len(np.unique(idx)) == 300 and idx[0] == 0
    # even spacing: nearest-neighbour spacing spread far tighter than a random subset's
    rand, _ = random_downsample(sub, 300, seed=1)
    fps_nn = cKDTree(out.points).query(out.points, k=2)[0][:, 1]
    rnd_nn = cKDTree(rand.points).query(rand.points, k=2)[0][:, 1]
    assert fps_nn.min() > 3 * rnd_nn.min()
    assert fps_nn.std() / fps_nn.mean() < rnd_nn.std() / rnd_nn.mean()


def test_downsample_inputs_unchanged_and_empty(scene_cloud: PointCloud) -> None:
    before = scene_cloud.points.copy()
    voxel_downsample(scene_cloud, 0.01)
    grid_downsample(scene_cloud, 0.01)
    np.testing.assert_array_equal(scene_cloud.points, before)
    empty = PointCloud(np.zeros((0, 3)))
    assert len(voxel_downsample(empty, 1.0)[0]) == 0
    assert len(grid_downsample(empty, 1.0)[0]) == 0
    assert len(random_downsample(empty, 5)[0]) == 0
    same = PointCloud(np.ones((10, 3)))
    assert len(voxel_downsample(same, 0.1)[0]) == 1
    assert len(grid_downsample(same, 0.1)[0]) == 1
    assert len(farthest_point_downsample(same, 3)[0]) == 3


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf"), "x"])
def test_bad_voxel(scene_cloud: PointCloud, bad: object) -> None:
    with pytest.raises(ValidationError, match="`voxel`"):
        voxel_downsample(scene_cloud, bad)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="`spacing`"):
        grid_downsample(scene_cloud, bad)  # type: ignore[arg-type]


def test_bad_counts(scene_cloud: PointCloud) -> None:
    with pytest.raises(ValidationError, match="exactly one"):
        random_downsample(scene_cloud)
    with pytest.raises(ValidationError, match="`fraction`"):
        random_downsample(scene_cloud, fraction=1.5)
    with pytest.raises(ValidationError, match="`n`"):
        random_downsample(scene_cloud, -3)
    with pytest.raises(ValidationError, match="`n`"):
        farthest_point_downsample(scene_cloud, 0)
    with pytest.raises(ValidationError, match="`start`"):
        farthest_point_downsample(scene_cloud, 5, start=len(scene_cloud))
    with pytest.raises(ValidationError, match="empty"):
        farthest_point_downsample(PointCloud(np.zeros((0, 3))), 5)
    with pytest.raises(ValidationError, match="too small"):
        voxel_downsample(PointCloud(np.array([[0.0, 0, 0], [1e6, 0, 0]])), 1e-6)
    with pytest.raises(ValidationError, match="`axes`"):
        grid_downsample(scene_cloud, 0.1, axes="yz")  # type: ignore[arg-type]
    assert o3d is not None


def test_dense_numba_labels_equal_the_numpy_labels(scene_cloud: PointCloud) -> None:
    from meshwright.cloud.downsample import _cell_labels, _dense_voxel_labels

    p = scene_cloud.points
    v = 0.05
    origin = p.min(axis=0) - v / 2
    dims = np.floor((p.max(axis=0) - origin) / v).astype(np.int64) + 1
    groups, label, sizes = _dense_voxel_labels(p, origin, v, dims)
    ref_groups, ref_label = _cell_labels(np.floor((p - origin) / v).astype(np.int64), dims)
    assert groups == ref_groups
    np.testing.assert_array_equal(label, ref_label)
    np.testing.assert_array_equal(sizes, np.bincount(ref_label))
