"""Outlier removal: precision and recall against outliers planted around a synthetic surface."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from meshwright.cloud.outliers import remove_isolated, remove_radius, remove_statistical
from meshwright.core.errors import MeshwrightError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.synth import default_scene

N_SURFACE = 20_000
N_OUTLIERS = 1_000


@pytest.fixture(scope="module")
def noisy() -> tuple[PointCloud, np.ndarray, np.ndarray]:
    """Surface sample (mean spacing ~4 mm) plus 5 % uniform outliers in the padded bbox.

    Returns the cloud, the planted-outlier truth and the planted outliers that are farther
    than 1 cm from every surface point (those nearer cannot be told from the surface).
    """
    surface = default_scene().sample_surface(N_SURFACE, seed=1)
    rng = np.random.default_rng(3)
    lo, hi = surface.bounds()
    lo, hi = lo - 0.1, hi + np.array([0.1, 0.1, 0.2])
    planted = rng.uniform(lo, hi, (N_OUTLIERS, 3))
    assert surface.colors is not None
    cloud = PointCloud(
        np.vstack([surface.points, planted]),
        colors=np.vstack([surface.colors, np.full((N_OUTLIERS, 3), 255, np.uint8)]),
        attributes={"part": np.r_[surface.attributes["part"], np.full(N_OUTLIERS, -1)]},
        unit="m",
    )
    truth = np.r_[np.zeros(N_SURFACE, bool), np.ones(N_OUTLIERS, bool)]
    far, _ = cKDTree(surface.points).query(planted)
    detectable = truth.copy()
    detectable[N_SURFACE:] = far > 0.01
    return cloud, truth, detectable


def _scores(mask: np.ndarray, truth: np.ndarray, detectable: np.ndarray) -> tuple[float, float]:
    removed = ~mask
    precision = (removed & truth).sum() / max(int(removed.sum()), 1)
    recall = (removed & detectable).sum() / detectable.sum()
    return float(precision), float(recall)


@pytest.mark.parametrize(
    ("method", "min_precision", "min_recall"),
    [
        # measured: statistical mean/std k 20, ratio 2: precision 1.00, recall 0.84
        (lambda c: remove_statistical(c, k=20, std_ratio=2.0), 0.99, 0.8),
        # measured: robust k 8, ratio 4: precision 0.98, recall 0.98
        (lambda c: remove_statistical(c, k=8, std_ratio=4.0, robust=True), 0.95, 0.95),
        # measured: radius 1.5 cm, 4 neighbours: precision 0.92, recall 0.98
        (lambda c: remove_radius(c, 0.015, min_neighbors=4), 0.9, 0.95),
        # measured: seed 000 nearest-neighbour threshold 1.2 cm: precision 0.98, recall 0.98
        (lambda c: remove_isolated(c, 0.012), 0.95, 0.95),
    ],
    ids=["statistical", "statistical-robust", "radius", "isolated"],
)
def test_precision_and_recall(noisy, method, min_precision, min_recall) -> None:
    cloud, truth, detectable = noisy
    kept, mask = method(cloud)
    precision, recall = _scores(mask, truth, detectable)
    assert precision > min_precision
    assert recall > min_recall
    assert mask.dtype == bool and mask.shape == (len(cloud),)
    assert len(kept) == int(mask.sum())
    # colours and attributes follow the points
    np.testing.assert_array_equal(kept.points, cloud.points[mask])
    np.testing.assert_array_equal(kept.colors, cloud.colors[mask])
    np.testing.assert_array_equal(kept.attributes["part"], cloud.attributes["part"][mask])


def test_robust_beats_plain_statistical(noisy) -> None:
    cloud, truth, detectable = noisy
    _, plain = remove_statistical(cloud, k=8, std_ratio=2.0)
    _, robust = remove_statistical(cloud, k=8, std_ratio=4.0, robust=True)
    assert _scores(robust, truth, detectable)[1] > _scores(plain, truth, detectable)[1]


def test_statistical_matches_brute_force() -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(300, 3))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    mean_d = np.sort(d, axis=1)[:, 1:6].mean(axis=1)
    expected = mean_d <= mean_d.mean() + 1.0 * mean_d.std(ddof=1)
    _, mask = remove_statistical(PointCloud(pts), k=5, std_ratio=1.0)
    np.testing.assert_array_equal(mask, expected)
    counts = (d <= 0.5).sum(axis=1) - 1
    _, mask = remove_radius(PointCloud(pts), 0.5, min_neighbors=3)
    np.testing.assert_array_equal(mask, counts >= 3)
    _, mask = remove_isolated(PointCloud(pts), 0.3, k=2)
    np.testing.assert_array_equal(mask, np.sort(d, axis=1)[:, 2] <= 0.3)


def test_invariant_under_rigid_motion(noisy) -> None:
    cloud, _, _ = noisy
    T = RigidTransform.from_rotvec([0.3, -1.1, 2.0], [5.0, -2.0, 1.0])
    moved = cloud.transformed(T)
    for fn in (
        lambda c: remove_statistical(c, k=8, std_ratio=2.0),
        lambda c: remove_radius(c, 0.015),
        lambda c: remove_isolated(c, 0.012),
    ):
        a, b = fn(cloud)[1], fn(moved)[1]
        # a handful of points sit on a threshold and may flip by rounding
        assert np.count_nonzero(a != b) <= 3


def test_inputs_not_mutated_and_empty() -> None:
    pts = np.random.default_rng(1).normal(size=(50, 3))
    cloud = PointCloud(pts)
    remove_statistical(cloud, k=5)
    np.testing.assert_array_equal(cloud.points, pts)
    empty = PointCloud(np.zeros((0, 3)))
    for kept, mask in (
        remove_statistical(empty),
        remove_radius(empty, 1.0),
        remove_isolated(empty, 1.0),
    ):
        assert len(kept) == 0 and mask.shape == (0,)


def test_bad_input() -> None:
    cloud = PointCloud(np.random.default_rng(1).normal(size=(5, 3)))
    with pytest.raises(TooFewPointsError, match="at least 21 points"):
        remove_statistical(cloud, k=20)
    with pytest.raises(ValidationError, match="`radius`"):
        remove_radius(cloud, 0.0)
    with pytest.raises(ValidationError, match="`max_distance`"):
        remove_isolated(cloud, -1.0)
    with pytest.raises(ValidationError, match="`k`"):
        remove_isolated(cloud, 1.0, k=0)
    with pytest.raises(ValidationError, match="`min_neighbors`"):
        remove_radius(cloud, 1.0, min_neighbors=1.5)  # type: ignore[arg-type]
    with pytest.raises(MeshwrightError, match="non-finite"):
        PointCloud(np.array([[0.0, np.nan, 0.0]]))
    with pytest.raises(ValidationError, match="PointCloud"):
        remove_statistical(np.zeros((10, 3)))  # type: ignore[arg-type]


def test_identical_points_are_inliers() -> None:
    cloud = PointCloud(np.ones((30, 3)))
    assert remove_statistical(cloud, k=5)[1].all()
    assert remove_radius(cloud, 1e-6)[1].all()
    assert remove_isolated(cloud, 1e-9)[1].all()


def test_same_decisions_as_open3d() -> None:
    import open3d as o3d  # noqa: F401  (to_open3d imports it)

    pts = np.random.default_rng(4).random((3_000, 3))
    cloud = PointCloud(pts)
    o = cloud.to_open3d()
    ref = np.zeros(len(pts), bool)
    ref[o.remove_radius_outlier(4, 0.08)[1]] = True
    np.testing.assert_array_equal(remove_radius(cloud, 0.08, min_neighbors=4)[1], ref)
    # Open3D counts the point itself among its k neighbours: its k + 1 is our k
    ref = np.zeros(len(pts), bool)
    ref[o.remove_statistical_outlier(9, 1.0)[1]] = True
    np.testing.assert_array_equal(remove_statistical(cloud, k=8, std_ratio=1.0)[1], ref)
