"""``mesh fill-holes|despike|smooth|decimate`` commands, run through a throwaway typer app."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
import typer
from typer.testing import CliRunner

from meshwright.cli.mesh_edit import register
from meshwright.core.errors import DegenerateGeometryError, FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save
from meshwright.surface.topology import boundary_loops, is_watertight


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    mesh_app = typer.Typer()
    register(mesh_app)
    return mesh_app


def _run(app: typer.Typer, args: list[str]) -> str:
    result = CliRunner().invoke(app, args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert result.exit_code == 0, result.output
    return result.output


def _metrics(out: Path) -> dict:
    return json.loads((out.with_name(out.stem + ".metrics.json")).read_text())


@pytest.fixture()
def holed_sphere(tmp_path: Path) -> Path:
    s = trimesh.creation.icosphere(subdivisions=3)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    fc = v[f].mean(axis=1)
    drop = (np.linalg.norm(fc - [0, 0, 1], axis=1) < 0.2) | (
        np.linalg.norm(fc - [0, 0, -1], axis=1) < 0.5
    )
    path = tmp_path / "holed.ply"
    save(Mesh(v, f[~drop]), path)
    return path


@pytest.fixture()
def noisy_sphere(tmp_path: Path) -> Path:
    rng = np.random.default_rng(0)
    s = trimesh.creation.icosphere(subdivisions=3)
    v = np.asarray(s.vertices) + rng.normal(0, 0.01, (len(s.vertices), 3))
    v[[5, 50, 500]] *= 1.3  # three spikes
    path = tmp_path / "noisy.ply"
    save(Mesh(v, np.asarray(s.faces)), path)
    return path


def test_fill_holes_with_a_limit(app: typer.Typer, holed_sphere: Path, tmp_path: Path) -> None:
    out = tmp_path / "out" / "filled.ply"
    text = _run(app, ["fill-holes", str(holed_sphere), "--out", str(out), "--max-hole-edges", "20"])
    assert "2 holes found, 1 filled, 1 left open" in text and "left open:" in text
    assert len(boundary_loops(load(out).faces)) == 1
    m = _metrics(out)["fill_holes"]
    assert (m["n_holes_found"], m["n_holes_filled"], m["n_holes_left"]) == (2, 1, 1)
    assert m["holes"][0]["filled"] is False and m["max_hole_edges"] == 20
    out2 = tmp_path / "all.ply"
    text = _run(app, ["fill-holes", str(holed_sphere), "--out", str(out2), "--fill-border"])
    assert "2 filled" in text
    assert is_watertight(load(out2).faces)


def test_despike_and_smooth(app: typer.Typer, noisy_sphere: Path, tmp_path: Path) -> None:
    out = tmp_path / "despiked.ply"
    text = _run(app, ["despike", str(noisy_sphere), "--out", str(out)])
    assert "3 of 642 vertices moved back" in text
    fixed = load(out)
    assert np.abs(np.linalg.norm(fixed.vertices[[5, 50, 500]], axis=1) - 1).max() < 0.05
    assert _metrics(out)["despike"]["n_fixed"] == 3
    out2 = tmp_path / "smooth.ply"
    text = _run(
        app,
        [
            "smooth",
            str(out),
            "--out",
            str(out2),
            "--method",
            "laplacian",
            "--iterations",
            "5",
            "--max-deviation",
            "0.004",
        ],
    )
    assert "smooth (laplacian, 5 iterations)" in text
    moved = np.linalg.norm(load(out2).vertices - fixed.vertices, axis=1)
    assert moved.max() <= 0.004 * (1 + 1e-6)
    m = _metrics(out2)["smooth"]
    assert m["method"] == "laplacian" and m["max_deviation"] == 0.004


def test_decimate(app: typer.Typer, noisy_sphere: Path, tmp_path: Path) -> None:
    out = tmp_path / "small.ply"
    text = _run(app, ["decimate", str(noisy_sphere), "--out", str(out), "--target-faces", "300"])
    assert "1280 -> " in text
    assert abs(load(out).n_faces - 300) <= 10
    m = _metrics(out)["decimate"]
    assert m["n_faces_in"] == 1280 and m["from_reference"]["max"] > 0 and m["hausdorff"] > 0
    _run(app, ["decimate", str(noisy_sphere), "--out", str(out), "--ratio", "0.5"])
    assert _metrics(out)["decimate"]["face_ratio"] == pytest.approx(0.5, abs=0.02)


def test_bad_input(app: typer.Typer, noisy_sphere: Path, tmp_path: Path) -> None:
    out = tmp_path / "x.ply"
    with pytest.raises(ValidationError, match="exactly one"):
        _run(app, ["decimate", str(noisy_sphere), "--out", str(out)])
    with pytest.raises(ValidationError, match="--method"):
        _run(app, ["smooth", str(noisy_sphere), "--out", str(out), "--method", "gauss"])
    cloud = tmp_path / "cloud.ply"
    save(PointCloud(np.random.default_rng(0).normal(size=(10, 3))), cloud)
    with pytest.raises(FormatError, match="not a triangle mesh"):
        _run(app, ["fill-holes", str(cloud), "--out", str(out)])
    fin = tmp_path / "fin.ply"
    save(
        Mesh([*np.eye(3).tolist(), [1.0, 1, 1], [2, 2, 2]], [[0, 1, 2], [1, 0, 3], [0, 1, 4]]), fin
    )
    with pytest.raises(DegenerateGeometryError, match="edge-manifold"):
        _run(app, ["smooth", str(fin), "--out", str(out)])
    broken = tmp_path / "broken.ply"
    broken.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\n")
    with pytest.raises(FormatError):
        _run(app, ["despike", str(broken), "--out", str(out)])
    nan = tmp_path / "nan.ply"
    nan.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
        "end_header\nnan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
    )
    with pytest.raises(FormatError, match="non-finite"):
        _run(app, ["fill-holes", str(nan), "--out", str(out)])
    assert not out.exists()
