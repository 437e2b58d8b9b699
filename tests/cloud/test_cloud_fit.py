"""``meshwright cloud fit``: parameters, RMS and std devs in OUT.json and OUT-stem.metrics.json."""

from __future__ import annotations

import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.cli.cloud_fit import register
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.io import save


def make_app() -> typer.Typer:
    app = typer.Typer()

    @app.callback()
    def _cloud() -> None:
        """Throwaway ``cloud`` group."""

    register(app)
    return app


@pytest.fixture
def sphere_file(tmp_path):
    rng = np.random.default_rng(0)
    d = rng.normal(size=(700, 3))
    pts = np.array([1.0, 2.0, 3.0]) + 0.5 * d / np.linalg.norm(d, axis=1)[:, None]
    pts += rng.normal(scale=1e-3, size=pts.shape)
    pts = np.concatenate([pts, rng.uniform(0, 4, size=(300, 3))])
    path = tmp_path / "ball.ply"
    save(PointCloud(pts, unit="m"), path)
    return path


def test_fit_sphere_ransac_writes_json_and_metrics(sphere_file, tmp_path) -> None:
    out = tmp_path / "run" / "sphere.json"
    out.parent.mkdir()
    args = ["fit", str(sphere_file), "--shape", "sphere", "--ransac", "0.004", "--out", str(out)]
    result = CliRunner().invoke(make_app(), args)
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["shape"] == "sphere" and data["method"] == "ransac"
    assert data["parameters"]["radius"] == pytest.approx(0.5, abs=5e-4)
    np.testing.assert_allclose(data["parameters"]["center"], [1, 2, 3], atol=5e-4)
    assert 0 < data["parameters"]["std"]["radius"] < 1e-4
    assert data["rms"]["unit"] == "m" and data["rms"]["value"] == pytest.approx(1e-3, rel=0.2)
    assert 690 <= data["inliers"] <= 720
    metrics = json.loads((out.parent / "sphere.metrics.json").read_text())
    assert metrics["fit"]["parameters"]["radius"] == data["parameters"]["radius"]
    assert f"radius: {data['parameters']['radius']:.6g} ± " in result.output
    assert result.output.rstrip().endswith(" m") and "RMS" in result.output


@pytest.mark.parametrize("shape", ["plane", "line", "sphere", "circle", "cylinder"])
def test_fit_least_squares_every_shape(sphere_file, tmp_path, shape) -> None:
    out = tmp_path / f"{shape}.json"
    result = CliRunner().invoke(
        make_app(), ["fit", str(sphere_file), "--shape", shape, "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["method"] == "lsq" and data["points"] == 1000
    assert set(data["parameters"]["std"]) <= set(data["parameters"])


def test_fit_bad_shape_and_degenerate_input(sphere_file, tmp_path) -> None:
    out = tmp_path / "x.json"
    result = CliRunner().invoke(
        make_app(), ["fit", str(sphere_file), "--shape", "cone", "--out", str(out)]
    )
    assert isinstance(result.exception, ValidationError)
    assert "cone" in str(result.exception)
    flat = tmp_path / "same.ply"
    save(PointCloud(np.ones((10, 3))), flat)
    result = CliRunner().invoke(make_app(), ["fit", str(flat), "--out", str(out)])
    assert isinstance(result.exception, DegenerateGeometryError)
    assert not out.exists()
