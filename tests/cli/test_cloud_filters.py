"""``cloud crop|downsample|denoise`` commands, run through a throwaway typer app."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.cli.cloud_filters import register
from meshwright.cloud.downsample import voxel_downsample
from meshwright.core.errors import MeshwrightError
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save
from meshwright.synth import default_scene


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    cloud_app = typer.Typer()
    register(cloud_app)
    return cloud_app


@pytest.fixture()
def scene_file(tmp_path: Path) -> tuple[Path, PointCloud]:
    cloud = default_scene().sample_surface(3_000, seed=8)
    rng = np.random.default_rng(2)
    outliers = rng.uniform([-0.7, -0.7, 0.05], [0.7, 0.7, 0.4], (60, 3))
    noisy = PointCloud.concatenate([cloud.select(np.arange(3_000)), PointCloud(outliers, unit="m")])
    path = tmp_path / "scene.ply"
    save(noisy, path)
    return path, load(path)


def _run(app: typer.Typer, args: list[str]) -> str:
    result = CliRunner().invoke(app, args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert result.exit_code == 0, result.output
    return result.output


def test_crop_box_and_sphere(app: typer.Typer, scene_file, tmp_path: Path) -> None:
    path, cloud = scene_file
    out = tmp_path / "crop" / "box.ply"
    text = _run(app, ["crop", str(path), "--box", "-0.2,-0.2,-1,0.2,0.2,1", "--out", str(out)])
    kept = load(out)
    p = cloud.points
    expected = np.all((p >= [-0.2, -0.2, -1]) & (p <= [0.2, 0.2, 1]), axis=1)
    assert len(kept) == int(expected.sum()) and "kept" in text
    metrics = json.loads((out.with_name(out.stem + ".metrics.json")).read_text())
    assert metrics["crop"]["kept"] == len(kept)
    out2 = tmp_path / "sphere.ply"
    _run(
        app, ["crop", str(path), "--sphere", "0.15,0.14,0.06,0.07", "--out", str(out2), "--invert"]
    )
    inside = np.linalg.norm(p - [0.15, 0.14, 0.06], axis=1) <= 0.07
    assert len(load(out2)) == int((~inside).sum())


def test_downsample_modes(app: typer.Typer, scene_file, tmp_path: Path) -> None:
    path, cloud = scene_file
    out = tmp_path / "v.ply"
    _run(app, ["downsample", str(path), "--voxel", "0.02", "--out", str(out)])
    assert len(load(out)) == len(voxel_downsample(cloud, 0.02)[0])
    for option, value in (("--grid", "0.03"), ("--random", "500"), ("--even", "200")):
        out = tmp_path / f"d{option[2:]}.ply"
        _run(app, ["downsample", str(path), option, value, "--out", str(out)])
        n = len(load(out))
        assert n == int(value) if option != "--grid" else 0 < n < len(cloud)
        metrics = json.loads((out.with_name(out.stem + ".metrics.json")).read_text())
        assert metrics["downsample"]["method"] == option[2:]


def test_denoise_methods(app: typer.Typer, scene_file, tmp_path: Path) -> None:
    path, cloud = scene_file
    for extra in (
        ["--method", "statistical", "--k", "8"],
        ["--method", "radius", "--radius", "0.03"],
        ["--method", "isolated", "--max-distance", "0.025"],
    ):
        out = tmp_path / f"{extra[1]}.ply"
        removed = tmp_path / f"{extra[1]}_removed.ply"
        _run(app, ["denoise", str(path), *extra, "--out", str(out), "--removed", str(removed)])
        kept, gone = load(out), load(removed)
        assert len(kept) + len(gone) == len(cloud)
        assert len(gone) >= 40  # most of the 60 planted outliers (6 cm spacing and more)


def test_bad_options(app: typer.Typer, scene_file, tmp_path: Path) -> None:
    path, _ = scene_file
    out = str(tmp_path / "x.ply")
    with pytest.raises(MeshwrightError, match="exactly one"):
        _run(app, ["crop", str(path), "--out", out])
    with pytest.raises(MeshwrightError, match="6 comma-separated"):
        _run(app, ["crop", str(path), "--box", "1,2,3", "--out", out])
    with pytest.raises(MeshwrightError, match="comma-separated numbers"):
        _run(app, ["crop", str(path), "--sphere", "a,b,c,d", "--out", out])
    with pytest.raises(MeshwrightError, match="exactly one"):
        _run(app, ["downsample", str(path), "--voxel", "1", "--random", "3", "--out", out])
    with pytest.raises(MeshwrightError, match="`--voxel` must be a finite length > 0"):
        _run(app, ["downsample", str(path), "--voxel", "0", "--out", out])
    with pytest.raises(MeshwrightError, match="needs `--radius`"):
        _run(app, ["denoise", str(path), "--method", "radius", "--out", out])
    with pytest.raises(MeshwrightError, match="`--method`"):
        _run(app, ["denoise", str(path), "--method", "median", "--out", out])
    assert not Path(out).exists()
