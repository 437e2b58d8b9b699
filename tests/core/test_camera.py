"""Camera invariants: projection vs OpenCV, backprojection, (un)distortion, collinearity form."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from meshwright.core import Camera, CollinearityCamera, ValidationError


def make_camera(seed: int = 0, *, strong: bool = False) -> Camera:
    rng = np.random.default_rng(seed)
    R = Rotation.from_rotvec(rng.normal(size=3) * 0.5).as_matrix()
    dist = (
        [-0.28, 0.09, 0.0012, -0.0008, -0.012]
        if not strong
        else [-0.45, 0.25, 0.003, -0.002, -0.08]
    )
    K = [[612.3, 0.0, 323.7], [0.0, 609.8, 238.1], [0.0, 0.0, 1.0]]
    return Camera(640, 480, K, dist, R, rng.normal(size=3), name=f"cam{seed}")


def points_in_front(cam: Camera, n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    uv = np.column_stack([rng.uniform(0, cam.width - 1, n), rng.uniform(0, cam.height - 1, n)])
    depth = rng.uniform(0.5, 8.0, n)
    return cam.backproject(uv, depth)


def test_project_matches_opencv() -> None:
    cam = make_camera()
    X = points_in_front(cam, 2000)
    ours = cam.project(X)
    rvec = cv2.Rodrigues(cam.R)[0]
    ref = cv2.projectPoints(X, rvec, cam.t, cam.K, cam.dist)[0][:, 0]
    assert np.abs(ours - ref).max() < 1e-9


def test_project_backproject_roundtrip() -> None:
    cam = make_camera(3)
    rng = np.random.default_rng(5)
    uv = np.column_stack([rng.uniform(0, 639, 5000), rng.uniform(0, 479, 5000)])
    depth = rng.uniform(0.2, 20.0, 5000)
    X = cam.backproject(uv, depth)
    uv2, z = cam.project(X, return_depth=True)
    assert np.abs(uv2 - uv).max() < 1e-9
    assert np.abs(z - depth).max() < 1e-9


@pytest.mark.parametrize("strong", [False, True])
def test_undistort_inverts_distort_inside_image(strong: bool) -> None:
    cam = make_camera(1, strong=strong)
    u, v = np.meshgrid(np.linspace(-0.5, 639.5, 97), np.linspace(-0.5, 479.5, 73))
    uv = np.column_stack([u.ravel(), v.ravel()])
    ideal = cam.undistort_points(uv)
    assert np.isfinite(ideal).all()
    back = cam.distort_points(ideal)
    assert np.abs(back - uv).max() < 1e-6


def test_undistort_matches_opencv_iterative() -> None:
    cam = make_camera(2)
    uv = np.random.default_rng(0).uniform([0, 0], [639, 479], size=(500, 2))
    ref = cv2.undistortPoints(
        uv[:, None],
        cam.K,
        cam.dist,
        None,
        None,
        cam.K,
        (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14),
    )[:, 0]
    assert np.abs(cam.undistort_points(uv) - ref).max() < 1e-4


def test_center_and_projection_matrix() -> None:
    cam = make_camera(4)
    assert np.allclose(cam.R @ cam.center + cam.t, 0.0)
    X = points_in_front(cam.replace(dist=np.zeros(5)), 50)
    h = np.column_stack([X, np.ones(len(X))]) @ cam.P.T
    ideal = cam.replace(dist=np.zeros(5)).project(X)
    assert np.allclose(h[:, :2] / h[:, 2:], ideal, atol=1e-9)


def test_points_behind_camera_are_nan() -> None:
    cam = Camera(100, 100, np.diag([100.0, 100.0, 1.0]))
    uv = cam.project([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    assert np.isnan(uv[0]).all() and np.isfinite(uv[1]).all()


@pytest.mark.parametrize("pixel_size", [1.0, 0.0055, (0.004, 0.004 * 612.3 / 609.8)])
def test_collinearity_form_projects_exactly_as_opencv(pixel_size) -> None:
    cam = make_camera(7)
    cc = cam.to_collinearity(pixel_size)
    assert isinstance(cc, CollinearityCamera)
    X = points_in_front(cam, 3000)
    uv_cv = cam.project(X)
    uv_cc = cc.image_to_pixels(cc.project(X))
    assert np.abs(uv_cv - uv_cc).max() < 1e-8
    assert np.allclose(cc.projection_centre, cam.center)
    back = Camera.from_collinearity(cc)
    for a, b in ((back.K, cam.K), (back.dist, cam.dist), (back.R, cam.R), (back.t, cam.t)):
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12)


def test_collinearity_equation_star_by_hand() -> None:
    """Seed 000 equation (*) written out term by term, against CollinearityCamera.project."""
    cam = make_camera(8).replace(dist=np.zeros(5))
    cc = cam.to_collinearity(0.01)
    X = points_in_front(cam, 5)
    (x0, y0, z0), r, c = cc.projection_centre, cc.rotation, cc.principal_distance
    xp, yp = cc.principal_point
    dX, dY, dZ = (X - [x0, y0, z0]).T
    N = r[0, 2] * dX + r[1, 2] * dY + r[2, 2] * dZ
    x = xp - c * (r[0, 0] * dX + r[1, 0] * dY + r[2, 0] * dZ) / N
    y = yp - c * (r[0, 1] * dX + r[1, 1] * dY + r[2, 1] * dZ) / N
    assert np.allclose(cc.project(X), np.column_stack([x, y]), atol=1e-12)
    # the photogrammetric camera looks along -z: points in front have N < 0
    assert (N < 0).all()


def test_collinearity_rejects_skew_and_inconsistent_pixels() -> None:
    cam = make_camera(0)
    with pytest.raises(ValidationError, match="skew"):
        cam.replace(K=np.array([[600, 2.0, 320], [0, 600, 240], [0, 0, 1]])).to_collinearity()
    with pytest.raises(ValidationError, match="principal distances"):
        cam.to_collinearity((0.005, 0.005))


def test_scaled_camera_projects_consistently() -> None:
    cam = make_camera(9).replace(dist=np.zeros(5))
    half = cam.scaled(0.5)
    X = points_in_front(cam, 20)
    assert np.allclose((cam.project(X) + 0.5) * 0.5 - 0.5, half.project(X), atol=1e-9)


def test_dict_roundtrip() -> None:
    cam = make_camera(11)
    back = Camera.from_dict(cam.to_dict())
    assert np.array_equal(back.K, cam.K) and np.array_equal(back.dist, cam.dist)
    assert np.array_equal(back.R, cam.R) and back.name == cam.name


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"width": 0}, "width"),
        ({"K": np.eye(2)}, "K"),
        ({"K": [[-5, 0, 1], [0, 5, 1], [0, 0, 1]]}, "focal"),
        ({"R": np.diag([1.0, 1.0, -1.0])}, "rotation"),
        ({"t": [0.0, np.nan, 0.0]}, "non-finite"),
        ({"dist": [0, 0, 0, 0, 0, 0.1, 0, 0]}, "Brown"),
    ],
)
def test_invalid_camera_raises(kwargs, match) -> None:
    base = {"width": 640, "height": 480, "K": np.diag([500.0, 500.0, 1.0])}
    with pytest.raises(ValidationError, match=match):
        Camera(**{**base, **kwargs})


@given(
    st.floats(-0.5, 0.2),
    st.floats(-0.1, 0.3),
    st.floats(-0.005, 0.005),
    st.floats(-0.005, 0.005),
    st.floats(0.5, 639.5),
    st.floats(0.5, 479.5),
)
def test_distortion_inverse_property(k1, k2, p1, p2, u, v) -> None:
    cam = Camera(640, 480, [[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]], [k1, k2, p1, p2, 0.0])
    ideal = cam.undistort_points([[u, v]])
    if np.isfinite(ideal).all():  # non-invertible (fold-over) distortion gives NaN, never garbage
        assert np.abs(cam.distort_points(ideal) - [[u, v]]).max() < 1e-6


def test_undistortion_refuses_roots_beyond_the_fold_over() -> None:
    """Strong barrel distortion folds back beyond r ~ 1.3: such pixels have no valid ray."""
    cam = Camera(640, 480, [[100.0, 0, 320], [0, 100.0, 240], [0, 0, 1]], [-0.3, 0, 0, 0, 0])
    # distorted radius r_d = r (1 - 0.3 r^2) peaks at r = 1/sqrt(0.9): r_d max = 0.7027
    inside = cam.undistort_points([[320 + 100 * 0.69, 240.0]])
    beyond = cam.undistort_points([[320 + 100 * 0.75, 240.0]])
    assert np.isfinite(inside).all() and np.isnan(beyond).all()
    x_ideal = (inside[0, 0] - 320.0) / 100.0  # the root found is on the invertible branch
    assert 0.69 < x_ideal < 1 / np.sqrt(0.9)
