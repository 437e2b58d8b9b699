"""``meshwright calibrate dlt`` through typer's CliRunner on a throwaway app."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import typer
from PIL import Image
from typer.testing import CliRunner

from meshwright.cli.calibrate_dlt import image_sizes_from_folder, parse_image_size, register
from meshwright.core.errors import (
    FormatError,
    MeshwrightError,
    TooFewPointsError,
    ValidationError,
)
from meshwright.io.cameras import read_cameras_and_unit
from meshwright.io.observations import write_control_points, write_observations
from meshwright.report.metrics import read_metrics
from tests.geometry.dlt_scenes import DISTORTION, observe, scene_cameras, scene_points


def _app() -> typer.Typer:
    root = typer.Typer()
    calibrate = typer.Typer()
    register(calibrate)
    root.add_typer(calibrate, name="calibrate")
    return root


def _files(tmp_path: Path, noise: float = 0.0, dist: tuple[float, ...] | None = None) -> list[str]:
    ctrl, obs = observe(scene_cameras(dist=dist), scene_points(30), noise=noise, seed=4)
    write_control_points(ctrl, tmp_path / "points3d.csv")
    write_observations(obs, tmp_path / "obs.csv")
    return [
        "calibrate",
        "dlt",
        "--control",
        str(tmp_path / "points3d.csv"),
        "--observations",
        str(tmp_path / "obs.csv"),
        "--out",
        str(tmp_path / "out" / "cams.json"),
    ]


def test_dlt_command_writes_cameras_and_metrics(tmp_path: Path) -> None:
    (tmp_path / "out").mkdir()
    args = _files(tmp_path, noise=0.3, dist=DISTORTION)
    res = CliRunner().invoke(
        _app(), [*args, "--image-size", "640x480", "--shared-intrinsics"], catch_exceptions=False
    )
    assert res.exit_code == 0, res.output
    assert "DLT calibration of 5 images from 30 control points (refined)" in res.output
    assert "cam4: RMS" in res.output and "worst points:" in res.output
    assert "iterative DLT (control points re-intersected):" in res.output
    assert "converged" in res.output and "2.16" not in res.output
    cams, unit = read_cameras_and_unit(tmp_path / "out" / "cams.json")
    assert unit == "m" and [c.name for c in cams] == [f"cam{i}" for i in range(5)]
    for got, true in zip(cams, scene_cameras(dist=DISTORTION), strict=True):
        assert abs(got.fx / true.fx - 1) < 0.01
        assert np.linalg.norm(got.center - true.center) < 0.005
        assert got.dist[0] == pytest.approx(DISTORTION[0], abs=0.03)
    m = read_metrics(tmp_path / "out" / "cams.metrics.json")["dlt"]
    assert m["n_cameras"] == 5 and m["n_points"] == 30 and m["converged"] is True
    assert m["rms"]["unit"] == "px" and 0.2 < m["rms"]["value"] < 0.6
    assert m["cameras"]["cam0"]["sigma0"]["value"] == pytest.approx(0.3, rel=0.25)
    assert m["cameras"]["cam0"]["center"]["unit"] == "m"
    assert m["cameras"]["cam0"]["std"]["fx"]["unit"] == "px"
    assert m["cameras"]["cam0"]["std"]["tz"]["unit"] == "m"
    assert len(m["worst_points"]) == 5 and m["worst_points"][0]["rms"]["unit"] == "px"


def test_linear_only_with_sizes_from_images(tmp_path: Path) -> None:
    (tmp_path / "out").mkdir()
    images = tmp_path / "images"
    images.mkdir()
    for i in range(5):
        Image.new("RGB", (640, 480)).save(images / f"cam{i}.png")
    args = _files(tmp_path)
    res = CliRunner().invoke(
        _app(),
        [*args, "--images", str(images), "--no-iterate", "--no-refine"],
        catch_exceptions=False,
    )
    assert res.exit_code == 0, res.output
    assert "(linear)" in res.output and "iterative DLT" not in res.output
    cams, _ = read_cameras_and_unit(tmp_path / "out" / "cams.json")
    for got, true in zip(cams, scene_cameras(), strict=True):
        np.testing.assert_allclose(got.K, true.K, atol=1e-6)
        np.testing.assert_allclose(got.center, true.center, atol=1e-9)
        assert (got.width, got.height) == (640, 480)
    m = read_metrics(tmp_path / "out" / "cams.metrics.json")["dlt"]
    assert m["iterations"] == 0 and "sigma0" not in m["cameras"]["cam0"]


def test_help_documents_units() -> None:
    res = CliRunner().invoke(_app(), ["calibrate", "dlt", "--help"])
    assert res.exit_code == 0
    for word in ("pixels", "unit", "--no-iterate", "--no-refine", "--image-size", "--images"):
        assert word in res.output, word


def _error(args: list[str]) -> BaseException:
    res = CliRunner().invoke(_app(), args)
    assert res.exit_code != 0
    assert isinstance(res.exception, MeshwrightError), res.exception
    return res.exception


def test_errors_are_meshwright_errors(tmp_path: Path) -> None:
    args = _files(tmp_path)
    exc = _error(args)
    assert isinstance(exc, ValidationError) and "--image-size" in str(exc)
    exc = _error([*args, "--image-size", "640by480"])
    assert isinstance(exc, ValidationError) and "WIDTHxHEIGHT" in str(exc)
    exc = _error([*args, "--images", str(tmp_path)])
    assert isinstance(exc, FormatError) and "no image for camera 'cam0'" in str(exc)
    exc = _error([*args, "--image-size", "640x480", "--solver", "qr"])
    assert isinstance(exc, ValidationError)
    exc = _error([*args, "--image-size", "640x480", "--distortion", "k9"])
    assert isinstance(exc, ValidationError)


def test_nan_in_a_csv_is_a_format_error(tmp_path: Path) -> None:
    args = _files(tmp_path)
    path = tmp_path / "obs.csv"
    lines = path.read_text().splitlines()
    cells = lines[3].split(",")
    cells[2] = "nan"
    lines[3] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    exc = _error([*args, "--image-size", "640x480"])
    assert isinstance(exc, FormatError) and "line 4" in str(exc) and "not finite" in str(exc)
    pts = tmp_path / "points3d.csv"
    pts.write_text("name,X,Y,Z\np0,0.1,NaN,0.2\n")
    path.write_text("camera,point,u,v\ncam0,p0,1,2\n")
    exc = _error([*args, "--image-size", "640x480"])
    assert isinstance(exc, FormatError) and "points3d.csv" in str(exc)


def test_too_few_points_is_reported(tmp_path: Path) -> None:
    ctrl, obs = observe(scene_cameras()[:2], scene_points(5))
    write_control_points(ctrl, tmp_path / "p.csv")
    write_observations(obs, tmp_path / "o.csv")
    exc = _error(
        [
            "calibrate",
            "dlt",
            "--control",
            str(tmp_path / "p.csv"),
            "--observations",
            str(tmp_path / "o.csv"),
            "--out",
            str(tmp_path / "cams.json"),
            "--image-size",
            "640x480",
        ]
    )
    assert isinstance(exc, TooFewPointsError) and "cam0" in str(exc)
    assert not (tmp_path / "cams.json").exists()


def test_helpers() -> None:
    assert parse_image_size(" 1920X1080 ") == (1920, 1080)
    with pytest.raises(ValidationError):
        parse_image_size("0x480")


def test_image_sizes_from_folder(tmp_path: Path) -> None:
    Image.new("L", (32, 24)).save(tmp_path / "a.jpg")
    Image.new("L", (16, 8)).save(tmp_path / "b[1].png")
    (tmp_path / "c.png").write_bytes(b"not a png")
    assert image_sizes_from_folder(tmp_path, ["a.jpg", "a", "b[1]"]) == {
        "a.jpg": (32, 24),
        "a": (32, 24),
        "b[1]": (16, 8),
    }
    with pytest.raises(FormatError, match="cannot read the image size"):
        image_sizes_from_folder(tmp_path, ["c"])
    Image.new("L", (4, 4)).save(tmp_path / "a.png")
    with pytest.raises(FormatError, match="2 images for camera 'a'"):
        image_sizes_from_folder(tmp_path, ["a"])
