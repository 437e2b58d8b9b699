"""End-to-end: the demo (README command) writes a report, metrics and renders that make sense."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from meshwright.io import load
from meshwright.pipelines.demo import DemoConfig, run_demo


def test_demo_cli_writes_report_metrics_and_renders(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    res = subprocess.run(
        [sys.executable, "-m", "meshwright", "--quiet", "demo", "--out", str(out), "--frames", "2"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    assert (out / "report.html").is_file() and (out / "metrics.json").is_file()
    pngs = sorted(out.glob("*.png"))
    assert pngs
    non_blank = [p for p in pngs if np.asarray(Image.open(p).convert("L"), dtype=float).std() > 5]
    assert len(non_blank) >= 3
    html = (out / "report.html").read_text()
    for png in ("truth_iso.png", "cloud_error.png"):
        assert f'src="{png}"' in html
    assert "is missing" not in html and "run failed" not in html
    config = json.loads((out / "config.json").read_text())
    assert config["config"]["n_frames"] == 2


def test_demo_accuracy_matches_the_simulated_noise(tmp_path: Path) -> None:
    result = run_demo(DemoConfig(n_frames=2, width=160, height=120, seed=3), tmp_path)
    m = json.loads(result.metrics_path.read_text())
    model = m["sensor"]["depth_noise_model"]["value"]
    measured = m["sensor"]["depth_noise_measured"]["value"]
    assert abs(measured - model) / model < 0.1
    # distance to the surface is at most the error along the ray
    rms = m["cloud"]["accuracy"]["rms"]["value"]
    assert 0.3 * model < rms <= 1.05 * measured
    cloud = load(tmp_path / "cloud.ply")
    assert len(cloud) == m["cloud"]["points"]
    stored_rms_mm = 1000.0 * np.sqrt(np.mean(cloud.attributes["error"] ** 2))
    assert abs(stored_rms_mm - rms) < 1e-3 * rms
    mesh = load(tmp_path / "mesh_frame0.ply")
    assert mesh.n_faces == m["mesh_frame0"]["faces"] > 1000


def test_demo_is_deterministic(tmp_path: Path) -> None:
    cfg = DemoConfig(n_frames=2, width=96, height=72, seed=1)
    a = json.loads(run_demo(cfg, tmp_path / "a").metrics_path.read_text())
    b = json.loads(run_demo(cfg, tmp_path / "b").metrics_path.read_text())
    a.pop("run"), b.pop("run")
    assert a == b
