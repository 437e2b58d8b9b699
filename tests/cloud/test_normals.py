"""PCA normals, curvature and orientation against analytic ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.cloud.normals import (
    estimate_normals,
    orient_normals_consistent,
    orient_normals_towards,
)
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.synth.scene import plane_scene, sphere_scene


def _nrm(cloud: PointCloud) -> np.ndarray:
    assert cloud.normals is not None
    return cloud.normals


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = (
        np.abs(np.einsum("ij,ij->i", a, b)) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    )
    return np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))


def _sphere(n: int = 4000, seed: int = 0) -> PointCloud:
    return sphere_scene(1.0).sample_surface(n, seed=seed)


def test_sphere_normals_match_analytic() -> None:
    truth = _sphere()
    est = estimate_normals(truth.replace(normals=None), k=20)
    err = _angle_deg(_nrm(est), truth.points)  # sphere at the origin: normal = position
    assert np.median(err) < 1.0
    assert err.max() < 5.0
    assert np.allclose(np.linalg.norm(_nrm(est), axis=1), 1.0)
    curv = est.attributes["curvature"]
    assert curv.shape == (len(truth),) and curv.dtype == np.float64
    assert 0 < np.median(curv) < 0.01


def test_plane_normals_and_zero_curvature_radius_mode() -> None:
    truth = plane_scene(1.0).sample_surface(3000, seed=1)
    est = estimate_normals(truth.replace(normals=None), k=30, radius=0.1)
    assert _angle_deg(_nrm(est), np.tile([0.0, 0.0, 1.0], (len(truth), 1))).max() < 1e-6
    assert np.nanmax(est.attributes["curvature"]) < 1e-12


def test_noisy_plane_against_open3d() -> None:
    o3d = pytest.importorskip("open3d")
    rng = np.random.default_rng(2)
    pts = np.c_[rng.uniform(-1, 1, (5000, 2)), rng.normal(0, 0.002, 5000)]
    ours = _nrm(estimate_normals(PointCloud(pts), k=20))
    pcd = PointCloud(pts).to_open3d()
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(20))
    theirs = np.asarray(pcd.normals)
    assert np.percentile(_angle_deg(ours, theirs), 99) < 1e-6


def test_radius_mode_reports_isolated_points() -> None:
    rng = np.random.default_rng(3)
    pts = np.r_[np.c_[rng.uniform(size=(500, 2)), np.zeros(500)], [[10.0, 10.0, 10.0]]]
    est = estimate_normals(PointCloud(pts), k=10, radius=0.2)
    assert np.isnan(est.attributes["curvature"][-1])
    assert np.count_nonzero(np.isnan(est.attributes["curvature"])) == 1
    assert est.meta["normals_degenerate"] == 1
    assert np.all(np.isfinite(_nrm(est)))


def test_too_small_radius_gives_flagged_nan_free_normals() -> None:
    truth = plane_scene(1.0).sample_surface(2000, seed=7)
    est = estimate_normals(truth.replace(normals=None), k=10, radius=1e-9)
    valid = est.attributes["normal_valid"]
    assert valid.dtype == np.uint8 and not valid.any()
    assert est.meta["normals_degenerate"] == 2000
    assert np.all(np.isfinite(_nrm(est))) and np.allclose(_nrm(est), [0.0, 0.0, 1.0])
    assert np.all(np.isnan(est.attributes["curvature"]))


def test_degenerate_points_take_the_nearest_valid_normal() -> None:
    # a tilted plane patch plus two far points, each alone within the radius
    rng = np.random.default_rng(8)
    xy = rng.uniform(0, 1, (800, 2))
    plane = np.c_[xy, 0.5 * xy[:, 0]]  # normal ~ (-0.447, 0, 0.894)
    pts = np.r_[plane, [[0.2, 0.2, 3.0], [0.9, 0.1, -3.0]]]
    est = estimate_normals(PointCloud(pts), k=10, radius=0.2)
    valid = est.attributes["normal_valid"].astype(bool)
    assert valid[:800].all() and not valid[800:].any()
    truth = np.array([-0.5, 0.0, 1.0]) / np.sqrt(1.25)
    assert _angle_deg(_nrm(est)[800:], np.tile(truth, (2, 1))).max() < 1e-6
    # collinear neighbourhoods are degenerate too: a line of points beside the patch
    line = np.c_[np.linspace(5, 6, 50), np.zeros(50), np.zeros(50)]
    est = estimate_normals(PointCloud(np.r_[plane, line]), k=10, radius=0.2)
    assert not est.attributes["normal_valid"][800:].any()
    assert est.attributes["normal_valid"][:800].all()


def test_subset_propagation_orients_large_clouds_like_the_full_graph() -> None:
    truth = _sphere(6000, seed=9)
    est = estimate_normals(truth.replace(normals=None), k=15)
    rng = np.random.default_rng(9)
    scrambled = est.replace(normals=_nrm(est) * rng.choice([-1.0, 1.0], len(est))[:, None])
    full = orient_normals_consistent(scrambled, k=10)
    part = orient_normals_consistent(scrambled, k=10, max_points=1500)
    for out in (full, part):
        assert np.all(np.einsum("ij,ij->i", _nrm(out), truth.points) > 0)
        assert np.all(out.attributes["orientation_component"] == 0)
    assert np.array_equal(_nrm(full), _nrm(part))
    with pytest.raises(ValidationError, match="max_points"):
        orient_normals_consistent(scrambled, max_points=10)


def test_inputs_not_mutated_and_attributes_follow() -> None:
    truth = _sphere(500)
    before = _nrm(truth).copy()
    est = estimate_normals(truth, k=10)
    assert np.array_equal(_nrm(truth), before)
    assert "curvature" not in truth.attributes
    assert np.array_equal(est.attributes["part"], truth.attributes["part"])
    assert est.colors is not None and truth.colors is not None
    assert np.array_equal(est.colors, truth.colors)


def test_orient_towards_viewpoint() -> None:
    truth = plane_scene(1.0).sample_surface(1000, seed=4)
    est = estimate_normals(truth.replace(normals=None), k=10)
    up = orient_normals_towards(est, [0.0, 0.0, 5.0])
    down = orient_normals_towards(est, (0.0, 0.0, -5.0))
    assert np.all(_nrm(up)[:, 2] > 0.99)
    assert np.all(_nrm(down)[:, 2] < -0.99)
    with pytest.raises(ValidationError, match="viewpoint"):
        orient_normals_towards(est, [0.0, 1.0])
    with pytest.raises(ValidationError, match="no normals"):
        orient_normals_towards(truth.replace(normals=None), [0.0, 0.0, 1.0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_consistent_orientation_outward_on_sphere(seed: int) -> None:
    truth = _sphere(3000, seed=seed)
    est = estimate_normals(truth.replace(normals=None), k=15)
    rng = np.random.default_rng(seed)
    scrambled = est.replace(normals=_nrm(est) * rng.choice([-1.0, 1.0], len(est))[:, None])
    out = orient_normals_consistent(scrambled, k=10)
    dots = np.einsum("ij,ij->i", _nrm(out), truth.points)
    assert np.all(dots > 0)  # outward: the root is oriented away from the centroid
    assert np.all(out.attributes["orientation_component"] == 0)


def test_consistent_orientation_is_invariant_to_rigid_motion() -> None:
    truth = _sphere(2000, seed=5)
    motion = RigidTransform.from_rotvec([0.3, -1.1, 2.0], [4.0, -2.0, 7.0])
    moved = truth.transformed(motion)
    est = orient_normals_consistent(estimate_normals(moved.replace(normals=None), k=15))
    assert np.all(np.einsum("ij,ij->i", _nrm(est), _nrm(moved)) > 0.99)


def test_consistent_orientation_per_component() -> None:
    a = _sphere(1500, seed=6)
    b = a.transformed(RigidTransform.from_rotvec([0, 0, 0], [10.0, 0, 0]))
    both = PointCloud.concatenate([a, b])
    est = orient_normals_consistent(estimate_normals(both.replace(normals=None), k=15))
    assert set(np.unique(est.attributes["orientation_component"]).tolist()) == {0, 1}
    assert np.all(np.einsum("ij,ij->i", _nrm(est), _nrm(both)) > 0.99)


@pytest.mark.parametrize(
    ("points", "error", "match"),
    [
        (np.zeros((0, 3)), TooFewPointsError, "at least 3"),
        (np.ones((2, 3)), TooFewPointsError, "at least 3"),
        (np.ones((50, 3)), DegenerateGeometryError, "identical"),
        (
            np.c_[np.arange(50.0), 2 * np.arange(50.0), np.zeros(50)],
            DegenerateGeometryError,
            "collinear",
        ),
    ],
)
def test_degenerate_input(points: np.ndarray, error: type[Exception], match: str) -> None:
    with pytest.raises(error, match=match):
        estimate_normals(PointCloud(points))


def test_bad_options() -> None:
    cloud = _sphere(100)
    with pytest.raises(ValidationError, match="`k`"):
        estimate_normals(cloud, k=2)
    with pytest.raises(ValidationError, match="`radius`"):
        estimate_normals(cloud, radius=-1.0)
    with pytest.raises(ValidationError, match="`k`"):
        orient_normals_consistent(cloud, k=True)
    with pytest.raises(ValidationError, match="non-finite"):
        PointCloud(np.array([[np.nan, 0, 0], [0, 1, 0], [1, 0, 0]]))
