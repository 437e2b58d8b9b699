"""Stereo pairs: disparity consistent with depth, exact correspondences, occlusions, SGBM."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.synth import (
    cast_rays,
    default_stereo_view,
    face_scene,
    rectified_rig,
    rectified_stereo_pair,
    stereo_pair,
    stereo_rig,
)


@pytest.fixture(scope="module")
def scene():
    return face_scene()


@pytest.fixture(scope="module")
def pair(scene):
    left = default_stereo_view(scene, width=320, height=240, distance=0.6, elevation_deg=45.0)
    return rectified_stereo_pair(scene, left, baseline=0.08, noise=1.0, seed=1)


def test_disparity_is_f_b_over_z_and_matches_the_correspondences(pair):
    rig, d = pair.rig, pair.disparity
    assert d is not None
    f, b = rig.left.fx, rig.baseline
    assert b == pytest.approx(0.08)
    assert np.allclose(rig.R, np.eye(3)) and np.allclose(rig.T, [-0.08, 0.0, 0.0])
    m = pair.left.mask
    assert np.allclose(d[m], f * b / pair.left.depth[m])
    assert np.all(d[~m] == 0)
    vis = pair.visible_in_right
    v, u = np.nonzero(vis)
    match = pair.left_to_right[vis]
    assert np.abs(match[:, 0] - (u - d[vis])).max() < 1e-6
    assert np.abs(match[:, 1] - v).max() < 1e-6
    # The right image's own ground truth agrees: its points project into the left at u + d.
    mr = pair.right.mask
    vr, ur = np.nonzero(mr)
    uv_left = rig.left.project(pair.right.points[mr])
    assert np.abs(uv_left[:, 0] - (ur + f * b / pair.right.depth[mr])).max() < 1e-6
    assert np.abs(uv_left[:, 1] - vr).max() < 1e-6


def test_pixels_hidden_from_the_right_camera_are_truly_occluded(scene, pair):
    hidden = pair.left.mask & ~pair.visible_in_right
    pts = pair.left.points[hidden]
    uv, z = pair.rig.right.project(pts, return_depth=True)
    inside = pair.rig.right.in_image(uv) & (z > 0)
    assert inside.sum() > 20  # the nose and the face's side hide some of the ground
    c = pair.rig.right.center
    hits = cast_rays(scene, np.broadcast_to(c, pts[inside].shape), pts[inside] - c)
    assert np.all(hits.t < np.linalg.norm(pts[inside] - c, axis=1) - 1e-6)


def test_sgbm_recovers_the_ground_truth_disparity(pair):
    gl = cv2.cvtColor(pair.left.image, cv2.COLOR_RGB2GRAY)
    gr = cv2.cvtColor(pair.right.image, cv2.COLOR_RGB2GRAY)
    sgbm = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=64,
        blockSize=5,
        P1=8 * 25,
        P2=32 * 25,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
    )
    est = sgbm.compute(gl, gr).astype(np.float64) / 16.0
    truth = pair.disparity
    region = pair.visible_in_right & (truth < 60) & (np.arange(320) > 64)[None, :]
    good = (est > 0) & (np.abs(est - truth) < 1.0)
    assert np.mean(good[region]) > 0.85


def test_general_rig_correspondences_include_distortion(scene):
    left = default_stereo_view(
        scene, width=200, height=150, distance=0.6, dist=(-0.1, 0.02, 0.0, 0.0, 0.0)
    )
    rig = stereo_rig(left, baseline=0.1, toe_in_deg=5.0)
    sp = stereo_pair(scene, rig, exposure=(1.0, 0.8), seed=2)
    assert sp.disparity is None
    vis = sp.visible_in_right
    assert vis.mean() > 0.5
    assert np.allclose(sp.left_to_right[vis], rig.right.project(sp.left.points[vis]))
    assert np.isnan(sp.left_to_right[~vis]).all()
    again = stereo_pair(scene, rig, exposure=(1.0, 0.8), seed=2)
    assert np.array_equal(sp.right.image, again.right.image)
    assert sp.right.image.mean() < sp.left.image.mean()


def test_rectified_rig_needs_an_ideal_camera(scene):
    cam = default_stereo_view(scene, width=64, height=48, dist=(0.1, 0, 0, 0, 0))
    with pytest.raises(ValidationError, match="distortion"):
        rectified_rig(cam)
    with pytest.raises(ValidationError, match="StereoRig"):
        stereo_pair(scene, cam)  # type: ignore[arg-type]
