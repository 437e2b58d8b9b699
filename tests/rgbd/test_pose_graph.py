"""rgbd.pose_graph: keyframes, loop candidates, verified loops and the optimised trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.core.transform import RigidTransform
from meshwright.evaluate.trajectory import absolute_trajectory_error
from meshwright.rgbd.odometry import frame_maps
from meshwright.rgbd.pose_graph import (
    close_loops,
    loop_candidates,
    optimise_trajectory,
    select_keyframes,
)
from meshwright.synth.rgbd import KinectNoise, kinect_camera, rgbd_sequence
from meshwright.synth.scene import default_scene
from meshwright.synth.viewpoints import orbit_cameras

N = 24  # a full turn, 15 deg a frame


@pytest.fixture(scope="module")
def loop():
    """A camera orbiting the scene once; the tracked trajectory drifts (a bias each step)."""
    scene = default_scene()
    cams = orbit_cameras(
        kinect_camera(320, 240), scene.center(), n=N, distance=1.2, elevation_deg=40.0
    )
    seq = rgbd_sequence(scene, cams, noise=KinectNoise(), seed=1)
    truth = np.stack([p.as_matrix() for p in seq.trajectory.poses])
    bias = RigidTransform.from_rotvec(np.radians([0.1, 0.25, 0.05]), [0.002, -0.001, 0.001])
    est = [truth[0]]
    for i in range(N - 1):
        est.append(est[-1] @ np.linalg.inv(truth[i]) @ truth[i + 1] @ bias.as_matrix())
    K = seq.frames[0].camera.K
    maps = {i: frame_maps(f.depth, f.color, K) for i, f in enumerate(seq.frames)}
    return truth, np.stack(est), maps, K


def test_select_keyframes_by_count_and_motion():
    poses = np.tile(np.eye(4), (25, 1, 1))
    assert select_keyframes(poses, every=10) == [0, 10, 20, 24]
    poses[5:, 0, 3] = 0.5  # a jump of 50 cm at frame 5
    assert select_keyframes(poses, every=10) == [0, 5, 15, 24]
    with pytest.raises(ValidationError, match="poses must be an"):
        select_keyframes(np.eye(4))


def test_loop_candidates_close_in_pose_far_in_time(loop):
    truth, _, _, _ = loop
    pairs = loop_candidates(truth, list(range(N)), min_gap=12, max_distance=0.5)
    assert pairs, "the end of the orbit is next to its start"
    assert all(b - a >= 12 for a, b in pairs)
    assert (0, N - 1) in pairs
    # neighbours in time are never candidates, far places never either
    assert not loop_candidates(truth, list(range(N)), min_gap=12, max_distance=0.05)
    # a camera creeping along a line (1 cm a frame) closes no loop with its old neighbours
    line = np.tile(np.eye(4), (100, 1, 1))
    line[:, 0, 3] = np.arange(100) * 0.01
    assert not loop_candidates(line, list(range(0, 100, 10)), min_gap=30)
    assert loop_candidates(line, list(range(0, 100, 10)), min_gap=30, min_path=0.0, path_ratio=0.0)


def test_loop_closure_reduces_the_drift(loop):
    truth, est, maps, K = loop
    before = absolute_trajectory_error(est, truth)["rmse"]
    assert before > 0.02  # the drift is real
    corrected, info = optimise_trajectory(est, maps, K, min_gap=12)
    after = absolute_trajectory_error(corrected, truth)["rmse"]
    assert info["candidates"] > 0 and info["accepted"] > 0, info
    assert after < 0.6 * before, (before, after, info)
    # the first keyframe is the reference and stays where it was
    np.testing.assert_allclose(corrected[0], est[0], atol=1e-9)
    # every accepted loop is listed with its pair and outcome
    assert all({"older", "newer", "accepted", "reason"} <= set(e) for e in info["loops"])


def test_non_keyframes_move_with_their_keyframes(loop):
    truth, est, maps, K = loop
    keys = {k: maps[k] for k in range(0, N, 3)} | {N - 1: maps[N - 1]}
    corrected, info = optimise_trajectory(est, keys, K, min_gap=12)
    assert info["accepted"] > 0, info
    before = absolute_trajectory_error(est, truth)["rmse"]
    assert absolute_trajectory_error(corrected, truth)["rmse"] < 0.6 * before
    # a frame between two keyframes keeps its motion relative to them (up to interpolation)
    rel_before = np.linalg.inv(est[3]) @ est[4]
    rel_after = np.linalg.inv(corrected[3]) @ corrected[4]
    assert np.linalg.norm(rel_before[:3, 3] - rel_after[:3, 3]) < 0.01


def test_no_loop_leaves_the_trajectory(loop):
    _truth, est, maps, K = loop
    part = {k: maps[k] for k in range(8)}
    out, info = optimise_trajectory(est[:8], part, K, min_gap=12)
    assert info["candidates"] == 0 and info["accepted"] == 0
    np.testing.assert_array_equal(out, est[:8])


def test_close_loops_on_pipeline_records(loop):
    truth, est, maps, K = loop
    poses = {100 + i: est[i] for i in range(N)}
    keyframes = [{"index": 100 + i, "maps": maps[i]} for i in range(0, N, 2)] + [
        {"index": 100 + N - 1, "maps": maps[N - 1]}
    ]
    out, info = close_loops(poses, keyframes, K, min_gap=12)
    assert set(out) == set(poses)
    assert info["accepted"] > 0
    assert all(e["older"] >= 100 and e["newer"] >= 100 for e in info["loops"])
    est_c = np.stack([out[100 + i] for i in range(N)])
    assert (
        absolute_trajectory_error(est_c, truth)["rmse"]
        < 0.6 * absolute_trajectory_error(est, truth)["rmse"]
    )
