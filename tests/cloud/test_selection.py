"""Selection: box, slab, sphere and seed 000's polygon-in-view volumetric selection."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from meshwright.cloud.selection import (
    crop_box,
    crop_slab,
    crop_sphere,
    points_in_polygon,
    select_polygon_in_view,
)
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.synth import default_scene
from meshwright.synth.viewpoints import intrinsics, view_from


@pytest.fixture(scope="module")
def scene_cloud() -> PointCloud:
    return default_scene().sample_surface(5_000, seed=2)


def test_crop_box_exact(scene_cloud: PointCloud) -> None:
    lo, hi = np.array([-0.1, -0.2, 0.0]), np.array([0.3, 0.25, 0.05])
    kept, mask = crop_box(scene_cloud, lo, hi)
    p = scene_cloud.points
    expected = np.array([all(lo[i] <= q[i] <= hi[i] for i in range(3)) for q in p])
    np.testing.assert_array_equal(mask, expected)
    np.testing.assert_array_equal(kept.points, p[mask])
    assert kept.normals is not None and scene_cloud.normals is not None
    np.testing.assert_array_equal(kept.normals, scene_cloud.normals[mask])
    np.testing.assert_array_equal(kept.attributes["part"], scene_cloud.attributes["part"][mask])
    # inclusive bounds: a point exactly on the face is kept
    edge = PointCloud(np.array([[1.0, 0.5, 0.5], [1.0 + 1e-12, 0.5, 0.5]]))
    assert crop_box(edge, [0, 0, 0], [1, 1, 1])[1].tolist() == [True, False]


def test_crop_box_isolates_the_sphere(scene_cloud: PointCloud) -> None:
    # the default scene's sphere: r 0.06 at (0.15, 0.14, 0.06); lift off the ground plane
    c = np.array([0.15, 0.14, 0.06])
    kept, _ = crop_box(scene_cloud, c - 0.07 + [0, 0, 0.075], c + 0.07)
    assert len(kept) > 50
    assert set(np.unique(kept.attributes["part"]).tolist()) == {2}


@given(
    st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    st.lists(st.floats(0, 2), min_size=3, max_size=3),
)
def test_crop_box_matches_brute_force(lo: list[float], size: list[float]) -> None:
    pts = np.random.default_rng(7).uniform(-3, 3, (200, 3))
    lo_a = np.array(lo)
    hi_a = lo_a + np.array(size)
    _, mask = crop_box(PointCloud(pts), lo_a, hi_a)
    expected = [bool(np.all(q >= lo_a) and np.all(q <= hi_a)) for q in pts]
    assert mask.tolist() == expected


def test_crop_slab_and_sphere(scene_cloud: PointCloud) -> None:
    p = scene_cloud.points
    # plane 2z - 0.1 = 0 (z = 0.05), slab 2 cm: |z - 0.05| <= 0.01; normal need not be unit
    _, mask = crop_slab(scene_cloud, [0.0, 0.0, 2.0, -0.1], 0.02)
    np.testing.assert_array_equal(mask, np.abs(p[:, 2] - 0.05) <= 0.01)
    center = np.array([0.15, 0.14, 0.06])
    kept, mask = crop_sphere(scene_cloud, center, 0.0601)
    np.testing.assert_array_equal(mask, np.linalg.norm(p - center, axis=1) <= 0.0601)
    assert np.mean(kept.attributes["part"] == 2) > 0.9


def test_crop_invariant_under_rigid_motion(scene_cloud: PointCloud) -> None:
    T = RigidTransform.from_rotvec([0.4, 0.2, -1.3], [1.0, 2.0, -0.5])
    moved = scene_cloud.transformed(T)
    center = np.array([0.0, 0.0, 0.03])
    _, a = crop_sphere(scene_cloud, center, 0.2)
    _, b = crop_sphere(moved, T.apply(center[None])[0], 0.2)
    assert np.count_nonzero(a != b) <= 1
    n = np.array([0.3, -0.2, 0.9])
    n /= np.linalg.norm(n)
    d = -n @ center
    n2 = T.R @ n
    d2 = -n2 @ T.apply(center[None])[0]
    _, a = crop_slab(scene_cloud, [*n, d], 0.03)
    _, b = crop_slab(moved, [*n2, d2], 0.03)
    assert np.count_nonzero(a != b) <= 1


@given(
    st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=3, max_size=8, unique=True)
)
def test_points_in_polygon_matches_opencv(vertices: list[tuple[float, float]]) -> None:
    poly = np.array(vertices, dtype=np.float64)
    pts = np.random.default_rng(len(vertices)).uniform(-11, 11, (30, 2))
    ours = points_in_polygon(pts, poly)
    contour = poly.astype(np.float32).reshape(-1, 1, 2)
    for q, inside in zip(pts, ours, strict=True):
        signed = cv2.pointPolygonTest(contour, (float(q[0]), float(q[1])), True)
        if abs(signed) > 1e-3:  # not on an edge (float32 contour, either side is fine there)
            # OpenCV's test is even-odd too, for self-intersecting contours as well
            assert inside == (signed > 0)


def _frustum_brute_force(
    points: np.ndarray, eye: np.ndarray, rays: np.ndarray, forward: np.ndarray
) -> np.ndarray:
    """Inside the convex cone spanned by the polygon's corner rays (counter-clockwise)."""
    inside = (points - eye) @ forward > 0
    for i in range(len(rays)):
        normal = np.cross(rays[i], rays[(i + 1) % len(rays)])
        inside &= (points - eye) @ normal >= 0
    return inside


