"""Object mode: the object isolated from its floor, against the synthetic per-pixel labels."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.cloud.downsample import grid_downsample
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.rgbd.isolate import isolate_object
from tests.rgbd._seed_scans import is_object, merged, scan


def _scores(name: str, **kwargs: object) -> tuple[float, float, dict]:
    s = scan(name)
    cloud = grid_downsample(merged(s), 0.006, axes="xyz")[0]
    cloud = cloud.select(cloud.attributes["depth"] <= 3.0)
    truth = is_object(s, cloud)
    _, info = isolate_object(cloud, **kwargs)
    chosen = np.zeros(len(cloud), dtype=bool)
    chosen[info["index"]] = True
    tp = int((chosen & truth).sum())
    return tp / chosen.sum(), tp / truth.sum(), info


@pytest.mark.parametrize("name", ["chair", "bucket"])
def test_largest_cluster_is_the_object(name: str) -> None:
    precision, recall, info = _scores(name)
    # measured: chair 1.000 / 0.965, bucket 1.000 / 0.982 (the points within 1 cm of the
    # floor go with it)
    assert precision > 0.995
    assert recall > 0.95
    normal = np.asarray(info["plane"]["normal"])
    assert normal[2] > 0.9999  # the floor, normal towards the object (up)
    assert abs(info["plane"]["offset"]) < 0.002
    assert info["removed_plane"] > info["n_output"]
    assert info["n_output"] == len(info["index"])


def test_box_keeps_the_thesis_ranges() -> None:
    # the chair's true extent with 2 cm to spare: the thesis' x, y, z ranges
    lo, hi = np.array([-0.264, -0.264, -0.02]), np.array([0.264, 0.264, 0.935])
    precision, recall, info = _scores("chair", box=(lo, hi))
    assert precision > 0.995
    assert recall > 0.95
    assert info["removed_box"] > 0
    assert "removed_cluster" not in info


def test_largest_of_several_clusters() -> None:
    rng = np.random.default_rng(1)
    floor = np.column_stack([rng.uniform(-1, 1, (6000, 2)), rng.normal(0, 0.001, 6000)])
    cube = rng.uniform([-0.1, -0.1, 0.05], [0.1, 0.1, 0.25], (2000, 3))
    pebble = rng.uniform([0.6, 0.6, 0.05], [0.65, 0.65, 0.1], (200, 3))
    cloud = PointCloud(np.concatenate([floor, cube, pebble]))
    obj, info = isolate_object(cloud, plane_distance=0.01, cluster_distance=0.05)
    assert np.array_equal(info["index"], np.arange(6000, 8000))
    assert info["n_clusters"] == 2
    assert info["removed_cluster"] == 200
    assert info["removed_plane"] == 6000
    assert len(obj) == 2000


def test_floor_noise_below_the_plane_goes_with_it() -> None:
    rng = np.random.default_rng(2)
    floor = np.column_stack([rng.uniform(-1, 1, (5000, 2)), rng.normal(0, 0.002, 5000)])
    below = np.column_stack([rng.uniform(-1, 1, (50, 2)), np.full(50, -0.05)])
    cube = rng.uniform([-0.1, -0.1, 0.05], [0.1, 0.1, 0.25], (1000, 3))
    cloud = PointCloud(np.concatenate([floor, below, cube]))
    _, info = isolate_object(cloud, cluster_distance=0.05)
    assert np.array_equal(info["index"], np.arange(5050, 6050))
    assert info["removed_plane"] == 5050


def test_empty_cloud() -> None:
    with pytest.raises(TooFewPointsError, match="the cloud is empty: there is no object"):
        isolate_object(PointCloud(np.zeros((0, 3))))


def test_two_points() -> None:
    with pytest.raises(TooFewPointsError, match="only 2 point\\(s\\) to isolate the object"):
        isolate_object(PointCloud(np.eye(3)[:2]))


def test_only_a_floor() -> None:
    rng = np.random.default_rng(3)
    floor = np.column_stack([rng.uniform(-1, 1, (3000, 2)), rng.normal(0, 0.001, 3000)])
    with pytest.raises(TooFewPointsError, match=r"lie on the dominant plane .*no object on it"):
        isolate_object(PointCloud(floor))


def test_box_that_misses_the_object() -> None:
    rng = np.random.default_rng(4)
    floor = np.column_stack([rng.uniform(-1, 1, (3000, 2)), np.zeros(3000)])
    cube = rng.uniform([-0.1, -0.1, 0.05], [0.1, 0.1, 0.25], (500, 3))
    cloud = PointCloud(np.concatenate([floor, cube]))
    with pytest.raises(TooFewPointsError, match="the box misses the object; check its corners"):
        isolate_object(cloud, box=([2, 2, 0], [3, 3, 1]))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"box": [1, 2, 3]}, "`box` must be \\(min corner, max corner\\)"),
        ({"plane_distance": 0.0}, "plane_distance"),
        ({"cluster_distance": -1.0}, "cluster_distance"),
    ],
)
def test_bad_options(kwargs: dict, message: str) -> None:
    cloud = PointCloud(np.random.default_rng(5).uniform(size=(100, 3)))
    with pytest.raises(ValidationError, match=message):
        isolate_object(cloud, **kwargs)


def test_not_a_cloud() -> None:
    with pytest.raises(ValidationError, match="`cloud` must be a PointCloud"):
        isolate_object(np.zeros((10, 3)))  # type: ignore[arg-type]
