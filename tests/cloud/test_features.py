"""FPFH descriptors: shape, invariance under rigid motion, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.cloud.features import fpfh
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.synth.scene import default_scene


@pytest.fixture(scope="module")
def scene_cloud() -> PointCloud:
    return default_scene().sample_surface(3000, seed=0)


def test_fpfh_shape_and_histogram_sums(scene_cloud: PointCloud) -> None:
    f = fpfh(scene_cloud, radius=0.05)
    assert f.shape == (len(scene_cloud), 33) and f.dtype == np.float64
    sums = f.reshape(-1, 3, 11).sum(axis=2)
    has = sums[:, 0] > 0
    assert has.mean() > 0.95
    assert np.allclose(sums[has], 200.0)  # own SPFH (100) + weighted mean of neighbours (100)


def test_fpfh_invariant_under_rigid_motion(scene_cloud: PointCloud) -> None:
    motion = RigidTransform.from_rotvec([0.4, -0.9, 1.3], [2.0, 5.0, -1.0])
    a = fpfh(scene_cloud, radius=0.05)
    b = fpfh(scene_cloud.transformed(motion), radius=0.05)
    assert np.abs(a - b).max() < 1e-6


def test_fpfh_estimates_normals_when_missing(scene_cloud: PointCloud) -> None:
    f = fpfh(scene_cloud.replace(normals=None), radius=0.05, max_nn=50)
    assert f.shape == (len(scene_cloud), 33) and np.all(np.isfinite(f))


def test_fpfh_bad_input(scene_cloud: PointCloud) -> None:
    with pytest.raises(TooFewPointsError):
        fpfh(PointCloud(np.zeros((0, 3))), radius=1.0)
    with pytest.raises(ValidationError, match="`radius`"):
        fpfh(scene_cloud, radius=0.0)
    with pytest.raises(ValidationError, match="`max_nn`"):
        fpfh(scene_cloud, radius=0.1, max_nn=0)
