"""``mesh repair`` through typer's CliRunner and, on real meshes, the installed entry point."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.cli import mesh_repair
from meshwright.core.errors import FormatError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save
from meshwright.surface.quality import mesh_quality


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    root = typer.Typer()
    mesh_app = typer.Typer()
    mesh_repair.register(mesh_app)
    root.add_typer(mesh_app, name="mesh")
    return root


def test_repair_splits_a_bow_tie_and_drops_a_small_part(app: typer.Typer, tmp_path: Path) -> None:
    v = np.array(
        [[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0], [9, 9, 9], [9.01, 9, 9],
         [9, 9.01, 9], [3, 3, 3]]
    )  # fmt: skip
    faces = np.array([[0, 1, 2], [0, 3, 4], [5, 6, 7], [0, 1, 2]])
    src = tmp_path / "bow.ply"
    save(Mesh(v, faces, unit="m"), src)
    out = tmp_path / "fixed.ply"
    args = ["mesh", "repair", str(src), "--out", str(out), "--min-component-area", "0.01"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "manifold False -> True" in result.output
    assert "non-manifold vertices split 1" in result.output
    assert "duplicate faces removed 1" in result.output
    fixed = load(out)
    assert isinstance(fixed, Mesh) and fixed.n_faces == 2 and fixed.n_vertices == 6
    assert mesh_quality(fixed).is_manifold
    metrics = json.loads(out.with_name("fixed.metrics.json").read_text())
    assert metrics["command"] == "mesh repair" and metrics["status"] == "ok"
    fixes = metrics["repair"]["fixes"]
    assert fixes["non_manifold_vertices"] == 1 and fixes["split_vertices_added"] == 1
    assert fixes["duplicate_faces"] == 1 and fixes["small_components"] == 1
    assert fixes["unreferenced_vertices"] == 4  # the small part's three and the lone vertex
    assert metrics["repair"]["before"]["is_manifold"] is False
    assert metrics["repair"]["after"]["is_manifold"] is True


def test_repair_refuses_a_point_cloud_and_a_merge_distance_beyond_the_data(
    app: typer.Typer, tmp_path: Path
) -> None:
    cloud = tmp_path / "c.xyz"
    save(PointCloud(np.random.default_rng(0).random((20, 3))), cloud)
    out = tmp_path / "o.ply"
    result = CliRunner().invoke(app, ["mesh", "repair", str(cloud), "--out", str(out)])
    assert isinstance(result.exception, FormatError) and not out.exists()
    square = tmp_path / "sq.ply"
    save(Mesh(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]])), square)
    result = CliRunner().invoke(
        app, ["mesh", "repair", str(square), "--out", str(out), "--merge-distance", "10"]
    )
    assert "--merge-distance 10 is larger than the data" in str(result.exception)
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cow.obj", "beetle.obj"])
def test_real_meshes_come_out_manifold(data_dir: Path, tmp_path: Path, name: str) -> None:
    out = tmp_path / "fixed.ply"
    src = data_dir / "meshes/common3d" / name
    res = subprocess.run(
        [sys.executable, "-m", "meshwright", "mesh", "repair", str(src), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    assert "manifold False -> True" in res.stdout
    assert mesh_quality(load(out)).is_manifold