def test_polygon_in_view_matches_frustum(scene_cloud: PointCloud) -> None:
    cam = view_from(intrinsics(320, 240), (0.0, 0.0, 0.0), distance=1.2, elevation_deg=60)
    polygon = np.array([[100.0, 60.0], [230.0, 80.0], [250.0, 190.0], [80.0, 170.0]])
    kept, mask = select_polygon_in_view(scene_cloud, cam, polygon)
    eye, dirs = cam.rays(polygon)
    eye = np.broadcast_to(eye, dirs.shape)[0]
    forward = cam.R[2]
    expected = _frustum_brute_force(scene_cloud.points, eye, dirs, forward)
    if not _frustum_brute_force(eye + forward[None] + dirs.mean(0)[None], eye, dirs, forward)[0]:
        expected = _frustum_brute_force(scene_cloud.points, eye, dirs[::-1], forward)
    assert 200 < mask.sum() < len(mask) - 200
    # points within rounding of a face may differ
    assert np.count_nonzero(mask != expected) <= 2
    assert kept.colors is not None and scene_cloud.colors is not None
    np.testing.assert_array_equal(kept.colors, scene_cloud.colors[mask])


def test_polygon_in_view_depth_range_and_behind(scene_cloud: PointCloud) -> None:
    cam = view_from(intrinsics(320, 240), (0.0, 0.0, 0.0), distance=1.2, elevation_deg=89)
    whole = np.array([[-1.0, -1.0], [321.0, -1.0], [321.0, 241.0], [-1.0, 241.0]])
    _, all_mask = select_polygon_in_view(scene_cloud, cam, whole)
    _, near_mask = select_polygon_in_view(scene_cloud, cam, whole, depth_range=(0.0, 1.15))
    depth = cam.world_to_camera(scene_cloud.points)[:, 2]
    np.testing.assert_array_equal(near_mask, all_mask & (depth <= 1.15))
    assert 0 < near_mask.sum() < all_mask.sum()
    # a camera looking away from the scene selects nothing (points behind are not mirrored)
    away = cam.replace(R=np.diag([1.0, -1.0, -1.0]) @ cam.R, t=np.diag([1.0, -1.0, -1.0]) @ cam.t)
    assert not select_polygon_in_view(scene_cloud, away, whole)[1].any()


def test_selection_bad_input(scene_cloud: PointCloud) -> None:
    with pytest.raises(ValidationError, match="max_corner"):
        crop_box(scene_cloud, [0, 0, 0], [1, -1, 1])
    with pytest.raises(ValidationError, match="min_corner"):
        crop_box(scene_cloud, [0, 0], [1, 1, 1])
    with pytest.raises(ValidationError, match="non-finite"):
        crop_box(scene_cloud, [0, np.nan, 0], [1, 1, 1])
    with pytest.raises(ValidationError, match="thickness"):
        crop_slab(scene_cloud, [0, 0, 1, 0], 0.0)
    with pytest.raises(ValidationError, match="normal"):
        crop_slab(scene_cloud, [0, 0, 0, 1], 1.0)
    with pytest.raises(ValidationError, match="radius"):
        crop_sphere(scene_cloud, [0, 0, 0], -1.0)
    cam = intrinsics(64, 48)
    with pytest.raises(ValidationError, match="at least 3 vertices"):
        select_polygon_in_view(scene_cloud, cam, [[0, 0], [1, 1]])
    with pytest.raises(ValidationError, match="depth_range"):
        select_polygon_in_view(scene_cloud, cam, [[0, 0], [9, 0], [9, 9]], depth_range=(2, 1))
    with pytest.raises(ValidationError, match="Camera"):
        select_polygon_in_view(scene_cloud, "cam", [[0, 0], [9, 0], [9, 9]])  # type: ignore[arg-type]
    empty = PointCloud(np.zeros((0, 3)))
    assert len(crop_box(empty, [0, 0, 0], [1, 1, 1])[0]) == 0
    assert select_polygon_in_view(empty, cam, [[0, 0], [9, 0], [9, 9]])[1].shape == (0,)
