"""Reprojection: eq. 9-11 equal the Q matrix, and recover a synthetic scene's true points."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.transform import RigidTransform
from meshwright.stereo.rectify import StereoGeometry, rectify_pair, rectify_rig
from meshwright.stereo.reproject import (
    depth_from_disparity,
    disparity_from_depth,
    disparity_to_points,
    disparity_to_points_q,
)
from meshwright.synth.chessboard import default_stereo_rig
from meshwright.synth.scene import face_scene
from meshwright.synth.stereo import default_stereo_view, rectified_stereo_pair
from meshwright.synth.viewpoints import intrinsics


def _geometry(doffs: float = 0.0, fy: float | None = None) -> StereoGeometry:
    cam = intrinsics(64, 48, fx=100.0, fy=fy, cx=31.2, cy=24.7)
    return StereoGeometry(cam, 0.16, doffs, unit="m")


def _disparity(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = rng.uniform(5.0, 60.0, (48, 64))
    d[rng.random((48, 64)) < 0.1] = np.nan
    d[0, :5] = np.inf
    return d


@pytest.mark.parametrize("doffs", [0.0, 12.5, -3.0])
def test_equations_9_11_equal_q(doffs: float) -> None:
    geo = _geometry(doffs)
    d = _disparity()
    a = disparity_to_points(d, geo)
    b = disparity_to_points_q(d, geo.Q)
    np.testing.assert_allclose(a.points, b.points, rtol=0, atol=1e-9)
    ok = np.isfinite(d)
    assert len(a) == int(ok.sum())
    # eq. 11 by hand at one pixel
    r, c = np.argwhere(ok)[7]
    z = 100.0 * 0.16 / (d[r, c] + doffs)
    np.testing.assert_allclose(a.points[7], [(c - 31.2) * z / 100, (r - 24.7) * z / 100, z])
    np.testing.assert_array_equal(a.attributes["row"], np.nonzero(ok)[0])
    np.testing.assert_array_equal(a.attributes["col"], np.nonzero(ok)[1])
    np.testing.assert_array_equal(a.attributes["disparity"], d[ok])
    assert a.unit == "m" and a.meta["frame"] == "rectified"


def test_q_with_different_fx_fy_and_opencv_reproject() -> None:
    geo = _geometry(4.0, fy=104.0)
    d = _disparity(1)
    a = disparity_to_points(d, geo)
    np.testing.assert_allclose(disparity_to_points_q(d, geo.Q).points, a.points, atol=1e-9)
    geo = _geometry(4.0)
    d32 = np.where(np.isfinite(d), d, 0.0).astype(np.float32)
    xyz = cv2.reprojectImageTo3D(d32, geo.Q.astype(np.float32))
    ok = np.isfinite(d)
    ref = disparity_to_points(d, geo)
    np.testing.assert_allclose(xyz[ok], ref.points, rtol=2e-5)


def test_opencv_rig_q_matches_equations() -> None:
    cams = default_stereo_rig(160, 120)
    rig = rectify_rig(cams.left, cams.right, zero_disparity=False)
    assert abs(rig.doffs) > 1.0
    np.testing.assert_allclose(rig.geometry().Q, rig.Q, atol=1e-9)
    d = np.resize(_disparity(2), (120, 160))
    a = disparity_to_points(d, rig)
    b = disparity_to_points_q(d, rig.Q)
    np.testing.assert_allclose(a.points, b.points, atol=1e-9)


@given(
    st.floats(0.5, 200.0),
    st.floats(-20.0, 20.0),
    st.floats(0.01, 2.0),
    st.integers(0, 47),
    st.integers(0, 63),
)
def test_reprojected_point_projects_back(
    d: float, doffs: float, baseline: float, row: int, col: int
) -> None:
    if d + doffs <= 0.1:
        return
    cam = intrinsics(64, 48, fx=90.0, cx=30.0, cy=22.0)
    geo = StereoGeometry(cam, baseline, doffs)
    disp = np.full((48, 64), np.nan)
    disp[row, col] = d
    p = disparity_to_points(disp, geo).points
    # the point projects to (col, row) in the left camera and (col - d) in the right one
    # whose principal point is doffs further right
    uv = cam.project(p)
    np.testing.assert_allclose(uv[0], [col, row], atol=1e-6)
    right_x = 90.0 * (p[0, 0] - baseline) / p[0, 2] + 30.0 + doffs
    assert right_x == pytest.approx(col - d, abs=1e-6)


def test_frames_left_and_world() -> None:
    rig0 = default_stereo_rig(160, 120)
    pose = RigidTransform.from_euler("xyz", [5, 10, -20], [0.3, 0.1, 0.4], degrees=True)
    rig_cams = rig0.moved(rig0.left.replace(R=pose.R, t=pose.t))
    rig = rectify_rig(rig_cams.left, rig_cams.right)
    d = np.full((120, 160), np.nan)
    d[40:80:7, 30:130:9] = np.linspace(10.0, 40.0, 6 * 12).reshape(6, 12)
    rect = disparity_to_points(d, rig)
    left = disparity_to_points(d, rig, frame="left")
    world = disparity_to_points(d, rig, frame="world")
    np.testing.assert_allclose(left.points, rect.points @ rig.R1, atol=1e-12)
    np.testing.assert_allclose(rig_cams.left.world_to_camera(world.points), left.points, atol=1e-9)
    # the world points project to the pixels and disparities they came from
    uv_l = rig.left_rectified.project(world.points)
    uv_r = rig.right_rectified.project(world.points)
    np.testing.assert_allclose(
        uv_l, np.column_stack([left.attributes["col"], left.attributes["row"]]), atol=1e-8
    )
    np.testing.assert_allclose(uv_l[:, 0] - uv_r[:, 0], left.attributes["disparity"], atol=1e-8)
    q_world = disparity_to_points_q(d, rig.Q, rig, frame="world")
    np.testing.assert_allclose(q_world.points, world.points, atol=1e-9)


@pytest.fixture(scope="module")
def face_pair():  # type: ignore[no-untyped-def]
    scene = face_scene()
    cam = default_stereo_view(scene, width=192, height=144)
    return rectified_stereo_pair(scene, cam, baseline=0.1, noise=0.0)


def test_ground_truth_disparity_gives_true_points(face_pair) -> None:  # type: ignore[no-untyped-def]
    cam = face_pair.left.camera
    geo = StereoGeometry(cam, face_pair.rig.baseline, unit="m")
    seen = face_pair.left.mask
    d = np.where(seen, face_pair.disparity, np.nan)
    pc = disparity_to_points(d, geo, image=face_pair.left.image, frame="world")
    np.testing.assert_allclose(pc.points, face_pair.left.points[seen], atol=1e-9)
    np.testing.assert_array_equal(pc.colors, face_pair.left.image[seen])
    # disparity noise of sigma px gives depth errors of Z^2 / (f B) sigma
    sigma = 0.25
    rng = np.random.default_rng(3)
    noisy = disparity_to_points(d + rng.normal(0.0, sigma, d.shape), geo)
    z_true = face_pair.left.depth[seen]
    z_err = noisy.points[:, 2] - z_true
    predicted = z_true**2 / (cam.fx * geo.baseline) * sigma
    ratio = np.sqrt(np.mean(z_err**2)) / np.sqrt(np.mean(predicted**2))
    assert 0.9 < ratio < 1.1


def test_masks_grey_colour_and_depth_round_trip() -> None:
    geo = _geometry(2.0)
    d = _disparity(4)
    mask = np.zeros(d.shape, bool)
    mask[10:20, 10:30] = True
    grey = np.arange(48 * 64, dtype=np.int64).reshape(48, 64) % 256
    pc = disparity_to_points(d, geo, mask=mask, image=grey.astype(np.uint8))
    ok = mask & np.isfinite(d)
    assert len(pc) == ok.sum()
    np.testing.assert_array_equal(pc.colors[:, 0], grey[ok])
    np.testing.assert_array_equal(pc.colors[:, 2], grey[ok])
    z = depth_from_disparity(d, geo)
    np.testing.assert_allclose(z[ok], pc.points[:, 2])
    np.testing.assert_allclose(disparity_from_depth(z, geo), np.where(np.isfinite(d), d, np.nan))


def test_points_beyond_infinity_are_dropped_and_counted() -> None:
    geo = _geometry(-10.0)
    d = np.full((48, 64), 20.0)
    d[0, :4] = [5.0, 10.0, 10.5, -1.0]
    pc = disparity_to_points(d, geo)
    assert pc.meta["behind"] == 3
    assert len(pc) == 48 * 64 - 3 and (pc.points[:, 2] > 0).all()


def test_errors() -> None:
    geo = _geometry()
    d = _disparity()
    with pytest.raises(TooFewPointsError, match="no valid disparity"):
        disparity_to_points(np.full((4, 4), np.nan), geo)
    with pytest.raises(TooFewPointsError, match="no valid disparity"):
        disparity_to_points(np.full((4, 4), np.inf), geo)
    minus = d.copy()
    minus[3, 3] = -np.inf
    with pytest.raises(ValidationError, match=r"-inf .* NaN .* \+inf"):
        disparity_to_points(minus, geo)
    with pytest.raises(ValidationError, match=r"\(h, w\)"):
        disparity_to_points(np.ones(5), geo)
    with pytest.raises(ValidationError, match="mask"):
        disparity_to_points(d, geo, mask=np.ones((2, 2), bool))
    with pytest.raises(ValidationError, match="boolean"):
        disparity_to_points(d, geo, mask=np.ones(d.shape))
    with pytest.raises(ValidationError, match="rectified left image"):
        disparity_to_points(d, geo, image=np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(ValidationError, match="frame"):
        disparity_to_points(d, geo, frame="camera")
    with pytest.raises(ValidationError, match="needs the `rig`"):
        disparity_to_points_q(d, geo.Q, frame="world")
    with pytest.raises(ValidationError, match="RectifiedRig or a StereoGeometry"):
        disparity_to_points(d, "rig")  # type: ignore[arg-type]
    bad_q = geo.Q.copy()
    bad_q[3, 2] = 0.0
    with pytest.raises(ValidationError, match="Q"):
        disparity_to_points_q(d, bad_q)


@pytest.mark.slow
def test_distorted_toed_in_rig_rectified_matched_and_reprojected() -> None:
    """Render a distorted, toed-in pair; rectify, match (OpenCV SGBM), reproject to the world."""
    from meshwright.synth.render import render
    from meshwright.synth.stereo import stereo_pair
    from meshwright.synth.viewpoints import stereo_rig

    scene = face_scene()
    left = default_stereo_view(scene, width=256, height=192, dist=(-0.12, 0.03, 0.0, 0.0, 0.0))
    rig = stereo_rig(left, baseline=0.1, toe_in_deg=3.0)
    pair = stereo_pair(scene, rig, supersample=2)
    rect = rectify_rig(rig.left, rig.right)
    lr, rr = rectify_pair(rect, pair.left.image, pair.right.image)
    # ground truth in the rectified left view: render the scene with the rectified camera
    truth = render(scene, rect.left_rectified)
    seen = truth.depth > 0
    gt = disparity_from_depth(np.where(seen, truth.depth, np.nan), rect)
    exact = disparity_to_points(gt, rect, frame="world")
    np.testing.assert_allclose(exact.points, truth.points[seen], atol=1e-9)
    grey = [cv2.cvtColor(i, cv2.COLOR_RGB2GRAY) for i in (lr, rr)]
    sgbm = cv2.StereoSGBM_create(
        0,
        96,
        5,
        P1=8 * 25,
        P2=32 * 25,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    d = sgbm.compute(*grey).astype(np.float64) / 16.0
    d[d < 0] = np.nan
    ok = np.isfinite(d) & seen
    err = np.abs(d - gt)[ok]
    # measured: 59 % of pixels matched, median |d - d_true| 0.13 px, 0.2 % beyond 1 px
    assert ok.mean() > 0.4
    assert np.median(err) < 0.3 and (err > 1.0).mean() < 0.02
    pc = disparity_to_points(d, rect, image=lr, mask=ok, frame="world")
    e = np.linalg.norm(pc.points - truth.points[ok], axis=1)
    # measured at 0.74 m: point error median 2.3 mm, RMS 3.6 mm
    assert np.median(e) < 0.004 and np.sqrt(np.mean(e**2)) < 0.006
