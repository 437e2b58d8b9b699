"""``stereo rectify`` through typer's CliRunner: real rig, synthetic rig, and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.calib.stereo import calibrate_stereo
from meshwright.cli.stereo_rectify import register
from meshwright.core.errors import FormatError, ValidationError
from meshwright.io._images import encode_png, read_texture
from meshwright.io.cameras import read_cameras, write_cameras
from meshwright.report.metrics import read_metrics
from meshwright.stereo.rectify import rectify_pair, rectify_rig
from meshwright.synth.chessboard import default_stereo_rig

OPENCV_SET = "calibration/opencv_stereo_chessboard_9x6"
IDS = (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14)


@pytest.fixture(scope="module")
def root() -> typer.Typer:
    app = typer.Typer()
    stereo = typer.Typer()
    register(stereo)
    app.add_typer(stereo, name="stereo")

    @app.callback()
    def _root() -> None:
        """Test root."""

    return app


def _synthetic(tmp_path: Path, size: tuple[int, int] = (160, 120)) -> tuple[Path, Path, Path]:
    rig = default_stereo_rig(160, 120)
    rig_file = tmp_path / "rig.json"
    write_cameras([rig.left, rig.right], rig_file, unit="m")
    rng = np.random.default_rng(0)
    paths = []
    for side in ("left", "right"):
        img = rng.integers(0, 255, (size[1], size[0], 3)).astype(np.uint8)
        p = tmp_path / f"{side}.png"
        p.write_bytes(encode_png(img))
        paths.append(p)
    return rig_file, paths[0], paths[1]


def test_synthetic_pair(root: typer.Typer, tmp_path: Path) -> None:
    rig_file, left, right = _synthetic(tmp_path)
    out = tmp_path / "out"
    args = ["stereo", "rectify", str(rig_file), str(left), str(right), "--out", str(out)]
    res = CliRunner().invoke(root, args)
    assert res.exit_code == 0, res.output
    cams = read_cameras(rig_file)
    rig = rectify_rig(cams[0], cams[1])
    expected = rectify_pair(rig, read_texture(left), read_texture(right))
    np.testing.assert_array_equal(read_texture(out / "left_rectified.png"), expected[0])
    np.testing.assert_array_equal(read_texture(out / "right_rectified.png"), expected[1])
    assert read_texture(out / "epipolar.png").shape == (120, 320, 3)
    rect = read_cameras(out / "rectified_cameras.json")
    np.testing.assert_allclose(rect[0].K, rig.left_rectified.K)
    m = read_metrics(out / "metrics.json")["rectification"]
    assert m["baseline"] == {"value": pytest.approx(0.12), "unit": "m"}
    assert m["doffs"]["value"] == 0.0
    assert m["vertical_disparity"]["detected_in_rectified"] is None
    assert "board not found in both images" in res.output


def test_bad_input(root: typer.Typer, tmp_path: Path) -> None:
    rig_file, left, right = _synthetic(tmp_path)
    small = tmp_path / "small.png"
    small.write_bytes(encode_png(np.zeros((60, 80, 3), np.uint8)))
    runner = CliRunner()

    def run(*args: str) -> BaseException | None:
        return runner.invoke(
            root, ["stereo", "rectify", *args, "--out", str(tmp_path / "o")]
        ).exception

    exc = run(str(rig_file), str(small), str(right))
    assert isinstance(exc, ValidationError)
    assert "80x60 px but the rig file" in str(exc) and "160x120" in str(exc)
    one = tmp_path / "one.json"
    write_cameras([read_cameras(rig_file)[0]], one)
    exc = run(str(one), str(left), str(right))
    assert isinstance(exc, ValidationError) and "needs a left and a right camera" in str(exc)
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    assert isinstance(run(str(broken), str(left), str(right)), FormatError)
    assert isinstance(run(str(rig_file), str(tmp_path / "missing.png"), str(right)), FormatError)
    swapped = tmp_path / "swapped.json"
    cams = read_cameras(rig_file)
    write_cameras([cams[1].replace(name="left"), cams[0].replace(name="right")], swapped)
    exc = run(str(swapped), str(left), str(right))
    assert exc is not None and "swap the two cameras" in str(exc)
    assert not (tmp_path / "o" / "left_rectified.png").exists()


@pytest.mark.slow
def test_real_rig_pair_01(root: typer.Typer, data_dir: Path, tmp_path: Path) -> None:
    folder = data_dir / OPENCV_SET
    cal = calibrate_stereo(
        [folder / f"left{i:02d}.jpg" for i in IDS], [folder / f"right{i:02d}.jpg" for i in IDS]
    )
    rig_file = tmp_path / "rig.json"
    write_cameras(list(cal.cameras), rig_file, unit="m")
    out = tmp_path / "out"
    args = ["stereo", "rectify", str(rig_file), str(folder / "left01.jpg")]
    args += [str(folder / "right01.jpg"), "--out", str(out)]
    res = CliRunner().invoke(root, args)
    assert res.exit_code == 0, res.output
    m = read_metrics(out / "metrics.json")["rectification"]
    vd = m["vertical_disparity"]
    # measured: detected mean 0.12 px / max 0.27 px; mapped mean 0.12 px / max 0.33 px
    assert vd["detected_in_rectified"]["n"] == 54
    assert vd["detected_in_rectified"]["mean_px"] < 0.25
    assert vd["mapped_from_original"]["mean_px"] < 0.25
    assert m["baseline"]["value"] == pytest.approx(cal.baseline, rel=1e-9)
    assert read_texture(out / "left_rectified.png").shape == (480, 640, 3)
    assert "vertical disparity, corners detected in the rectified pair: mean" in res.output
