"""``meshwright mesh hull``: the visual hull of a sphere photographed against black by eight
cameras contains the sphere, and projects onto each photo's silhouette."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshwright.core.mesh import Mesh
from meshwright.io import load
from meshwright.io._images import encode_png
from meshwright.io.cameras import write_cameras
from meshwright.synth.mesh_photos import cameras_around, mesh_photos, render_mesh_colours
from tests.cli.runner import run


def test_hull_of_a_photographed_sphere(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.1)
    sphere = Mesh(
        np.asarray(ball.vertices),
        np.asarray(ball.faces),
        vertex_colors=np.full((len(ball.vertices), 3), 220, np.uint8),
        unit="m",
    )
    cams = cameras_around(sphere, 8, width=320, height=240, elevations_deg=(35.0, -35.0))
    shots = mesh_photos(sphere, cams, gains=[1.0] * 8, noise=0.5, seed=0)
    photos = []
    for cam, image in zip(shots.cameras, shots.images, strict=True):
        photos.append(tmp_path / f"{cam.name}.png")
        photos[-1].write_bytes(encode_png(image))
    write_cameras(list(shots.cameras), tmp_path / "cams.json", unit="m")
    out = tmp_path / "hull.ply"
    code, _, err = run(capsys, "mesh", "hull", "--images", *photos, "--cameras",
                       tmp_path / "cams.json", "--resolution", "64", "--out", out)  # fmt: skip
    assert code == 0, err
    hull = load(out)
    r = np.linalg.norm(hull.vertices, axis=1)
    voxel = 0.2 * 1.1 / 64  # the box is a little larger than the sphere
    assert r.min() > 0.1 - 2 * voxel, "the hull contains the sphere"
    for cam, silhouette in zip(shots.cameras, shots.masks, strict=True):
        white = np.full((hull.n_vertices, 3), 255, np.uint8)
        _, seen = render_mesh_colours(hull.replace(vertex_colors=white), cam)
        iou = (seen & silhouette).sum() / (seen | silhouette).sum()
        assert iou > 0.95, (cam.name, iou)
    metrics = json.loads((tmp_path / "hull.metrics.json").read_text())["hull"]
    assert metrics["photos"] == 8 and metrics["cameras_matched_by"] == "name"
    write_cameras(list(shots.cameras)[:2], tmp_path / "two.json", unit="m")
    code, _, err = run(capsys, "mesh", "hull", "--images", *photos[:3], "--cameras",
                       tmp_path / "two.json", "--out", tmp_path / "x.ply")  # fmt: skip
    assert code == 2 and "do not fit the 3 photos" in err and not (tmp_path / "x.ply").exists()
