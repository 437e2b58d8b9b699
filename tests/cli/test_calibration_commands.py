"""The calibration and triangulation commands through the real entry point (exit codes)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from meshwright.core.observations import ControlPoints, Observations
from meshwright.io.cameras import read_cameras, write_cameras
from meshwright.io.observations import write_control_points, write_observations
from meshwright.synth import default_scene, photo_set


def run_cli(
    *args: str | Path, cwd: Path | None = None, quiet: bool = True
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "meshwright", *(["--quiet"] if quiet else []), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        cwd=cwd,
    )


@pytest.fixture(scope="module")
def photo_files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("photos")
    ps = photo_set(default_scene(), n_photos=5, n_control=30, pixel_noise=0.5, seed=1)
    obs = Observations.from_arrays(
        ps.observations,
        camera_names=[c.name for c in ps.cameras],
        point_names=list(ps.control_names),
    )
    write_observations(obs, d / "obs.csv")
    write_control_points(ControlPoints(tuple(ps.control_names), ps.control_points), d / "cp.csv")
    write_cameras(list(ps.cameras), d / "truth.json", unit="m")
    return d


@pytest.mark.slow
def test_calibrate_chessboard_on_the_opencv_images(tmp_path: Path, data_dir: Path) -> None:
    images = sorted((data_dir / "calibration/opencv_stereo_chessboard_9x6").glob("left*.jpg"))
    assert images[0].name == "left.jpg"  # 612x459, among the 640x480 board views
    res = run_cli(
        "calibrate",
        "chessboard",
        *images,
        "--pattern",
        "9x6",
        "--square",
        "0.025",
        "--flags",
        "fix-aspect-ratio",
        "--out",
        tmp_path / "cams.json",
    )
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""  # --quiet
    (cam,) = read_cameras(tmp_path / "cams.json")
    assert abs(cam.fx - 535.92) / 535.92 < 0.01
    metrics = json.loads((tmp_path / "cams.metrics.json").read_text())
    assert "RMS" in res.stdout and metrics
    assert abs(metrics["calibration"]["rms"]["value"] - 0.178) < 0.0005
    assert [s["name"] for s in metrics["calibration"]["skipped"]] == ["left.jpg"]
    assert (tmp_path / "cams_report" / "report.html").is_file()
    assert (tmp_path / "cams_report" / "coverage.png").is_file()


def test_odd_image_size_warns_or_with_strict_exits_2(tmp_path: Path, data_dir: Path) -> None:
    folder = data_dir / "calibration/opencv_stereo_chessboard_9x6"
    images = [folder / "left.jpg", *(folder / f"left0{i}.jpg" for i in range(1, 7))]
    res = run_cli("calibrate", "chessboard", *images, "--out", tmp_path / "c.json", quiet=False)
    assert res.returncode == 0, res.stderr
    warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 1 and "left.jpg 612x459" in warnings[0], res.stderr
    out = tmp_path / "s" / "c.json"
    res = run_cli("calibrate", "chessboard", *images, "--out", out, "--strict")
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert lines[0].startswith("error:") and "left.jpg 612x459" in lines[0]
    assert not (tmp_path / "s").exists()


def test_triangulate_and_dlt_commands(photo_files: Path, tmp_path: Path) -> None:
    res = run_cli(
        "triangulate",
        "--cameras",
        photo_files / "truth.json",
        "--observations",
        photo_files / "obs.csv",
        "--out",
        tmp_path / "points.ply",
        "--sigma-px",
        "0.5",
    )
    assert res.returncode == 0, res.stderr
    from meshwright.io import load

    cloud = load(tmp_path / "points.ply")
    assert cloud.attributes["covariance"].shape == (len(cloud), 3, 3)
    assert np.all(np.linalg.eigvalsh(cloud.attributes["covariance"]) > 0)
    res = run_cli(
        "calibrate",
        "dlt",
        "--control",
        photo_files / "cp.csv",
        "--observations",
        photo_files / "obs.csv",
        "--image-size",
        "640x480",
        "--no-iterate",
        "--out",
        tmp_path / "dlt.json",
    )
    assert res.returncode == 0, res.stderr
    assert len(read_cameras(tmp_path / "dlt.json")) == 5
    report = tmp_path / "dlt_report"
    assert (report / "report.html").is_file() and (report / "camera_rms.png").is_file()
    assert sorted(p.name for p in report.glob("residuals_*.png")) == [
        f"residuals_photo_{i:02d}.png" for i in range(5)
    ]


def test_bad_inputs_exit_2_with_one_line(photo_files: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("camera,point,u,v\nphoto_00,p1,nan,3\n")
    cases = [
        (
            "triangulate",
            "--cameras",
            photo_files / "truth.json",
            "--observations",
            bad,
            "--out",
            tmp_path / "p.ply",
        ),
        (
            "calibrate",
            "dlt",
            "--control",
            photo_files / "cp.csv",
            "--observations",
            bad,
            "--image-size",
            "640x480",
            "--out",
            tmp_path / "c.json",
        ),
        (
            "calibrate",
            "chessboard",
            photo_files / "obs.csv",
            "--pattern",
            "9by6",
            "--square",
            "0.025",
            "--out",
            tmp_path / "c.json",
        ),
    ]
    for args in cases:
        res = run_cli(*args)
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert res.returncode == 2, (args, res.stderr)
        assert len(lines) == 1 and lines[0].startswith("error:"), res.stderr
