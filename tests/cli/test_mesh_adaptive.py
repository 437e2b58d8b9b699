"""``mesh resample|adaptive|nodal`` commands, run through a throwaway typer app."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.cli.mesh_adaptive import register
from meshwright.core.errors import MeshwrightError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    mesh_app = typer.Typer()
    register(mesh_app)
    return mesh_app


@pytest.fixture()
def relief_file(tmp_path: Path) -> tuple[Path, PointCloud]:
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 40, (6000, 2))
    z = 4.0 * np.exp(-((xy - 20) ** 2).sum(axis=1) / 50.0)
    cloud = PointCloud(np.column_stack([xy, z]), unit="mm")
    path = tmp_path / "relief.ply"
    save(cloud, path)
    return path, cloud


def _run(app: typer.Typer, args: list[str]) -> str:
    result = CliRunner().invoke(app, args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert result.exit_code == 0, result.output
    return result.output


def _metrics(out: Path) -> dict:
    return json.loads((out.with_name(out.stem + ".metrics.json")).read_text())


def test_resample(app: typer.Typer, relief_file, tmp_path: Path) -> None:
    path, _ = relief_file
    out = tmp_path / "a" / "resampled.ply"
    text = _run(
        app,
        [
            "resample",
            str(path),
            "--out",
            str(out),
            "--spacing",
            "2",
            "--deviation",
            "0.5",
            "--plane",
            "xy",
        ],
    )
    mesh = load(out)
    assert isinstance(mesh, Mesh) and mesh.n_faces > 0 and "resample:" in text
    m = _metrics(out)["resample"]
    assert m["n_faces"] == mesh.n_faces and m["spacing"] == {"value": 2.0, "unit": "mm"}
    assert m["plane"] == "xy" and m["n_rejected"] == 0


def test_adaptive(app: typer.Typer, relief_file, tmp_path: Path) -> None:
    path, _ = relief_file
    out = tmp_path / "adaptive.ply"
    text = _run(
        app,
        [
            "adaptive",
            str(path),
            "--out",
            str(out),
            "--max-deviation",
            "0.05",
            "--initial-spacing",
            "8",
            "--plane",
            "0,0,1",
        ],
    )
    mesh = load(out)
    m = _metrics(out)["adaptive"]
    assert m["converged"] is True and m["max_deviation"]["value"] <= 0.05
    assert m["n_faces"] == mesh.n_faces > m["n_rough_faces"] and "converged" in text


def test_nodal_from_mesh_input(app: typer.Typer, relief_file, tmp_path: Path) -> None:
    path, cloud = relief_file
    out = tmp_path / "nodal.ply"
    _run(app, ["nodal", str(path), "--out", str(out), "--spacing", "3"])
    mesh = load(out)
    m = _metrics(out)["nodal"]
    assert m["n_nodes"] == mesh.n_vertices and m["rms"]["unit"] == "mm"
    # every vertex is a cloud point
    d = np.abs(mesh.vertices[:, None, :2] - cloud.points[None, :, :2]).sum(axis=2).min(axis=1)
    assert d.max() < 1e-5
    # a mesh as input: its vertices are meshed again
    out2 = tmp_path / "again.ply"
    _run(app, ["nodal", str(out), "--out", str(out2), "--spacing", "6", "--depth", "fit"])
    assert load(out2).n_faces > 0 and _metrics(out2)["nodal"]["depth"] == "fit"


def test_bad_input(app: typer.Typer, relief_file, tmp_path: Path) -> None:
    path, _ = relief_file
    out = tmp_path / "x.ply"
    with pytest.raises(MeshwrightError, match="`--spacing` must be a finite length > 0"):
        _run(app, ["resample", str(path), "--out", str(out), "--spacing", "0"])
    with pytest.raises(MeshwrightError, match="`--plane`"):
        _run(app, ["nodal", str(path), "--out", str(out), "--spacing", "2", "--plane", "1,2"])
    with pytest.raises(MeshwrightError, match="`--max-deviation` must be a finite length > 0"):
        _run(app, ["adaptive", str(path), "--out", str(out), "--max-deviation", "-1"])
    with pytest.raises(MeshwrightError, match="no such file"):
        _run(app, ["nodal", str(tmp_path / "missing.ply"), "--out", str(out), "--spacing", "2"])
    line = tmp_path / "line.ply"
    save(PointCloud(np.column_stack([np.arange(9.0)] * 3)), line)
    with pytest.raises(MeshwrightError, match="line"):
        _run(app, ["nodal", str(line), "--out", str(out), "--spacing", "2"])
    assert not out.exists()
