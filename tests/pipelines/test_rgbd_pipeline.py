"""The RGB-D pipeline end to end: a synthetic Kinect orbit with known poses and surface
(tracked, given poses, the seed method, object mode, skipped and failed frames), the command
line on a folder in the 7-Scenes layout, and the real 7-Scenes and Redwood frames (slow)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from meshwright.core.frames import Trajectory
from meshwright.evaluate import point_to_mesh_distances
from meshwright.io import load
from meshwright.io._images import encode_png
from meshwright.io.depth import write_depth_image
from meshwright.io.trajectory import read_matrix_lines
from meshwright.pipelines.demo import DemoConfig, MemorySource, demo_sequence
from meshwright.pipelines.rgbd import RGBDConfig, result_checks, run_rgbd
from tests.cli.runner import run

SMALL = DemoConfig(n_frames=14, sweep_deg=40.0, width=160, height=120, seed=2, render=False)
FAST = {"voxel": 0.008, "max_depth": 3.0, "render": False, "keyframe_every": 5}


@pytest.fixture(scope="module")
def orbit() -> tuple[MemorySource, Trajectory, object]:
    return demo_sequence(SMALL)


def _value(q: dict) -> float:
    return float(q["value"])


def test_tracked_orbit_against_the_truth(orbit, tmp_path: Path) -> None:
    source, truth_poses, truth = orbit
    result = run_rgbd(RGBDConfig(**FAST), source, tmp_path, reference=truth_poses, truth=truth)
    m = result.metrics
    assert m["tracking"]["frames_placed"] == len(source) and m["tracking"]["frames_failed"] == 0
    ate = _value(m["trajectory_accuracy"]["ate_first_frame_aligned"]["rmse"])
    assert ate < 0.004, ate  # 4 mm over a 40 deg orbit at 1.2 m, Kinect noise, 160x120
    surf = m["surface_accuracy"]["model_to_truth"]
    assert _value(surf["median"]) < 3.0 and _value(surf["p95"]) < 12.0  # mm
    assert m["surface_accuracy"]["truth_covered_share"] > 0.3
    assert m["checks"]["passed"] and m["status"] == "ok" and m["failures"] == []
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["status"] == "ok" and saved["tracking"]["frames_failed"] == 0
    # outputs: the trajectory reads back, one line per placed frame, the mesh is coloured
    back = read_matrix_lines(tmp_path / "trajectory.txt")
    assert back.frame_ids.tolist() == list(range(len(source)))
    np.testing.assert_allclose(back.as_matrices(), result.trajectory.as_matrices(), atol=1e-12)
    log = load(tmp_path / "trajectory.log")
    np.testing.assert_allclose(log.as_matrices(), back.as_matrices(), atol=1e-12)
    mesh = load(tmp_path / "mesh.ply")
    assert mesh.n_faces == result.mesh.n_faces > 1000 and mesh.vertex_colors is not None
    assert load(tmp_path / "mesh.glb").n_faces == mesh.n_faces
    assert len(load(tmp_path / "cloud.ply")) > 1000
    rows = (tmp_path / "tracking.csv").read_text().splitlines()
    assert len(rows) == len(source) + 1 and rows[1].split(",")[4] == "first"
    for png in ("trajectory_top.png", "tracking_residual.png", "tracking_inliers.png"):
        assert (tmp_path / png).is_file()
        assert f'src="{png}"' in (tmp_path / "report.html").read_text()


def test_given_poses_fuse_where_the_truth_is(orbit, tmp_path: Path) -> None:
    source, truth_poses, truth = orbit
    given = MemorySource(source.frames, source.camera, source.names, poses=truth_poses)
    result = run_rgbd(RGBDConfig(**FAST, poses="given"), given, tmp_path, truth=truth)
    np.testing.assert_allclose(
        result.trajectory.as_matrices(), truth_poses.as_matrices(), atol=1e-12
    )
    surf = result.metrics["surface_accuracy"]["model_to_truth"]
    assert _value(surf["median"]) < 2.5
    assert result.metrics["tracking"]["frames_tracked"] == 0


def test_seed_method_mesh_lies_on_the_truth(orbit, tmp_path: Path) -> None:
    source, truth_poses, truth = orbit
    cfg = RGBDConfig(**FAST, method="seed", seed_triangulation="per_view", seed_stride=1)
    result = run_rgbd(cfg, source, tmp_path, reference=truth_poses, truth=truth)
    model = result.metrics["model"]
    assert model["method"] == "seed" and model["triangles"] == result.mesh.n_faces > 1000
    assert model["raw_points"] > model["sampled_points"] > 0
    d = point_to_mesh_distances(result.mesh.vertices, truth)
    assert np.median(d) < 0.004


def test_object_mode_removes_the_ground(orbit, tmp_path: Path) -> None:
    source, truth_poses, _truth = orbit
    env = run_rgbd(RGBDConfig(**FAST, poses="given"),
                   MemorySource(source.frames, source.camera, source.names, poses=truth_poses),
                   tmp_path / "env")  # fmt: skip
    obj = run_rgbd(RGBDConfig(**FAST, poses="given", mode="object"),
                   MemorySource(source.frames, source.camera, source.names, poses=truth_poses),
                   tmp_path / "obj")  # fmt: skip
    plane = obj.metrics["model"]["isolation"]
    assert obj.mesh.n_faces < 0.8 * env.mesh.n_faces
    # no vertex of the object lies on the dominant (ground) plane
    z = env.mesh.vertices @ np.asarray(plane["plane"]["normal"]) - plane["plane"]["offset"]
    on_ground_env = np.abs(z) < 0.005
    z_obj = obj.mesh.vertices @ np.asarray(plane["plane"]["normal"]) - plane["plane"]["offset"]
    assert on_ground_env.mean() > 0.5 and (np.abs(z_obj) < 0.005).mean() < 0.05


def test_frames_without_depth_and_lost_frames_are_not_fused(orbit, tmp_path: Path) -> None:
    source, truth_poses, _truth = orbit
    frames = list(source.frames)
    frames[5] = frames[5].replace(depth=np.zeros_like(frames[5].depth))
    # a frame of something else entirely: a wall 0.5 m away, nothing like the model
    frames[9] = frames[9].replace(depth=np.full_like(frames[9].depth, 0.5), color=None)
    broken = MemorySource(tuple(frames), source.camera, source.names)
    result = run_rgbd(RGBDConfig(**FAST), broken, tmp_path, reference=truth_poses)
    tr = result.metrics["tracking"]
    assert tr["without_depth"] == [source.names[5]]
    assert [f["frame"] for f in tr["failed"]] == [source.names[9]]
    assert 5 not in result.trajectory.frame_ids and 9 not in result.trajectory.frame_ids
    ate = _value(result.metrics["trajectory_accuracy"]["ate_first_frame_aligned"]["rmse"])
    assert ate < 0.006  # the frames after the lost one are still placed right
    assert result.metrics["checks"]["passed"]  # 1 of 14 frames lost: within the 10 % allowed
    strict = result_checks(result.metrics, RGBDConfig(max_failed_share=0.05), len(source))
    assert strict["reasons"] == ["tracking failed on 1 of 14 frames (more than 5 %)"]


def _write_7scenes(source: MemorySource, folder: Path, *, scale: float = 1000.0) -> None:
    folder.mkdir()
    K = source.camera.K
    (folder / "camera-intrinsics.txt").write_text(
        "\n".join(" ".join(f"{v:.6f}" for v in row) for row in K) + "\n"
    )
    for i, f in enumerate(source.frames):
        write_depth_image(f.depth, folder / f"frame-{i:06d}.depth.png", depth_scale=scale)
        (folder / f"frame-{i:06d}.color.png").write_bytes(encode_png(np.asarray(f.color)))


def test_command_on_a_7scenes_folder_and_bad_input(
    orbit, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    source, _, _ = orbit
    folder = tmp_path / "seq"
    _write_7scenes(source, folder)
    out = tmp_path / "run"
    code, stdout, err = run(capsys, "rgbd", folder, "--out", out, "--voxel", "0.008",
                            "--no-render", "--max-depth", "3")  # fmt: skip
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["frames_placed"] == len(source) and summary["frames_failed"] == 0
    assert "7scenes layout" in err
    for name in ("trajectory.txt", "trajectory.log", "mesh.ply", "mesh.glb", "cloud.ply",
                 "metrics.json", "report.html"):  # fmt: skip
        assert (out / name).is_file(), name
    # a wrong depth scale: the median depth is implausible
    code, _, err = run(capsys, "rgbd", folder, "--out", tmp_path / "x", "--depth-scale", "1")
    assert code == 2 and "depth scale" in err and not (tmp_path / "x").exists()
    # no frame holds depth in range: exit 2, and the run folder is not left behind
    code, _, err = run(capsys, "rgbd", folder, "--out", tmp_path / "z", "--max-depth", "0.3")
    assert code == 2 and "no frame could be placed" in err and not (tmp_path / "z").exists()
    # a folder in no known layout
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("hello")
    code, _, err = run(capsys, "rgbd", tmp_path / "empty", "--out", tmp_path / "y")
    assert code == 2 and err.startswith("error:") and "layout" in err
    assert not (tmp_path / "y").exists()


@pytest.mark.slow
def test_real_7scenes_tracked_against_the_data_sets_poses(
    capsys: pytest.CaptureFixture[str], data_dir: Path, tmp_path: Path
) -> None:
    folder = data_dir / "rgbd" / "7scenes_redkitchen_400_599"
    code, _stdout, err = run(capsys, "rgbd", folder, "--count", "40", "--out", tmp_path,
                            "--no-render")  # fmt: skip
    assert code == 0, err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["tracking"]["frames_failed"] == 0
    ate = _value(m["trajectory_accuracy"]["ate_first_frame_aligned"]["rmse"])
    assert ate < 0.03, ate
    rpe = _value(m["trajectory_accuracy"]["rpe_per_frame"]["translation_rmse"])
    assert rpe < 0.006, rpe


@pytest.mark.slow
def test_real_redwood_with_its_trajectory(
    capsys: pytest.CaptureFixture[str], data_dir: Path, tmp_path: Path
) -> None:
    folder = data_dir / "rgbd" / "redwood_livingroom1_5frames"
    code, _, err = run(capsys, "rgbd", folder, "--out", tmp_path, "--no-render", "--voxel", "0.01")
    assert code == 0, err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["input"]["layout"] == "redwood" and m["tracking"]["frames_placed"] == 5
    ate = _value(m["trajectory_accuracy"]["ate_first_frame_aligned"]["rmse"])
    assert ate < 0.02, ate
