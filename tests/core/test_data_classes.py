"""PointCloud, Mesh and transforms: validation, immutability, conversions."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core import (
    Mesh,
    MeshwrightError,
    PointCloud,
    RigidTransform,
    SimilarityTransform,
    ValidationError,
)


def test_pointcloud_fixes_dtypes_and_is_frozen() -> None:
    pts = np.arange(12, dtype=np.float32).reshape(4, 3)
    pc = PointCloud(pts, colors=np.full((4, 3), 200), unit="mm")
    assert pc.points.dtype == np.float64 and pc.colors is not None and pc.colors.dtype == np.uint8
    with pytest.raises(ValueError, match="read-only"):
        pc.points[0, 0] = 5.0
    pts[0, 0] = 99.0  # the caller's array stays writable
    with pytest.raises(AttributeError):
        pc.unit = "m"  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"points": np.zeros((3, 2))}, r"\(\*, 3\)"),
        ({"points": [[0, 0, np.nan]]}, "non-finite"),
        ({"points": np.zeros((2, 3)), "colors": np.full((2, 3), 300)}, r"\[0, 255\]"),
        ({"points": np.zeros((2, 3)), "normals": np.zeros((3, 3))}, "normals"),
        (
            {"points": np.zeros((2, 3)), "attributes": {"covariance": np.zeros((2, 3))}},
            "covariance",
        ),
        (
            {"points": np.zeros((2, 3)), "attributes": {"timestamp": np.zeros(5)}},
            "first dimension 2",
        ),
    ],
)
def test_pointcloud_validation(kwargs, match) -> None:
    with pytest.raises(ValidationError, match=match):
        PointCloud(**kwargs)


def test_pointcloud_4d_and_covariance_attributes_follow_transforms() -> None:
    rng = np.random.default_rng(0)
    n = 50
    cov = np.einsum("nij,nkj->nik", A := rng.normal(size=(n, 3, 3)), A)
    pc = PointCloud(
        rng.normal(size=(n, 3)),
        normals=np.tile([0.0, 0.0, 1.0], (n, 1)),
        attributes={
            "covariance": cov,
            "timestamp": np.arange(n) * 0.04,
            "track_id": np.arange(n) % 5,
        },
    )
    T = SimilarityTransform(2.0, RigidTransform.from_euler("xyz", [0.3, -0.2, 1.0]).R, [1, 2, 3])
    moved = pc.transformed(T)
    assert np.allclose(moved.points, T.apply(pc.points))
    sR = 2.0 * T.R
    assert np.allclose(moved.attributes["covariance"][7], sR @ cov[7] @ sR.T)
    assert np.allclose(np.linalg.norm(moved.normals, axis=1), 1.0)
    assert np.array_equal(moved.attributes["timestamp"], pc.attributes["timestamp"])
    sub = pc.select(pc.attributes["track_id"] == 2)
    assert len(sub) == 10 and set(sub.attributes["track_id"]) == {2}


def test_pointcloud_concatenate_and_empty() -> None:
    a = PointCloud(np.zeros((2, 3)), colors=np.zeros((2, 3)))
    b = PointCloud(np.ones((3, 3)))
    c = PointCloud.concatenate([a, b])
    assert len(c) == 5 and c.colors is None
    empty = PointCloud(np.zeros((0, 3)))
    assert empty.is_empty
    with pytest.raises(ValidationError, match="empty"):
        empty.bounds()


def test_pointcloud_open3d_roundtrip() -> None:
    pytest.importorskip("open3d", reason="open3d needs the system library libusb-1.0-0")
    rng = np.random.default_rng(1)
    pc = PointCloud(
        rng.normal(size=(100, 3)),
        colors=rng.integers(0, 256, (100, 3)),
        normals=rng.normal(size=(100, 3)),
    )
    back = PointCloud.from_open3d(pc.to_open3d())
    assert np.array_equal(back.points, pc.points)
    assert np.array_equal(back.colors, pc.colors)


def cube_mesh() -> Mesh:
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    f = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ]
    )
    return Mesh(v, f)


def test_mesh_geometry_and_trimesh_roundtrip() -> None:
    mesh = cube_mesh()
    assert mesh.area() == pytest.approx(6.0)
    tm = mesh.to_trimesh()
    assert tm.is_watertight and tm.volume == pytest.approx(1.0)
    back = Mesh.from_trimesh(tm)
    assert np.array_equal(back.faces, mesh.faces)
    assert np.allclose(np.linalg.norm(mesh.computed_vertex_normals(), axis=1), 1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"faces": [[0, 1, 8]]}, "index vertices 0..7"),
        ({"faces": [[0, 1, -1]]}, "index vertices"),
        ({"faces": [[0.5, 1, 2]]}, "integers"),
        ({"texture": np.zeros((4, 4, 3))}, "uvs"),
        ({"uvs": np.zeros((1, 3, 2)), "faces": [[0, 1, 2], [1, 2, 3]]}, "uvs"),
    ],
)
def test_mesh_validation(kwargs, match) -> None:
    base = {"vertices": cube_mesh().vertices, "faces": [[0, 1, 2]]}
    with pytest.raises(ValidationError, match=match):
        Mesh(**{**base, **kwargs})


def test_transforms_compose_invert_apply() -> None:
    rng = np.random.default_rng(2)
    A = RigidTransform.from_rotvec(rng.normal(size=3), rng.normal(size=3))
    B = RigidTransform.from_quaternion(
        (q := rng.normal(size=4)) / np.linalg.norm(q), rng.normal(size=3)
    )
    X = rng.normal(size=(20, 3))
    assert np.allclose((A @ B).apply(X), A.apply(B.apply(X)))
    assert np.allclose(A.inverse().apply(A.apply(X)), X)
    assert np.allclose(RigidTransform.from_matrix(A.as_matrix()).as_matrix(), A.as_matrix())
    back = RigidTransform.from_quaternion(B.as_quaternion(), B.t)
    assert np.allclose(back.R, B.R)
    S = SimilarityTransform(0.5, A.R, A.t)
    assert np.allclose((S @ B).apply(X), S.apply(B.apply(X)))
    assert np.allclose(S.inverse().apply(S.apply(X)), X)
    assert np.allclose(SimilarityTransform.from_matrix(S.as_matrix()).as_matrix(), S.as_matrix())


def test_transform_validation_errors_are_meshwright_errors() -> None:
    with pytest.raises(MeshwrightError, match="rotation"):
        RigidTransform(np.ones((3, 3)))
    with pytest.raises(MeshwrightError, match="last row"):
        RigidTransform.from_matrix(np.ones((4, 4)))
    with pytest.raises(MeshwrightError, match="unit norm"):
        RigidTransform.from_quaternion([0, 0, 0, 2.0])
    with pytest.raises(MeshwrightError, match=r"s"):
        SimilarityTransform(-1.0)
