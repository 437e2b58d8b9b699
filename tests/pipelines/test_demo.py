"""End-to-end: the demo (README command) runs the RGB-D pipeline on the built-in synthetic
sequence: tracked poses, a fused coloured mesh, accuracy against the truth in the report."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from meshwright.io import load
from meshwright.pipelines.demo import DemoConfig, demo_sequence, run_demo


def test_demo_cli_writes_report_metrics_and_renders(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "meshwright",
            "--quiet",
            "demo",
            "--out",
            str(out),
            "--frames",
            "10",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    assert (out / "report.html").is_file() and (out / "metrics.json").is_file()
    pngs = sorted(out.glob("*.png"))
    non_blank = [p for p in pngs if np.asarray(Image.open(p).convert("L"), dtype=float).std() > 5]
    assert len(non_blank) >= 4
    html = (out / "report.html").read_text()
    for png in ("mesh_iso.png", "mesh_error.png", "trajectory_top.png"):
        assert f'src="{png}"' in html
    assert "is missing" not in html and "run failed" not in html
    config = json.loads((out / "config.json").read_text())
    assert config["pipeline"] == "rgbd" and config["config"]["poses"] == "track"
    assert load(out / "ground_truth.ply").n_faces > 1000
    assert len(load(out / "ground_truth_trajectory.log")) == 10


def test_demo_tracks_and_fuses_against_the_truth(tmp_path: Path) -> None:
    cfg = DemoConfig(n_frames=16, sweep_deg=50.0, width=160, height=120, seed=3, render=False)
    result = run_demo(cfg, tmp_path)
    m = json.loads(result.metrics_path.read_text())
    assert m["tracking"]["frames_placed"] == 16 and m["tracking"]["frames_failed"] == 0
    ate = m["trajectory_accuracy"]["ate_first_frame_aligned"]["rmse"]["value"]
    assert ate < 0.005
    surface = m["surface_accuracy"]["model_to_truth"]
    assert surface["median"]["value"] < 3.0 and surface["median"]["unit"] == "mm"
    mesh = load(tmp_path / "mesh.ply")
    assert mesh.n_faces == m["model"]["triangles"] > 1000 and mesh.vertex_colors is not None
    # the colours come from the images: not one flat colour
    assert mesh.vertex_colors.astype(float).std(axis=0).min() > 5


def test_demo_sequence_is_deterministic() -> None:
    cfg = DemoConfig(n_frames=3, width=96, height=72, seed=1)
    a, ta, _ = demo_sequence(cfg)
    b, tb, _ = demo_sequence(cfg)
    for fa, fb in zip(a.frames, b.frames, strict=True):
        np.testing.assert_array_equal(fa.depth, fb.depth)
        np.testing.assert_array_equal(fa.color, fb.color)
    np.testing.assert_array_equal(ta.as_matrices(), tb.as_matrices())
    assert a.poses is None  # the demo's frames come without poses: they are tracked
