"""``mesh poisson|bpa`` commands, run through a throwaway typer app."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.cli.mesh_poisson import register
from meshwright.core.errors import FormatError, MeshwrightError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    mesh_app = typer.Typer()
    register(mesh_app)
    return mesh_app


def _sphere(n: int, seed: int = 0) -> np.ndarray:
    p = np.random.default_rng(seed).normal(size=(n, 3))
    return 0.05 * p / np.linalg.norm(p, axis=1, keepdims=True)


@pytest.fixture()
def cap_file(tmp_path: Path) -> Path:
    """An open cap of a 50 mm sphere (metres), no normals: Poisson must trim the rest."""
    p = _sphere(4000)
    path = tmp_path / "cap.ply"
    save(PointCloud(p[p[:, 2] > 0.02], unit="m"), path)
    return path


def _run(app: typer.Typer, args: list[str]) -> str:
    result = CliRunner().invoke(app, args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert result.exit_code == 0, result.output
    return result.output


def test_poisson_command_trims_and_writes_metrics(
    app: typer.Typer, cap_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out" / "cap_mesh.ply"
    text = _run(
        app,
        ["poisson", str(cap_file), "--out", str(out), "--depth", "6", "--viewpoint", "0,0,1"],
    )
    assert "trimmed (both)" in text
    mesh = load(out)
    assert isinstance(mesh, Mesh) and mesh.n_faces > 0
    assert mesh.vertices[:, 2].min() > 0.01  # the invented rest of the sphere is gone
    assert "density" in mesh.vertex_attributes
    metrics = json.loads((out.with_name(out.stem + ".metrics.json")).read_text())["poisson"]
    assert metrics["n_faces"] == mesh.n_faces
    assert metrics["normals"] == "estimated+viewpoint"
    assert metrics["viewpoint"] == [0.0, 0.0, 1.0]
    assert metrics["max_distance"]["unit"] == "m"
    assert metrics["removed_by_density"] + metrics["removed_by_distance"] > 0


def test_poisson_without_trimming_keeps_the_closed_surface(
    app: typer.Typer, cap_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "raw.ply"
    _run(app, ["poisson", str(cap_file), "--out", str(out), "--depth", "5", "--trim", "none"])
    metrics = json.loads((out.with_name(out.stem + ".metrics.json")).read_text())["poisson"]
    assert metrics["n_faces"] == metrics["n_faces_raw"]
    assert metrics["density_threshold"] is None


def test_poisson_from_a_mesh_uses_its_vertices_and_face_normals(
    app: typer.Typer, tmp_path: Path
) -> None:
    from meshwright.surface.ball_pivoting import ball_pivoting_mesh

    p = _sphere(2000, seed=1)
    src = tmp_path / "sphere_mesh.ply"
    save(ball_pivoting_mesh(PointCloud(p, normals=p / 0.05)).replace(vertex_normals=None), src)
    out = tmp_path / "poisson.ply"
    _run(app, ["poisson", str(src), "--out", str(out), "--depth", "5", "--trim", "density"])
    mesh = load(out)
    r = np.linalg.norm(mesh.vertices, axis=1)
    assert np.abs(r - 0.05).max() < 0.003
    metrics = json.loads((out.with_name(out.stem + ".metrics.json")).read_text())["poisson"]
    assert metrics["normals"] == "given"


def test_bpa_command(app: typer.Typer, tmp_path: Path) -> None:
    p = _sphere(2000, seed=2)
    src = tmp_path / "sphere.ply"
    save(PointCloud(p, normals=p / 0.05, unit="m"), src)
    out = tmp_path / "bpa.ply"
    text = _run(app, ["bpa", str(src), "--out", str(out)])
    mesh = load(out)
    assert mesh.n_vertices == 2000 and "boundary edges" in text
    metrics = json.loads((out.with_name(out.stem + ".metrics.json")).read_text())["bpa"]
    assert metrics["n_faces"] == mesh.n_faces
    assert metrics["n_boundary_edges"] <= 0.01 * mesh.n_faces
    assert [r["unit"] for r in metrics["radii"]] == ["m"] * 3
    out2 = tmp_path / "bpa_small.ply"
    _run(app, ["bpa", str(src), "--out", str(out2), "--radii", "0.003,0.006"])
    metrics = json.loads((tmp_path / "bpa_small.metrics.json").read_text())["bpa"]
    assert [r["value"] for r in metrics["radii"]] == [0.003, 0.006]


def _fails(app: typer.Typer, args: list[str]) -> BaseException:
    result = CliRunner().invoke(app, args)
    assert result.exception is not None
    return result.exception


def test_bad_input(app: typer.Typer, cap_file: Path, tmp_path: Path) -> None:
    out = str(tmp_path / "x.ply")
    exc = _fails(app, ["poisson", str(cap_file), "--out", out, "--trim", "bubbles"])
    assert isinstance(exc, ValidationError) and "`--trim`" in str(exc)
    exc = _fails(app, ["poisson", str(cap_file), "--out", out, "--viewpoint", "0,1"])
    assert isinstance(exc, ValidationError) and "`--viewpoint` needs 3" in str(exc)
    exc = _fails(app, ["bpa", str(cap_file), "--out", out, "--radii", "a,b"])
    assert isinstance(exc, ValidationError) and "`--radii`" in str(exc)
    broken = tmp_path / "broken.ply"
    broken.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 5\n")
    exc = _fails(app, ["poisson", str(broken), "--out", out])
    assert isinstance(exc, FormatError)
    few = tmp_path / "few.ply"
    save(PointCloud(_sphere(5)), few)
    exc = _fails(app, ["bpa", str(few), "--out", out])
    assert isinstance(exc, MeshwrightError) and "at least 10 points" in str(exc)
    assert not (tmp_path / "x.ply").exists()
