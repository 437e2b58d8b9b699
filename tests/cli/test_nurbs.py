"""``nurbs fit``, run through a throwaway typer app."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.cli.nurbs import app as nurbs_app
from meshwright.cli.nurbs import register
from meshwright.core.errors import FormatError, MeshwrightError, TooFewPointsError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save
from meshwright.surface.bspline import NurbsSurface, evaluate
from meshwright.surface.nurbs import read_surface_json


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    sub = typer.Typer()

    @sub.callback()
    def _group() -> None:  # keep ``fit`` a subcommand, as under ``meshwright nurbs``
        """Throwaway group."""

    register(sub)
    return sub


@pytest.fixture()
def cloud_file(tmp_path: Path) -> Path:
    rng = np.random.default_rng(0)
    gx, gy = np.meshgrid(np.linspace(0, 0.074, 4), np.linspace(0, 0.054, 4), indexing="ij")
    true = NurbsSurface.bspline(np.dstack([gx, gy, rng.uniform(0, 0.012, (4, 4))]))
    pts = evaluate(true, rng.uniform(0, 1, (300, 2))) + rng.normal(0, 1e-5, (300, 3))
    path = tmp_path / "plate.ply"
    save(PointCloud(pts, unit="m"), path)
    return path


def _run(app: typer.Typer, args: list[str]) -> str:
    result = CliRunner().invoke(app, args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert result.exit_code == 0, result.output
    return result.output


def test_fit_writes_surface_sampled_mesh_and_metrics(
    app: typer.Typer, cloud_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "fit"
    text = _run(
        app,
        [
            "fit", str(cloud_file), "--out", str(out), "--control", "4,4",
            "--iterations", "10", "--samples", "20,15",
        ],
    )  # fmt: skip
    assert "RMS" in text and "surface.json" in text
    surface = read_surface_json(out / "surface.json")
    assert surface.shape == (4, 4) and surface.degree_u == 3
    mesh = load(out / "sampled.ply")
    assert isinstance(mesh, Mesh) and mesh.n_vertices == 300 and mesh.n_faces == 2 * 19 * 14
    m = json.loads((out / "metrics.json").read_text())["nurbs_fit"]
    assert m["rms"]["unit"] == "m" and m["n_points"] == 300
    assert m["rms"]["value"] <= m["rms_before_lm"]["value"]
    assert m["rms"]["value"] < 3e-5  # noise 1e-5 m per coordinate
    assert m["lm_iterations"] >= 1 and len(m["lm_cost_history"]) >= 2
    assert m["optimize"] is True and m["n_control"] == [4, 4]


def test_fit_without_optimization(app: typer.Typer, cloud_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "lin"
    _run(
        app,
        [
            "fit", str(cloud_file), "--out", str(out), "--control", "5", "--no-optimize",
            "--smoothing", "1e-4", "--knots", "uniform",
        ],
    )  # fmt: skip
    m = json.loads((out / "metrics.json").read_text())["nurbs_fit"]
    assert m["lm_iterations"] == 0 and m["rms"] == m["rms_before_lm"]
    assert m["n_control"] == [5, 5] and m["smoothing"] == 1e-4 and m["knots"] == "uniform"


def test_fit_bad_input(app: typer.Typer, cloud_file: Path, tmp_path: Path) -> None:
    out = str(tmp_path / "x")
    with pytest.raises(MeshwrightError, match="--control"):
        _run(app, ["fit", str(cloud_file), "--out", out, "--control", "a,b"])
    with pytest.raises(MeshwrightError, match="--samples"):
        _run(app, ["fit", str(cloud_file), "--out", out, "--samples", "1,2,3"])
    with pytest.raises(TooFewPointsError, match="30 x 30 control net"):
        _run(app, ["fit", str(cloud_file), "--out", out, "--control", "30"])
    with pytest.raises(MeshwrightError, match="degree"):
        _run(app, ["fit", str(cloud_file), "--out", out, "--degree", "12"])
    with pytest.raises(MeshwrightError, match="weight_constraint"):
        _run(
            app,
            ["fit", str(cloud_file), "--out", out, "--control", "4", "--weight-constraint", "x"],
        )
    with pytest.raises(FormatError, match="no such file"):
        _run(app, ["fit", str(tmp_path / "missing.ply"), "--out", out])


def test_module_app_has_the_fit_command() -> None:
    result = CliRunner().invoke(nurbs_app, ["fit", "--help"])  # the module's own app
    assert (
        result.exit_code == 0 and "--control" in result.output and "--no-optimize" in result.output
    )
