"""RGB-D sequences: Kinect noise statistics, quantisation, holes, poses, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.core.frames import RGBDFrame
from meshwright.synth import (
    KinectNoise,
    apply_depth_noise,
    default_rgbd_cameras,
    default_scene,
    kinect_camera,
    plane_scene,
    rgbd_sequence,
    view_from,
)


@pytest.fixture(scope="module")
def plane():
    return plane_scene()


def _plane_frame(
    plane, noise: KinectNoise, distance: float, elevation: float = 60.0, seed: int = 0
):
    cam = view_from(
        kinect_camera(320, 240), (0.0, 0.0, 0.0), distance=distance, elevation_deg=elevation
    )
    return rgbd_sequence(plane, [cam], noise=noise, seed=seed)


@pytest.mark.parametrize("quantization", ["disparity", "mm", "none"])
@pytest.mark.parametrize("distance", [1.0, 2.5])
def test_depth_noise_on_a_plane_matches_the_model(plane, quantization, distance):
    noise = KinectNoise(quantization=quantization, projector_shadows=False)
    seq = _plane_frame(plane, noise, distance, seed=3)
    clean, measured = seq.depth_clean[0], seq.frames[0].depth
    m = measured > 0
    assert m.mean() > 0.7
    residual = (measured - clean)[m]
    model = noise.expected_std(clean[m])
    # The tilted plane spans many depths: normalise each residual by the model at its depth.
    assert np.std(residual / model) == pytest.approx(1.0, rel=0.1)
    assert abs(np.mean(residual / model)) < 0.05
    # At the centre depth the standard deviation is the configured k z² (plus quantisation).
    band = np.abs(clean[m] - distance) < 0.02 * distance
    assert residual[band].std() == pytest.approx(float(noise.expected_std(distance)), rel=0.1)
    if quantization == "none":
        assert noise.expected_std(distance) == pytest.approx(1.425e-3 * distance**2)


def test_quantised_depths_lie_on_the_disparity_steps(plane):
    noise = KinectNoise(projector_shadows=False)
    z = _plane_frame(plane, noise, 1.5).frames[0].depth
    d = noise.focal_px * noise.baseline / z[z > 0] / noise.disparity_step
    assert np.abs(d - np.round(d)).max() < 1e-6
    mm = KinectNoise(quantization="mm", projector_shadows=False)
    zm = _plane_frame(plane, mm, 1.5).frames[0].depth
    assert np.abs(zm * 1000 - np.round(zm * 1000)).max() < 1e-9


def test_holes_at_grazing_angles_and_out_of_range(plane):
    noise = KinectNoise(projector_shadows=False)
    seq = _plane_frame(plane, noise, 1.6, elevation=20.0)
    inc, clean, depth = seq.incidence_deg[0], seq.depth_clean[0], seq.frames[0].depth
    grazing = inc > 75.0
    assert grazing.sum() > 100
    assert np.all(depth[grazing] == 0)
    in_range = (clean >= 0.9) & (clean <= 3.2) & (inc < 70.0)
    assert np.mean(depth[in_range] > 0) > 0.99
    assert np.all(depth[(clean > 3.5) | ((clean > 0) & (clean < 0.8))] == 0)
    assert np.all(depth[clean == 0] == 0)
    # Without the grazing-angle rule the same pixels would be measured.
    lax = apply_depth_noise(clean, incidence_deg=inc, noise=KinectNoise(max_incidence_deg=89.9))
    assert np.mean(lax[grazing & (clean < 3.2)] > 0) > 0.95


def test_sequence_frames_poses_and_projector_shadows():
    scene = default_scene()
    cams = default_rgbd_cameras(scene, n_frames=2, width=320, height=240)
    seq = rgbd_sequence(scene, cams, seed=1)
    assert len(seq) == 2 and isinstance(seq.frames[0], RGBDFrame)
    for i, f in enumerate(seq.frames):
        assert f.timestamp == pytest.approx(i / 30.0)
        assert np.allclose(f.pose.as_matrix(), seq.trajectory.poses[i].as_matrix())
        assert f.color is not None and f.color.shape == (240, 320, 3)
    # Clean depth back-projects onto the scene's surfaces.
    f0 = seq.frames[0]
    m = seq.depth_clean[0] > 0
    v, u = np.nonzero(m)
    pts = f0.camera.backproject(np.column_stack([u, v]).astype(float), seq.depth_clean[0][m])
    lab = seq.labels[0][m]
    for i, part in enumerate(scene.parts):
        assert part.surface_distance(pts[lab == i]).max() < 1e-6
    # Projector shadows: in range, not grazing, yet unmeasured beside the objects.
    ok = m & (seq.incidence_deg[0] < 60) & (seq.depth_clean[0] > 0.85) & (seq.depth_clean[0] < 3.4)
    missing = ok & (f0.depth == 0)
    assert missing.sum() > 30
    no_shadow = rgbd_sequence(
        scene, [f0.camera], noise=KinectNoise(projector_shadows=False), seed=1
    )
    assert np.mean(no_shadow.frames[0].depth[missing] > 0) > 0.99


def test_sequences_are_deterministic_in_the_seed(plane):
    noise = KinectNoise(projector_shadows=False)
    a = _plane_frame(plane, noise, 1.2, seed=5)
    b = _plane_frame(plane, noise, 1.2, seed=5)
    c = _plane_frame(plane, noise, 1.2, seed=6)
    assert np.array_equal(a.frames[0].depth, b.frames[0].depth)
    assert np.array_equal(a.frames[0].color, b.frames[0].color)
    assert not np.array_equal(a.frames[0].depth, c.frames[0].depth)
    assert np.array_equal(a.depth_clean, c.depth_clean)


def test_bad_noise_models_raise():
    with pytest.raises(ValidationError, match="quantization"):
        KinectNoise(quantization="cm")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="min_range"):
        KinectNoise(min_range=4.0, max_range=3.0)
    with pytest.raises(ValidationError, match="max_incidence_deg"):
        KinectNoise(max_incidence_deg=120.0)
    with pytest.raises(ValidationError, match="depth"):
        apply_depth_noise(np.zeros(5))
    with pytest.raises(ValidationError, match="at least one"):
        rgbd_sequence(plane_scene(), [])
