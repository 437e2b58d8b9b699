"""Transforms: scaling, normalisation (seed 001), rotation builders."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from meshwright.cloud.transforms import (
    normalize,
    rigid_from_axis_angle,
    rigid_from_euler,
    rigid_from_matrix,
    rigid_from_quaternion,
    scale,
    scale_axes_to_box,
    transform,
)
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform, SimilarityTransform
from meshwright.synth import default_scene


@pytest.fixture(scope="module")
def cloud() -> PointCloud:
    return default_scene().sample_surface(2_000, seed=5)


def test_scale_about_centre(cloud: PointCloud) -> None:
    c = np.array([0.1, -0.2, 0.3])
    out = scale(cloud, 2.5, center=c)
    np.testing.assert_allclose(out.points, c + 2.5 * (cloud.points - c), atol=1e-12)
    np.testing.assert_array_equal(out.normals, cloud.normals)
    np.testing.assert_array_equal(out.colors, cloud.colors)
    centred = scale(cloud, 0.5)
    np.testing.assert_allclose(centred.points.mean(0), cloud.points.mean(0), atol=1e-12)


@pytest.mark.parametrize("method", ["rms", "diagonal", "box"])
def test_normalize(cloud: PointCloud, method: str) -> None:
    out, T = normalize(cloud, method=method, size=2.0)  # type: ignore[arg-type]
    p = out.points
    if method == "rms":
        np.testing.assert_allclose(p.mean(0), 0.0, atol=1e-12)
        assert np.sqrt(np.mean(np.sum(p**2, axis=1))) == pytest.approx(2.0, rel=1e-12)
    elif method == "diagonal":
        np.testing.assert_allclose((p.min(0) + p.max(0)) / 2, 0.0, atol=1e-12)
        assert np.linalg.norm(p.max(0) - p.min(0)) == pytest.approx(2.0, rel=1e-12)
    else:
        np.testing.assert_allclose(p.min(0), 0.0, atol=1e-12)
        assert (p.max(0) - p.min(0)).max() == pytest.approx(2.0, rel=1e-12)
    np.testing.assert_allclose(T.apply(cloud.points), p, atol=1e-12)
    np.testing.assert_allclose(T.inverse().apply(p), cloud.points, atol=1e-12)
    assert out.unit is None and isinstance(T, SimilarityTransform)


def test_normalize_is_invariant_to_similarity(cloud: PointCloud) -> None:
    # rms normalisation removes translation and scale: a scaled, shifted copy gives the same
    shifted = cloud.transformed(SimilarityTransform(3.7, np.eye(3), np.array([4.0, -1.0, 2.0])))
    np.testing.assert_allclose(normalize(shifted)[0].points, normalize(cloud)[0].points, atol=1e-9)


def test_seed_scale_axes_to_box(cloud: PointCloud) -> None:
    out, factors, offset = scale_axes_to_box(cloud, 10.0)
    np.testing.assert_allclose(out.points.min(0), 0.0, atol=1e-12)
    np.testing.assert_allclose(out.points.max(0), 10.0, atol=1e-12)
    np.testing.assert_allclose(out.points, (cloud.points - offset) * factors, atol=1e-12)
    assert out.normals is None
    flat = PointCloud(np.c_[np.random.default_rng(0).random((10, 2)), np.zeros(10)])
    with pytest.raises(DegenerateGeometryError, match="along z"):
        scale_axes_to_box(flat)


@given(
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda a: np.linalg.norm(a) > 1e-3),
    st.floats(-360, 360),
)
def test_axis_angle_matches_scipy(axis: list[float], angle: float) -> None:
    T = rigid_from_axis_angle(axis, angle, degrees=True)
    a = np.array(axis) / np.linalg.norm(axis)
    R = Rotation.from_rotvec(a * np.deg2rad(angle)).as_matrix()
    np.testing.assert_allclose(T.R, R, atol=1e-12)


def test_rotation_builders_agree() -> None:
    q = Rotation.from_euler("zyx", [30, -20, 75], degrees=True)
    t = np.array([1.0, 2.0, 3.0])
    a = rigid_from_euler("zyx", [30, -20, 75], t, degrees=True)
    b = rigid_from_quaternion(q.as_quat(), t)
    c = rigid_from_matrix(a.as_matrix())
    d = rigid_from_axis_angle(q.as_rotvec(), float(np.linalg.norm(q.as_rotvec())), t)
    for other in (b, c, d):
        np.testing.assert_allclose(other.as_matrix(), a.as_matrix(), atol=1e-12)


def test_transform_accepts_matrix(cloud: PointCloud) -> None:
    T = RigidTransform.from_rotvec([0.1, 0.2, 0.3], [1.0, 0.0, -1.0])
    by_matrix = transform(cloud, T.as_matrix())
    by_object = transform(cloud, T)
    np.testing.assert_allclose(by_matrix.points, by_object.points, atol=1e-12)
    assert by_matrix.normals is not None and by_object.normals is not None
    np.testing.assert_allclose(by_matrix.normals, by_object.normals, atol=1e-12)
    S = np.diag([2.0, 2.0, 2.0, 1.0])
    np.testing.assert_allclose(transform(cloud, S).points, 2 * cloud.points, atol=1e-12)


def test_transforms_bad_input(cloud: PointCloud) -> None:
    with pytest.raises(ValidationError, match="`factor`"):
        scale(cloud, 0.0)
    with pytest.raises(ValidationError, match="empty"):
        normalize(PointCloud(np.zeros((0, 3))))
    with pytest.raises(DegenerateGeometryError, match="identical"):
        normalize(PointCloud(np.ones((5, 3))))
    with pytest.raises(ValidationError, match="`method`"):
        normalize(cloud, method="unit")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="`axis`"):
        rigid_from_axis_angle([0, 0, 0], 1.0)
    with pytest.raises(ValidationError, match="Euler"):
        rigid_from_euler("xq", [1, 2])
    with pytest.raises(ValidationError, match="unit norm"):
        rigid_from_quaternion([0, 0, 0, 2])
    with pytest.raises(ValidationError, match="rotation"):
        rigid_from_matrix(np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ValidationError, match="last row"):
        transform(cloud, np.ones((4, 4)))
    with pytest.raises(ValidationError, match="non-finite"):
        scale(cloud, 2.0, center=[np.nan, 0, 0])
