"""Explosion segmentation and RANSAC planes against planted ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.cloud.segmentation import explode, segment_plane_ransac, segment_planes
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform


def _blobs(seed: int = 0) -> tuple[PointCloud, np.ndarray]:
    """Three blobs (300, 200, 100 points, 10 cm wide) 2 m apart + 5 tiny noise clusters."""
    rng = np.random.default_rng(seed)
    parts, truth = [], []
    for i, (size, centre) in enumerate([(200, (0, 0, 0)), (300, (2, 0, 0)), (100, (0, 2, 0))]):
        parts.append(rng.uniform(-0.05, 0.05, (size, 3)) + centre)
        truth.append(np.full(size, i))
    for j in range(5):
        parts.append(rng.normal(0, 0.002, (3, 3)) + np.array([5.0 + j, 5.0, 5.0]))
        truth.append(np.full(3, -1))
    order = rng.permutation(sum(len(p) for p in parts))
    return PointCloud(np.concatenate(parts)[order]), np.concatenate(truth)[order]


def test_explode_recovers_planted_clusters_exactly() -> None:
    cloud, truth = _blobs()
    labels = explode(cloud, 0.05, min_size=10)
    assert labels.dtype == np.int64 and labels.shape == (len(cloud),)
    assert np.array_equal(labels == -1, truth == -1)
    # ordered by size: planted 1 (300) -> 0, planted 0 (200) -> 1, planted 2 (100) -> 2
    mapping = {1: 0, 0: 1, 2: 2, -1: -1}
    assert np.array_equal(labels, np.vectorize(mapping.get)(truth))


def test_explode_is_invariant_to_rigid_motion_and_keeps_small_when_asked() -> None:
    cloud, _ = _blobs(1)
    moved = cloud.transformed(RigidTransform.from_rotvec([1.0, 2.0, -0.5], [100.0, -3.0, 8.0]))
    assert np.array_equal(explode(cloud, 0.05, min_size=10), explode(moved, 0.05, min_size=10))
    labels = explode(cloud, 0.05)
    assert labels.max() == 7 and labels.min() == 0


def test_explode_bad_input() -> None:
    assert explode(PointCloud(np.zeros((0, 3))), 1.0).shape == (0,)
    assert explode(PointCloud(np.ones((4, 3))), 1.0).tolist() == [0, 0, 0, 0]
    with pytest.raises(ValidationError, match="`distance`"):
        explode(PointCloud(np.ones((4, 3))), 0.0)
    with pytest.raises(ValidationError, match="`min_size`"):
        explode(PointCloud(np.ones((4, 3))), 1.0, min_size=0)


def _planted_plane(
    seed: int = 0, noise: float = 0.002
) -> tuple[PointCloud, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    normal = np.array([0.2, -0.3, 0.9])
    normal /= np.linalg.norm(normal)
    u = np.cross(normal, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    uv = rng.uniform(-1, 1, (3000, 2))
    on = uv[:, :1] * u + uv[:, 1:] * v + 0.5 * normal + rng.normal(0, noise, (3000, 1)) * normal
    off = rng.uniform(-1, 1, (1500, 3))
    off = off[np.abs(off @ normal - 0.5) > 0.05]
    pts = np.r_[on, off]
    truth = np.r_[np.ones(len(on), bool), np.zeros(len(off), bool)]
    return PointCloud(pts), np.r_[normal, -0.5], truth


def test_ransac_finds_planted_plane() -> None:
    cloud, plane, truth = _planted_plane()
    found = segment_plane_ransac(cloud, 0.01, iterations=500, seed=3)
    if found.plane @ plane < 0:
        plane = -plane
    assert np.degrees(np.arccos(min(1.0, found.plane[:3] @ plane[:3]))) < 0.2
    assert abs(found.plane[3] - plane[3]) < 1e-3
    tp = np.count_nonzero(found.inliers & truth)
    precision, recall = tp / found.inliers.sum(), tp / truth.sum()
    assert precision == 1.0 and recall > 0.999
    assert found.rms == pytest.approx(0.002, rel=0.1)
    assert found.plane[2] >= 0 and np.isclose(np.linalg.norm(found.plane[:3]), 1.0)
    again = segment_plane_ransac(cloud, 0.01, iterations=500, seed=3)
    assert np.array_equal(again.plane, found.plane)


def test_segment_planes_floor_and_wall() -> None:
    rng = np.random.default_rng(7)
    floor = np.c_[rng.uniform(0, 2, (2000, 2)), rng.normal(0, 0.001, 2000)]
    wall = np.c_[rng.normal(0, 0.001, 1000), rng.uniform(0, 2, 1000), rng.uniform(0.1, 1, 1000)]
    blob = rng.normal(0, 0.05, (300, 3)) + np.array([1.0, 1.0, 0.5])
    cloud = PointCloud(np.r_[floor, wall, blob])
    found = segment_planes(cloud, 0.005, max_planes=3, min_inliers=200, seed=1)
    assert len(found.planes) == 2
    assert np.allclose(np.abs(found.planes[0][:3]), [0, 0, 1], atol=1e-2)
    assert np.allclose(np.abs(found.planes[1][:3]), [1, 0, 0], atol=1e-2)
    assert np.count_nonzero(found.labels[:2000] == 0) >= 1995
    assert np.count_nonzero(found.labels[2000:3000] == 1) >= 995
    assert np.count_nonzero(found.labels[3000:] >= 0) < 30
    assert all(r < 0.0015 for r in found.rms)


def test_ransac_bad_input() -> None:
    with pytest.raises(TooFewPointsError, match="at least 3"):
        segment_plane_ransac(PointCloud(np.zeros((2, 3))), 0.1)
    with pytest.raises(DegenerateGeometryError, match="collinear or identical"):
        segment_plane_ransac(PointCloud(np.ones((20, 3))), 0.1)
    line = np.c_[np.arange(20.0), np.zeros(20), np.zeros(20)]
    with pytest.raises(DegenerateGeometryError):
        segment_plane_ransac(PointCloud(line), 0.1)
    with pytest.raises(ValidationError, match="`threshold`"):
        segment_plane_ransac(PointCloud(line), float("nan"))
    with pytest.raises(ValidationError, match="`iterations`"):
        segment_plane_ransac(PointCloud(line), 0.1, iterations=0)
    empty = segment_planes(PointCloud(np.zeros((0, 3))), 0.1)
    assert empty.labels.shape == (0,) and empty.planes == []
