"""``calibrate chessboard`` and ``calibrate stereo`` through typer's CliRunner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.calib.mono import calibrate_camera
from meshwright.cli.calibrate_board import register, split_left_right
from meshwright.core.errors import FormatError, MeshwrightError, TooFewPointsError, ValidationError
from meshwright.io.cameras import read_cameras, read_cameras_and_unit, write_cameras
from meshwright.report.metrics import read_metrics

OPENCV_SET = "calibration/opencv_stereo_chessboard_9x6"
IDS = (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14)


@pytest.fixture(scope="module")
def root() -> typer.Typer:
    app = typer.Typer()
    calibrate = typer.Typer()
    register(calibrate)
    app.add_typer(calibrate, name="calibrate")

    @app.callback()
    def _root() -> None:
        """Test root."""

    return app


def _images(data_dir: Path, side: str) -> list[str]:
    return [str(data_dir / OPENCV_SET / f"{side}{i:02d}.jpg") for i in IDS]


def test_chessboard_writes_cameras_and_metrics(
    root: typer.Typer, data_dir: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run" / "cams.json"
    args = ["calibrate", "chessboard", *_images(data_dir, "left"), "--pattern", "9x6"]
    args += ["--square", "0.025", "--flags", "fix-aspect-ratio", "--out", str(out)]
    res = CliRunner().invoke(root, args)
    assert res.exit_code == 0, res.output
    cams, unit = read_cameras_and_unit(out)
    assert unit == "m" and len(cams) == 1
    expected = calibrate_camera(_images(data_dir, "left"), flags="fix-aspect-ratio")
    # OpenCV 5 sums in parallel: repeated runs may differ in the last bits
    np.testing.assert_allclose(cams[0].K, expected.camera.K, rtol=1e-6)
    metrics = read_metrics(out.with_name(out.stem + ".metrics.json"))
    assert metrics["calibration"]["rms"]["value"] == pytest.approx(expected.rms, rel=1e-6)
    assert metrics["calibration"]["flags"] == ["fix-aspect-ratio"]
    assert "RMS" in res.output and "worst views" in res.output


def test_chessboard_initial_camera_and_max_rms(
    root: typer.Typer, data_dir: Path, tmp_path: Path
) -> None:
    start = calibrate_camera(_images(data_dir, "left")).camera
    write_cameras(start, tmp_path / "start.json")
    out = tmp_path / "cams.json"
    args = ["calibrate", "chessboard", *_images(data_dir, "left"), "--out", str(out)]
    args += ["--initial", str(tmp_path / "start.json"), "--flags", "fix-focal-length"]
    args += ["--max-rms", "0.2", "--reject-factor", "0"]
    res = CliRunner().invoke(root, args)
    assert res.exit_code == 0, res.output
    assert read_cameras(out)[0].fx == start.fx
    rejected = read_metrics(out.with_name(out.stem + ".metrics.json"))["calibration"]["rejected"]
    assert rejected and all("max-rms 0.2 px" in r["reason"] for r in rejected)
    assert "rejected" in res.output


def test_circle_grid_board_option(root: typer.Typer, data_dir: Path, tmp_path: Path) -> None:
    folder = data_dir / "laser/line_laser_plane_calib/calib_picture"
    images = [str(p) for p in sorted(folder.glob("*.jpg"))]
    out = tmp_path / "cams.json"
    args = ["calibrate", "chessboard", *images, "--board", "circles", "--pattern", "7x7"]
    res = CliRunner().invoke(root, [*args, "--square", "0.0375", "--out", str(out)])
    assert res.exit_code == 0, res.output
    cam = read_cameras(out)[0]
    assert (cam.width, cam.height) == (1920, 1080) and abs(cam.fx - 1144.44) < 1.5
    board = read_metrics(out.with_name(out.stem + ".metrics.json"))["calibration"]["board"]
    assert board["kind"] == "circles" and board["pattern"] == "7x7"


def test_stereo_writes_the_rig(root: typer.Typer, data_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "rig.json"
    args = ["calibrate", "stereo", "--left", *_images(data_dir, "left")]
    args += ["--right", *_images(data_dir, "right"), "--pattern", "9x6", "--square", "0.025"]
    args += ["--out", str(out)]
    res = CliRunner().invoke(root, args)
    assert res.exit_code == 0, res.output
    left, right = read_cameras(out)
    assert (left.name, right.name) == ("left", "right")
    np.testing.assert_array_equal(left.R, np.eye(3))
    baseline = float(np.linalg.norm(right.t))
    stereo = read_metrics(out.with_name(out.stem + ".metrics.json"))["calibration"]["stereo"]
    assert stereo["baseline"]["value"] == pytest.approx(baseline)
    assert stereo["baseline_squares"] == pytest.approx(baseline / 0.025)
    assert stereo["rms"]["value"] <= 0.5
    assert "squares" in res.output and "baseline" in res.output


def test_stereo_option_order_and_equals_form(
    root: typer.Typer, data_dir: Path, tmp_path: Path
) -> None:
    left, right = _images(data_dir, "left")[:6], _images(data_dir, "right")[:6]
    args = ["calibrate", "stereo", "--out", str(tmp_path / "rig.json"), "--right", *right]
    args += ["--reject-factor", "4", f"--left={left[0]}", "--left", *left[1:]]
    res = CliRunner().invoke(root, args)
    assert res.exit_code == 0, res.output


def test_split_left_right() -> None:
    assert split_left_right(["--left", "a", "b", "--right", "c", "--left=d"]) == (
        ["a", "b", "d"],
        ["c"],
    )
    with pytest.raises(ValidationError, match="unexpected argument 'a'"):
        split_left_right(["a", "--left", "b"])
    with pytest.raises(ValidationError, match="unknown option '--middle'"):
        split_left_right(["--middle", "b"])


@pytest.mark.parametrize(
    ("extra", "error", "text"),
    [
        (["--pattern", "9by6"], ValidationError, "COLSxROWS"),
        (["--flags", "rational-model"], ValidationError, "5-coefficient"),
        (["--board", "hexagons"], ValidationError, "chessboard, circles, acircles"),
        (["--pattern", "10x7"], TooFewPointsError, "not found in any of the 2 images"),
        (["--square", "-1"], ValidationError, "square"),
    ],
)
def test_chessboard_errors_are_meshwright_errors(
    root: typer.Typer,
    data_dir: Path,
    tmp_path: Path,
    extra: list[str],
    error: type[MeshwrightError],
    text: str,
) -> None:
    images = _images(data_dir, "left")[:2]
    args = ["calibrate", "chessboard", *images, "--out", str(tmp_path / "c.json"), *extra]
    res = CliRunner().invoke(root, args)
    assert isinstance(res.exception, error) and text in str(res.exception)
    assert not (tmp_path / "c.json").exists() and not (tmp_path / "c.metrics.json").exists()


def test_unreadable_image_is_a_format_error(root: typer.Typer, tmp_path: Path) -> None:
    bad = tmp_path / "x.png"
    bad.write_bytes(b"garbage")
    res = CliRunner().invoke(root, ["calibrate", "chessboard", str(bad), "--out", "c.json"])
    assert isinstance(res.exception, FormatError) and "x.png" in str(res.exception)


def test_stereo_needs_both_lists(root: typer.Typer, data_dir: Path, tmp_path: Path) -> None:
    args = ["calibrate", "stereo", "--left", *_images(data_dir, "left")[:3]]
    res = CliRunner().invoke(root, [*args, "--out", str(tmp_path / "r.json")])
    assert isinstance(res.exception, ValidationError) and "--right" in str(res.exception)


def test_help_documents_units(root: typer.Typer) -> None:
    for command in ("chessboard", "stereo"):
        res = CliRunner().invoke(root, ["calibrate", command, "--help"], terminal_width=200)
        assert res.exit_code == 0
        text = " ".join(res.output.split())
        assert "metres" in text and "pixels" in text and "COLSxROWS" in text
    res = CliRunner().invoke(root, ["calibrate", "stereo", "--help"], terminal_width=200)
    assert "--left IMG..." in res.output and "--right IMG..." in res.output


def test_an_image_of_another_size_is_skipped_and_reported(
    root: typer.Typer, data_dir: Path, tmp_path: Path
) -> None:
    """left.jpg (612x459, no board) lies beside the views; a half-size copy of a view too."""
    import cv2

    small = tmp_path / "left01_small.png"
    cv2.imwrite(str(small), cv2.resize(cv2.imread(_images(data_dir, "left")[0]), (320, 240)))
    stray = str(data_dir / OPENCV_SET / "left.jpg")
    out = tmp_path / "cams.json"
    args = ["calibrate", "chessboard", stray, *_images(data_dir, "left"), str(small)]
    res = CliRunner().invoke(root, [*args, "--flags", "fix-aspect-ratio", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "skipped 2 image(s)" in res.output and "left.jpg 612x459" in res.output
    assert "left01_small.png 320x240" in res.output
    metrics = read_metrics(out.with_name("cams.metrics.json"))
    cal = metrics["calibration"]
    assert [s["name"] for s in cal["skipped"]] == ["left.jpg", "left01_small.png"]
    assert cal["n_views"] == {"used": 13, "rejected": 0, "skipped": 2, "total": 15}
    assert cal["rms"]["value"] == pytest.approx(0.178, abs=0.0005)  # as without the strays
    assert any("left.jpg" in w for w in metrics["warnings"])
    report = tmp_path / "cams_report"
    assert metrics["report"] == str(report / "report.html")
    for name in ("report.html", "view_rms.png", "coverage.png", "residual_vectors.png"):
        assert (report / name).is_file()
    page = (report / "report.html").read_text()
    assert "left01_small.png" in page and "Skipped images" in page
    # --strict refuses them, and writes nothing
    out2 = tmp_path / "strict.json"
    res = CliRunner().invoke(root, [*args, "--strict", "--out", str(out2)])
    assert isinstance(res.exception, ValidationError)
    assert "left.jpg 612x459" in str(res.exception) and "--strict" in str(res.exception)
    assert not out2.exists() and not (tmp_path / "strict_report").exists()


def test_report_folder_options(root: typer.Typer, data_dir: Path, tmp_path: Path) -> None:
    images = _images(data_dir, "left")[:6]
    out = tmp_path / "a.json"
    res = CliRunner().invoke(
        root, ["calibrate", "chessboard", *images, "--out", str(out), "--no-report"]
    )
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "a.metrics.json"]
    assert "report" not in read_metrics(tmp_path / "a.metrics.json")
    res = CliRunner().invoke(
        root,
        ["calibrate", "chessboard", *images, "--out", str(out), "--report", str(tmp_path / "r")],
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "r" / "report.html").is_file() and not (tmp_path / "a_report").exists()
    blocker = tmp_path / "b_report"
    blocker.write_text("a file where the report folder would go")
    res = CliRunner().invoke(
        root, ["calibrate", "chessboard", *images, "--out", str(tmp_path / "b.json")]
    )
    assert isinstance(res.exception, MeshwrightError) and "b_report" in str(res.exception)
    assert not (tmp_path / "b.json").exists()  # refused before any work
    res = CliRunner().invoke(
        root,
        ["calibrate", "chessboard", *images, "--out", str(out), "--report", "x", "--no-report"],
    )
    assert isinstance(res.exception, ValidationError) and "not both" in str(res.exception)


def test_stereo_skips_the_pair_of_another_size_and_reports(
    root: typer.Typer, data_dir: Path, tmp_path: Path
) -> None:
    folder = data_dir / OPENCV_SET
    out = tmp_path / "rig.json"
    args = ["calibrate", "stereo", "--left", str(folder / "left.jpg"), *_images(data_dir, "left")]
    args += ["--right", str(folder / "right.jpg"), *_images(data_dir, "right"), "--out", str(out)]
    res = CliRunner().invoke(root, args)
    assert res.exit_code == 0, res.output
    assert "skipped 1 stereo pair(s)" in res.output
    stereo = read_metrics(tmp_path / "rig.metrics.json")["calibration"]["stereo"]
    assert [s["name"] for s in stereo["skipped"]] == ["left.jpg | right.jpg"]
    assert stereo["n_pairs"]["used"] == 13
    report = tmp_path / "rig_report"
    for name in ("report.html", "pair_rms.png", "coverage_left.png", "coverage_right.png"):
        assert (report / name).is_file()
    res = CliRunner().invoke(root, [*args[:-2], "--out", str(tmp_path / "s.json"), "--strict"])
    assert isinstance(res.exception, ValidationError) and "left.jpg 612x459" in str(res.exception)


def test_help_names_methods_not_documents(root: typer.Typer) -> None:
    for command in ("chessboard", "stereo"):
        res = CliRunner().invoke(root, ["calibrate", command, "--help"], terminal_width=200)
        text = " ".join(res.output.split())
        assert "--report" in text and "--no-report" in text and "skipped" in text
        assert "seed" not in text.lower() and "eq." not in text
