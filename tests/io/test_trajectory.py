"""Trajectories: Redwood .log (real files), TUM, matrix lines; rigidity checks; round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core import Camera, FormatError, RigidTransform, ValidationError
from meshwright.io import load, save
from meshwright.io.trajectory import (
    Trajectory,
    matrix_to_pose,
    read_matrix_lines,
    read_redwood_log,
    read_tum,
    write_matrix_lines,
    write_redwood_log,
    write_tum,
)


def _random_trajectory(n: int = 6, seed: int = 7) -> Trajectory:
    rng = np.random.default_rng(seed)
    poses = [
        RigidTransform.from_rotvec(rng.normal(size=3), rng.normal(size=3) * 3) for _ in range(n)
    ]
    return Trajectory(poses, np.cumsum(rng.uniform(0.01, 0.05, n)) + 1.3e9, np.arange(n) * 2)


def _assert_same_poses(a: Trajectory, b: Trajectory, atol: float = 0.0) -> None:
    assert len(a) == len(b)
    np.testing.assert_allclose(a.as_matrices(), b.as_matrices(), rtol=0, atol=atol)


# -- Redwood ----------------------------------------------------------------------------------
def test_redwood_trajectory_log(data_dir: Path) -> None:
    tr = read_redwood_log(data_dir / "rgbd" / "redwood_livingroom1_5frames" / "trajectory.log")
    assert len(tr) == 5 and tr.frame_ids.tolist() == [0, 1, 2, 3, 4] and tr.timestamps is None
    assert tr.meta["redwood_metadata"][:2] == [[0, 0, 1], [1, 1, 2]]
    np.testing.assert_allclose(
        tr.as_matrices()[0],
        [
            [-0.2739592186924325, 0.021819345900466677, -0.9614937663021573, -0.31057997014702826],
            [8.33962904204855e-19, -0.9997426093226981, -0.02268733357278151, 0.5730122438481298],
            [-0.9617413095492113, -0.006215404179813816, 0.27388870414358013, 2.1264800183565487],
            [0.0, 0.0, 0.0, 1.0],
        ],
        atol=1e-15,
    )
    # a hand-held camera: a few centimetres between consecutive frames
    steps = np.linalg.norm(np.diff(tr.positions(), axis=0), axis=1)
    assert np.all((steps > 0.001) & (steps < 0.1))


def test_redwood_odometry_log_is_reorthonormalised(data_dir: Path) -> None:
    tr = load(data_dir / "rgbd" / "redwood_livingroom1_5frames" / "odometry.log")
    assert isinstance(tr, Trajectory) and len(tr) == 5
    np.testing.assert_array_equal(tr.poses[0].R, np.eye(3))
    np.testing.assert_array_equal(tr.poses[0].t, [2.0, 2.0, -0.3])
    # printed to 6 digits: rotations are off by ~1e-6 and are projected onto SO(3)
    assert 1e-7 < tr.meta["max_rotation_correction"] < 1e-5
    np.testing.assert_allclose(tr.poses[1].t, [1.99962, 1.97704, -0.300486])


def test_redwood_round_trip_is_exact(tmp_path: Path) -> None:
    tr = _random_trajectory()
    save(tr, tmp_path / "t.log")
    back = read_redwood_log(tmp_path / "t.log")
    _assert_same_poses(tr, back)
    assert back.frame_ids.tolist() == [0, 2, 4, 6, 8, 10]
    assert back.meta["redwood_metadata"][1] == [2, 2, 3]
    write_redwood_log(back, tmp_path / "u.log")
    assert (tmp_path / "u.log").read_text() == (tmp_path / "t.log").read_text()


def test_redwood_errors(tmp_path: Path) -> None:
    good = "0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n"
    path = tmp_path / "bad.log"
    cases = [
        (good + "1 1 2\n1 0 0 0\n", "pose 1 starting at line 6 is incomplete"),
        (
            "0 0\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
            "line 1 .metadata of pose 0. must hold 3 integers",
        ),
        ("0 0 1\n1 0 0 0\n0 1 0\n0 0 1 0\n0 0 0 1\n", "line 3 .row of pose 0. must hold 4 numbers"),
        (
            "0 0 1\n2 0 0 0\n0 2 0 0\n0 0 2 0\n0 0 0 1\n",
            r"pose 0 \(line 1\) is not rigid.*scale ~2",
        ),
        ("0 0 1\n-1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", r"not rigid.*det -1"),
        ("0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n", "last matrix row must be 0 0 0 1"),
        ("", "holds no poses"),
    ]
    for text, match in cases:
        path.write_text(text)
        with pytest.raises(FormatError, match=match):
            read_redwood_log(path)


# -- TUM --------------------------------------------------------------------------------------
def test_tum_round_trip(tmp_path: Path) -> None:
    tr = _random_trajectory()
    write_tum(tr, tmp_path / "t.tum")
    back = load(tmp_path / "t.tum")
    _assert_same_poses(tr, back, atol=1e-14)
    np.testing.assert_array_equal(back.timestamps, tr.timestamps)
    assert back.meta["skipped_lines"] == 0


def test_tum_reads_groundtruth_style_files(tmp_path: Path) -> None:
    path = tmp_path / "groundtruth.txt"
    path.write_text(
        "# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n"
        "1305031098.6659 1.3563 0.6305 1.6380 0.6132 0.5962 -0.3311 -0.3986\n"
        "1305031098.6758 1.3543 0.6306 1.6360 0.6129 0.5966 -0.3316\n"
        "1305031098.6858 1.3500 0.6319 1.6332 0.6124 0.5967 -0.3321 -0.3985\n"
    )
    tr = read_tum(path)
    assert len(tr) == 2 and tr.meta["skipped_line_numbers"] == [4]
    np.testing.assert_array_equal(tr.timestamps, [1305031098.6659, 1305031098.6858])
    np.testing.assert_array_equal(tr.poses[0].t, [1.3563, 0.6305, 1.6380])
    q = np.array([0.6132, 0.5962, -0.3311, -0.3986])
    np.testing.assert_allclose(
        RigidTransform.from_quaternion(q / np.linalg.norm(q)).R, tr.poses[0].R, atol=1e-15
    )
    path.write_text("1 0 0 0 0 0 0 0.5\n")
    with pytest.raises(FormatError, match=r"line 1: quaternion norm 0\.5 is not 1"):
        read_tum(path)
    path.write_text("# nothing\n")
    with pytest.raises(FormatError, match="no valid pose line"):
        read_tum(path)


def test_tum_without_timestamps_uses_frame_ids(tmp_path: Path) -> None:
    tr = Trajectory([RigidTransform(), RigidTransform(t=[0, 0, 1.0])], frame_ids=[3, 4])
    write_tum(tr, tmp_path / "f.tum")
    np.testing.assert_array_equal(read_tum(tmp_path / "f.tum").timestamps, [3.0, 4.0])


# -- matrix lines -----------------------------------------------------------------------------
def test_matrix_lines_round_trip_and_kitti(tmp_path: Path) -> None:
    tr = _random_trajectory()
    write_matrix_lines(tr, tmp_path / "m.txt")
    back = read_matrix_lines(tmp_path / "m.txt")
    _assert_same_poses(tr, back)
    assert back.frame_ids.tolist() == list(range(6))
    kitti = " ".join(map(repr, tr.poses[2].as_matrix()[:3].ravel().tolist()))
    (tmp_path / "k.txt").write_text(f"# KITTI\n{kitti}\n")
    _assert_same_poses(Trajectory([tr.poses[2]]), read_matrix_lines(tmp_path / "k.txt"))


def test_matrix_lines_errors(tmp_path: Path) -> None:
    path = tmp_path / "m.txt"
    eye = " ".join(["1 0 0 0", "0 1 0 0", "0 0 1 0", "0 0 0 1"])
    shear = " ".join(["1 0.5 0 0", "0 1 0 0", "0 0 1 0", "0 0 0 1"])
    path.write_text(f"{eye}\n{shear}\n")
    with pytest.raises(FormatError, match=r"pose 1 \(line 2\) is not rigid"):
        read_matrix_lines(path)
    path.write_text(f"{eye}\n1 2 3\n")
    with pytest.raises(FormatError, match=r"line 2 \(pose 1\) must hold 16 numbers"):
        read_matrix_lines(path)
    path.write_text(eye.replace("0 0 0 1", "0 0 0 x") + "\n")
    with pytest.raises(FormatError, match=r"line 1 \(pose 0\) must hold 16 numbers"):
        read_matrix_lines(path)


def test_matrix_to_pose_tolerance() -> None:
    M = RigidTransform.from_rotvec([0.1, 0.2, 0.3], [1, 2, 3]).as_matrix()
    M[:3, :3] += 2e-5
    pose = matrix_to_pose(M)
    assert np.abs(pose.R @ pose.R.T - np.eye(3)).max() < 1e-14
    with pytest.raises(FormatError, match="tolerance 1e-05"):
        matrix_to_pose(M, rigid_tol=1e-5)
    with pytest.raises(FormatError, match="4x4 finite"):
        matrix_to_pose(np.full((4, 4), np.nan))


# -- the data class ---------------------------------------------------------------------------
def test_trajectory_data_class() -> None:
    tr = _random_trajectory(3)
    with pytest.raises(AttributeError):
        tr.poses = ()  # type: ignore[misc]
    assert isinstance(tr.poses, tuple) and tr.frame_ids.dtype == np.int64
    with pytest.raises(ValidationError, match=r"`timestamps` must have shape \(3\), got \(2,\)"):
        tr.replace(timestamps=np.zeros(2))
    with pytest.raises(ValidationError, match=r"`poses\[1\]` must be a RigidTransform"):
        Trajectory([RigidTransform(), np.eye(4)])  # type: ignore[list-item]
    with pytest.raises(ValidationError, match="frame 5 has no pose"):
        tr.pose_of(5)
    cam = tr.camera_for(2, Camera(640, 480, [[500, 0, 320], [0, 500, 240], [0, 0, 1]]))
    np.testing.assert_allclose(cam.center, tr.poses[1].t, atol=1e-12)
    assert len(Trajectory([])) == 0 and Trajectory([]).as_matrices().shape == (0, 4, 4)
    with pytest.raises(ValidationError, match="Trajectory"):
        write_tum("not a trajectory", "x.tum")  # type: ignore[arg-type]
