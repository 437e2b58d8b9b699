"""``meshwright synth photos``: a data set that the DLT and triangulation commands accept,
with the true cameras beside it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from meshwright.cli.app import main
from meshwright.io import load
from meshwright.io.cameras import read_cameras
from meshwright.io.observations import read_control_points, read_observations


def _run(capsys: pytest.CaptureFixture[str], *args: object) -> int:
    try:
        main([str(a) for a in args])
    except SystemExit as exc:
        return int(exc.code or 0)
    finally:
        capsys.readouterr()
    return 0


def test_synth_photos_feed_dlt_and_triangulation(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "ph"
    assert _run(capsys, "synth", "photos", out, "--pixel-noise", "0.3") == 0
    summary = json.loads((out / "dataset.json").read_text())
    assert summary["image_size"] == "640x480" and len(list((out / "photos").glob("*.png"))) == 5
    truth = read_cameras(out / "cameras_true.json")
    obs = read_observations(out / "observations.csv")
    ctrl = read_control_points(out / "points3d.csv")
    assert ctrl.unit == "m" and set(obs.camera_names) == {c.name for c in truth}
    # the measurements are the true projections plus the stated noise
    xyz = dict(zip(ctrl.names, ctrl.xyz, strict=True))
    residuals = []
    for cam in truth:
        idx, uv = obs.for_camera(cam.name)
        world = np.array([xyz[obs.point_names[i]] for i in idx])
        residuals.append(cam.project(world) - uv)
    rms = float(np.sqrt(np.mean(np.concatenate(residuals) ** 2)))
    assert 0.2 < rms < 0.4
    cams = out / "cams.json"
    args = ("calibrate", "dlt", "--control", out / "points3d.csv")
    args += ("--observations", out / "observations.csv", "--image-size", "640x480")
    assert _run(capsys, *args, "--shared-intrinsics", "--out", cams) == 0
    fitted = {c.name: c for c in read_cameras(cams)}
    for cam in truth:
        assert abs(fitted[cam.name].fx - cam.fx) / cam.fx < 0.02
        assert np.linalg.norm(fitted[cam.name].center - cam.center) < 0.01  # metres
    points = tmp_path / "points.ply"
    args = ("triangulate", "--cameras", out / "cameras_true.json")
    assert _run(capsys, *args, "--observations", out / "observations.csv", "--out", points) == 0
    got = load(points)
    nearest = np.min(np.linalg.norm(got.points[:, None] - ctrl.xyz[None], axis=2), axis=1)
    assert len(got) == len(obs.point_names) and np.sqrt(np.mean(nearest**2)) < 0.001
    assert load(out / "scene.ply").n_faces > 1000
