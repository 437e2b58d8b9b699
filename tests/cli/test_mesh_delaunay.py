"""``mesh delaunay|grid`` commands, run through a throwaway typer app."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.cli.mesh_delaunay import register
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save
from meshwright.io.seedlists import write_edges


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


def _terraces(tmp_path: Path) -> tuple[Path, np.ndarray]:
    xy = np.random.default_rng(0).random((2000, 2))
    pts = np.column_stack([xy, np.where(xy[:, 0] < 0.5, 0.0, 0.3) - 0.2 * np.abs(xy[:, 1] - 0.5)])
    path = tmp_path / "terraces.ply"
    save(PointCloud(pts, unit="m"), path)
    return path, pts


def test_delaunay_with_filters_writes_mesh_and_metrics(app: typer.Typer, tmp_path: Path) -> None:
    src, _ = _terraces(tmp_path)
    out = tmp_path / "out" / "mesh.ply"
    text = _run(
        app,
        [
            "delaunay",
            str(src),
            "--out",
            str(out),
            "--plane",
            "xy",
            "--max-normal-angle",
            "60",
            "--viewpoint",
            "0.5,0.5,3",
            "--max-view-angle",
            "85",
            "--max-edge",
            "0.2",
        ],
    )
    mesh = load(out)
    assert isinstance(mesh, Mesh)
    assert f"{mesh.n_faces} faces" in text
    metrics = json.loads((out.with_name(out.stem + ".metrics.json")).read_text())["delaunay"]
    assert metrics["n_faces"] == mesh.n_faces
    assert metrics["n_points"] == 2000
    assert metrics["removed_max_edge"] > 0  # the wall between the terraces
    assert metrics["unit"] == "m"
    # no kept triangle spans the 0.3 step
    z = mesh.vertices[mesh.faces][:, :, 2]
    assert (np.ptp(z, axis=1) < 0.15).all()


def test_delaunay_with_edg_breaklines(app: typer.Typer, tmp_path: Path) -> None:
    src, _ = _terraces(tmp_path)
    t = np.linspace(0.0, 1.0, 11)
    ridge = np.column_stack([np.full_like(t, 0.25), t, -0.2 * np.abs(t - 0.5)])
    edg = tmp_path / "ridge.edg"
    write_edges(PointCloud(ridge, attributes={"track_id": np.zeros(11, np.int64)}), edg)
    out = tmp_path / "bl.ply"
    _run(app, ["delaunay", str(src), "--out", str(out), "--plane", "xy", "--breaklines", str(edg)])
    metrics = json.loads((out.with_name(out.stem + ".metrics.json")).read_text())["delaunay"]
    assert metrics["n_breaklines"] == 1 and metrics["n_segments"] == 10
    assert load(out).n_vertices == 2011


def test_grid_from_bunny_range_grid(app: typer.Typer, tmp_path: Path, data_dir: Path) -> None:
    src = data_dir / "scans" / "stanford_bunny" / "bun045.ply"
    out = tmp_path / "bun045_grid.ply"
    _run(app, ["grid", str(src), "--out", str(out), "--max-edge", "0.002"])
    mesh = load(out)
    metrics = json.loads((out.with_name(out.stem + ".metrics.json")).read_text())["grid_mesh"]
    assert metrics["grid_shape"] == [400, 512]
    assert metrics["n_valid_cells"] == 40097
    assert metrics["n_faces"] == mesh.n_faces > 70_000


def test_grid_from_organised_pcd(app: typer.Typer, tmp_path: Path) -> None:
    v, u = np.mgrid[0:4, 0:5].astype(np.float64)
    pts = np.column_stack([u.ravel(), -v.ravel(), np.zeros(20)])
    keep = np.arange(20) != 7
    cloud = PointCloud(
        pts[keep],
        colors=np.full((19, 3), 9, np.uint8),
        attributes={"pixel_index": np.arange(20)[keep]},
        meta={"grid_shape": (4, 5)},
    )
    src = tmp_path / "org.pcd"
    save(cloud, src)
    out = tmp_path / "org.ply"
    _run(app, ["grid", str(src), "--out", str(out)])
    mesh = load(out)
    assert mesh.n_faces == 2 * 12 - 4  # cell 7 missing: its four blocks give one triangle each
    assert mesh.vertex_colors is not None and (mesh.vertex_colors == 9).all()


def test_errors(app: typer.Typer, tmp_path: Path) -> None:
    src, _ = _terraces(tmp_path)
    with pytest.raises(FormatError, match="not an organised input"):
        _run(app, ["grid", str(src), "--out", str(tmp_path / "g.ply")])
    with pytest.raises(ValidationError, match="--viewpoint"):
        _run(app, ["delaunay", str(src), "--out", str(tmp_path / "d.ply"), "--viewpoint", "1,2"])
    with pytest.raises(ValidationError, match="--plane"):
        _run(app, ["delaunay", str(src), "--out", str(tmp_path / "d.ply"), "--plane", "yz"])
    with pytest.raises(FormatError, match="no such file"):
        _run(app, ["delaunay", str(tmp_path / "none.ply"), "--out", str(tmp_path / "d.ply")])
    with pytest.raises(FormatError, match="polylines"):
        _run(
            app, ["delaunay", str(src), "--out", str(tmp_path / "d.ply"), "--breaklines", str(src)]
        )
