"""rgbd.odometry: hybrid point-to-plane + photometric tracking against ground truth."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.evaluate.trajectory import absolute_trajectory_error
from meshwright.rgbd.odometry import (
    FrameMaps,
    frame_maps,
    intensity_from_color,
    track,
    track_sequence,
)
from meshwright.synth.rgbd import KinectNoise, default_rgbd_cameras, rgbd_sequence
from meshwright.synth.scene import default_scene

EXACT = KinectNoise(sigma_coeff=0.0, quantization="none", dropout=0.0, projector_shadows=False)


def _errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    d = np.linalg.inv(truth) @ estimate
    angle = np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1)))
    return float(np.linalg.norm(d[:3, 3])), float(angle)


@pytest.fixture(scope="module")
def scene_cams():
    scene = default_scene()
    # 60 views over 70 deg at 1.2 m: ~2 cm and 1.2 deg between frames (a hand-held Kinect at 30 Hz)
    return scene, default_rgbd_cameras(scene, n_frames=60)[:3]


@pytest.fixture(scope="module")
def exact_seq(scene_cams):
    scene, cams = scene_cams
    return rgbd_sequence(scene, cams, noise=EXACT, color_noise=0.0)


@pytest.fixture(scope="module")
def noisy_seq(scene_cams):
    scene, cams = scene_cams
    return rgbd_sequence(scene, cams, noise=KinectNoise(), seed=3)


def _truth(seq, i: int, j: int) -> np.ndarray:
    P = [p.as_matrix() for p in seq.trajectory.poses]
    return np.linalg.inv(P[i]) @ P[j]


@pytest.mark.parametrize("photometric_weight", [1.0, 0.0])
def test_noise_free_relative_pose_within_a_millimetre(exact_seq, photometric_weight):
    K = exact_seq.frames[0].camera.K
    f0, f1 = exact_seq.frames[0], exact_seq.frames[1]
    res = track(
        f1.depth, f1.color, K, frame_maps(f0.depth, f0.color, K),
        photometric_weight=photometric_weight,
    )  # fmt: skip
    assert res.ok, res.reason
    dt, dr = _errors(res.transform, _truth(exact_seq, 0, 1))
    assert np.linalg.norm(_truth(exact_seq, 0, 1)[:3, 3]) > 0.015  # the motion is real
    assert dt < 1e-3 and dr < 0.1
    assert res.rmse < 1e-3 and res.inlier_fraction > 0.5
    assert res.information.shape == (6, 6) and np.all(np.linalg.eigvalsh(res.information) > 0)


def test_kinect_noise_relative_pose_within_millimetres(noisy_seq):
    K = noisy_seq.frames[0].camera.K
    for i in range(2):
        f0, f1 = noisy_seq.frames[i], noisy_seq.frames[i + 1]
        res = track(f1.depth, f1.color, K, frame_maps(f0.depth, f0.color, K))
        assert res.ok, res.reason
        dt, dr = _errors(res.transform, _truth(noisy_seq, i, i + 1))
        assert dt < 3e-3 and dr < 0.15
        assert np.isfinite(res.photometric_rmse) and res.photometric_rmse < 0.05


def test_two_frames_apart_and_the_initial_guess(noisy_seq):
    K = noisy_seq.frames[0].camera.K
    f0, f2 = noisy_seq.frames[0], noisy_seq.frames[2]
    truth = _truth(noisy_seq, 0, 2)
    res = track(f2.depth, f2.color, K, frame_maps(f0.depth, f0.color, K))
    assert res.ok, res.reason
    dt, dr = _errors(res.transform, truth)
    assert dt < 4e-3 and dr < 0.2
    # started at the truth it stays there (and needs fewer iterations)
    res2 = track(f2.depth, f2.color, K, frame_maps(f0.depth, f0.color, K), init=truth)
    assert res2.ok and _errors(res2.transform, truth)[0] < 4e-3


def test_track_sequence_follows_the_truth(noisy_seq):
    K = noisy_seq.frames[0].camera.K
    truth = np.stack([p.as_matrix() for p in noisy_seq.trajectory.poses])
    frames = [(f.depth, f.color) for f in noisy_seq.frames]
    poses, results = track_sequence(frames, K, first_pose=truth[0], keyframe_every=2)
    assert len(results) == len(frames) - 1 and all(r.ok for r in results)
    assert absolute_trajectory_error(poses, truth)["rmse"] < 3e-3
    # a blank frame fails, keeps the predicted pose and does not become a keyframe
    frames.insert(2, (np.zeros_like(frames[0][0]), frames[0][1]))
    poses, results = track_sequence(frames, K, first_pose=truth[0])
    assert [r.ok for r in results] == [True, False, True]
    assert results[1].reason == "the frame has no valid depth"
    keep = [0, 1, 3]
    assert absolute_trajectory_error(poses[keep], truth)["rmse"] < 4e-3


def test_raycast_like_maps_with_colour_are_tracked(exact_seq):
    """Any object with depth/vertex/normal/valid and colour (a TSDF raycast) is a target."""
    K = exact_seq.frames[0].camera.K
    f0, f1 = exact_seq.frames[0], exact_seq.frames[1]
    m = frame_maps(f0.depth, None, K)
    model = SimpleNamespace(
        depth=m.depth, vertex=m.vertex, normal=m.normal, valid=m.valid, color=f0.color
    )
    res = track(f1.depth, intensity_from_color(f1.color), K, model)
    assert res.ok, res.reason
    assert _errors(res.transform, _truth(exact_seq, 0, 1))[0] < 1e-3


def test_frame_to_model_against_a_tsdf_raycast(noisy_seq):
    from meshwright.rgbd.tsdf import TSDFVolume

    K = noisy_seq.frames[0].camera.K
    truth = [p.as_matrix() for p in noisy_seq.trajectory.poses]
    volume = TSDFVolume(0.004, max_depth=2.5)
    volume.integrate(noisy_seq.frames[0].depth, K, truth[0], noisy_seq.frames[0].color)
    volume.integrate(noisy_seq.frames[1].depth, K, truth[1], noisy_seq.frames[1].color)
    model = volume.raycast(K, truth[1], 640, 480)
    f2 = noisy_seq.frames[2]
    res = track(f2.depth, f2.color, K, model)
    assert res.ok, res.reason
    dt, dr = _errors(res.transform, _truth(noisy_seq, 1, 2))
    assert dt < 3e-3 and dr < 0.15


def test_frame_maps_of_a_plane():
    K = np.array([[500.0, 0, 159.5], [0, 500.0, 119.5], [0, 0, 1]])
    depth = np.full((240, 320), 1.5, np.float32)
    depth[:10] = 0.0
    m = frame_maps(depth, np.full((240, 320), 0.5, np.float32), K)
    assert isinstance(m, FrameMaps)
    assert m.vertex.shape == (240, 320, 3) and m.normal.shape == (240, 320, 3)
    assert not m.valid[:10].any() and m.valid[20:].all()
    np.testing.assert_allclose(
        m.normal[m.valid], np.broadcast_to([0.0, 0.0, -1.0], (m.valid.sum(), 3)), atol=1e-5
    )
    np.testing.assert_allclose(m.vertex[100, 259], [0.2985, -0.0585, 1.5], atol=1e-5)


def test_blank_depth_fails_with_a_reason(exact_seq):
    K = exact_seq.frames[0].camera.K
    f0 = exact_seq.frames[0]
    model = frame_maps(f0.depth, f0.color, K)
    res = track(np.zeros_like(f0.depth), f0.color, K, model)
    assert not res.ok and res.reason == "the frame has no valid depth"
    np.testing.assert_array_equal(res.transform, np.eye(4))
    empty = frame_maps(np.zeros_like(f0.depth), f0.color, K)
    res = track(f0.depth, f0.color, K, empty)
    assert not res.ok and res.reason.startswith("the model maps are empty")


def test_no_overlap_fails(exact_seq):
    K = exact_seq.frames[0].camera.K
    f0, f1 = exact_seq.frames[0], exact_seq.frames[1]
    away = np.eye(4)
    away[:3, 3] = [3.0, 0.0, 0.0]  # the frame's points all land outside the model's view
    res = track(f1.depth, f1.color, K, frame_maps(f0.depth, f0.color, K), init=away)
    assert not res.ok
    assert "correspondences" in res.reason


def test_implausible_motion_and_residual_checks(exact_seq):
    K = exact_seq.frames[0].camera.K
    f0, f1 = exact_seq.frames[0], exact_seq.frames[1]
    model = frame_maps(f0.depth, f0.color, K)
    res = track(f1.depth, f1.color, K, model, max_translation=0.005)
    assert not res.ok and res.reason.startswith("implausible motion:")
    assert "(limits 0.5 cm, 30 deg)" in res.reason
    # a scene that is not the model's: depth shifted by 10 cm everywhere -> residual or gates
    res = track(f1.depth + 0.1 * (f1.depth > 0), f1.color, K, frame_maps(f1.depth, None, K),
                max_rmse=0.002, max_translation=0.01)  # fmt: skip
    assert not res.ok


def test_bad_input_messages(exact_seq):
    K = exact_seq.frames[0].camera.K
    f0 = exact_seq.frames[0]
    model = frame_maps(f0.depth, f0.color, K)
    with pytest.raises(ValidationError, match="the model maps are 640 x 480 px but the frame"):
        track(f0.depth[:240, :320], None, K, model)
    with pytest.raises(ValidationError, match="`init` must be a finite"):
        track(f0.depth, None, K, model, init=np.full((4, 4), np.nan))
    with pytest.raises(ValidationError, match="intensity image is 320 x 240 px"):
        frame_maps(f0.depth, np.zeros((240, 320), np.float32), K)


def _open3d_hybrid(depths, colours, K):
    import open3d as o3d

    h, w = depths[0].shape
    intr = o3d.camera.PinholeCameraIntrinsic(w, h, K[0, 0], K[1, 1], K[0, 2], K[1, 2])

    def rgbd(d, c):
        return o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(c), o3d.geometry.Image((d * 1000).astype(np.uint16)),
            depth_scale=1000.0, depth_trunc=4.0, convert_rgb_to_intensity=True,
        )  # fmt: skip

    poses = [np.eye(4)]
    prev = rgbd(depths[0], colours[0])
    for d, c in zip(depths[1:], colours[1:], strict=True):
        cur = rgbd(d, c)
        ok, T, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
            cur, prev, intr, np.eye(4),
            o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm(),
            o3d.pipelines.odometry.OdometryOption(),
        )  # fmt: skip
        poses.append(poses[-1] @ (T if ok else np.eye(4)))
        prev = cur
    return np.array(poses)


@pytest.mark.slow
@pytest.mark.parametrize("first", [500])  # 400-439 measured too (below); one window keeps CI short
def test_7scenes_tracking_ate(data_dir, first):
    """40 real Kinect frames: ATE of frame-to-keyframe tracking below a measured bound (with
    margin), frame-to-frame chaining of :func:`track` near Open3D's hybrid RGB-D odometry
    chained the same way (measured: 400-439 keyframes 1.9 cm, chained 1.4, Open3D 1.2;
    500-539: 2.3, 2.7, 2.9; over 100 frames ours is the better: 3.7 / 2.8 vs 6.4 / 3.7)."""
    from meshwright.io.rgbd_folder import open_rgbd_folder
    from meshwright.rgbd.preprocess import prepare_depth

    folder = data_dir / "rgbd" / "7scenes_redkitchen_400_599"
    assert folder.is_dir(), "7-Scenes frames not in the data folder"  # part of ../shared/data
    src = open_rgbd_folder(folder, first=first - 400, count=40)
    K = np.asarray(src.camera.K)
    truth = np.stack([p.as_matrix() for p in src.poses.poses])
    depths, colours = zip(*(src.read(i) for i in range(len(src))), strict=True)
    prepared = [prepare_depth(d, min_depth=0.2, max_depth=4.0) for d in depths]
    poses, results = track_sequence(zip(prepared, colours, strict=True), K, first_pose=truth[0])
    assert all(r.ok for r in results), [r.reason for r in results if not r.ok]
    chained = [truth[0]]
    for i in range(1, len(prepared)):
        prev = frame_maps(prepared[i - 1], colours[i - 1], K)
        res = track(prepared[i], colours[i], K, prev)
        assert res.ok, res.reason
        chained.append(chained[-1] @ res.transform)
    keyed = absolute_trajectory_error(poses, truth)["rmse"]
    chain = absolute_trajectory_error(np.array(chained), truth)["rmse"]
    theirs = absolute_trajectory_error(truth[0] @ _open3d_hybrid(depths, colours, K), truth)["rmse"]
    print(f"frames {first}-{first + 39}: keyframes {keyed:.4f} m, chained {chain:.4f} m, "
          f"Open3D hybrid {theirs:.4f} m")  # fmt: skip
    bound = {400: 0.025, 500: 0.03}[first]
    assert keyed < bound, (keyed, chain, theirs)
    assert chain < theirs + 0.005, (keyed, chain, theirs)
    if first == 500:
        assert keyed < theirs, (keyed, chain, theirs)


@pytest.mark.slow
def test_7scenes_frame_to_model_ate(data_dir):
    """40 real frames tracked against the raycast of a TSDF they are fused into (KinectFusion):
    ATE below a measured bound (2.3 cm measured; Open3D's hybrid odometry chained frame to
    frame 2.85 cm on the same frames), no failure."""
    from meshwright.io.rgbd_folder import open_rgbd_folder
    from meshwright.rgbd.preprocess import prepare_depth
    from meshwright.rgbd.tsdf import TSDFVolume

    folder = data_dir / "rgbd" / "7scenes_redkitchen_400_599"
    assert folder.is_dir(), "7-Scenes frames not in the data folder"  # part of ../shared/data
    src = open_rgbd_folder(folder, first=100, count=40)
    K = np.asarray(src.camera.K)
    truth = np.stack([p.as_matrix() for p in src.poses.poses])
    volume = TSDFVolume(0.008)
    poses = [truth[0]]
    for i in range(len(src)):
        depth, colour = src.read(i)
        depth = prepare_depth(depth, min_depth=0.2, max_depth=4.0)
        if i:
            model = volume.raycast(K, poses[-1], 640, 480)
            res = track(depth, colour, K, model)
            assert res.ok, (i, res.reason)
            poses.append(poses[-1] @ res.transform)
        volume.integrate(depth, K, poses[-1], colour)
    ate = absolute_trajectory_error(np.array(poses), truth)["rmse"]
    print(f"frames 500-539 frame to model: ATE {ate:.4f} m")
    assert ate < 0.03
