"""The calibration report: its pictures (drawn where the numbers say) and its HTML content."""

from __future__ import annotations

import html
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from meshwright.calib.board import PatternDetection
from meshwright.calib.mono import CalibrationResult, calibrate_detections
from meshwright.calib.stereo import calibrate_stereo_detections
from meshwright.report.calibration_pictures import (
    _Frame,
    arrow_factor,
    bar_chart_image,
    coverage_image,
    nice_below,
    nice_step,
    residual_vectors_image,
    ticks,
)
from meshwright.report.calibration_report import (
    write_calibration_report,
    write_stereo_calibration_report,
)
from meshwright.report.metrics import read_metrics
from tests.calib.opencv_boards import BOARD_9x6 as BOARD
from tests.calib.opencv_boards import opencv_detections

BLUE = (40, 110, 220)


@pytest.fixture(scope="module")
def detections(data_dir: Path) -> tuple[tuple[PatternDetection, ...], tuple[PatternDetection, ...]]:
    return opencv_detections(data_dir, "left"), opencv_detections(data_dir, "right")


@pytest.fixture(scope="module")
def mono(detections) -> CalibrationResult:
    """Left camera with one stray image of another size and left08 rejected (RMS limit)."""
    stray = PatternDetection("left.jpg", (612, 459), None, reason="not found")
    return calibrate_detections([stray, *detections[0]], BOARD, max_rms=0.23)


def _page_text(path: Path) -> str:
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"<style>.*?</style>", "", text, flags=re.S)
    return html.unescape(re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", text)))


def test_nice_numbers_and_ticks() -> None:
    assert [nice_step(s) for s in (1.0, 0.23, 7.0, 130.0)] == [0.2, 0.05, 2.0, 50.0]
    assert [nice_below(v) for v in (0.7, 3.0, 1.0, 180.0)] == [0.5, 2.0, 1.0, 100.0]
    assert ticks(-0.6, 0.6, 0.2) == pytest.approx([-0.6, -0.4, -0.2, 0.0, 0.2, 0.4, 0.6])
    assert ticks(-0.6, 0.6, 0.2)[3] == 0.0  # exactly zero, not -5.6e-17


def test_coverage_image_draws_each_corner_where_it_lies() -> None:
    pts = np.array([[100.0, 50.0], [500.0, 400.0]])
    cells = np.zeros((6, 8), bool)
    cells[0, 1] = True
    img = coverage_image((640, 480), [pts], title="t", cells=cells)
    frame = _Frame((640, 480), "t")
    assert img.shape == frame.img.shape
    for x, y in np.round(frame.xy(pts)).astype(int):
        assert tuple(img[y, x]) != (255, 255, 255)  # a dot at the corner
    inside = np.round(frame.xy(np.array([[120.0, 30.0]]))).astype(int)[0]  # cell (0, 1)
    outside = np.round(frame.xy(np.array([[400.0, 200.0]]))).astype(int)[0]
    assert tuple(img[inside[1], inside[0]]) == (222, 242, 222)  # shaded: covered
    assert tuple(img[outside[1], outside[0]]) == (255, 255, 255)


def test_residual_arrows_point_along_the_residual_and_are_scaled() -> None:
    pts = np.array([[320.0, 240.0]])
    res = np.array([[0.5, 0.0]])  # 0.5 px to the right
    img, k = residual_vectors_image((640, 480), [pts], [res], title="r", factor=100.0,
                                    colours=[BLUE])  # fmt: skip
    assert k == 100.0
    frame = _Frame((640, 480), "r", legend=20)
    ((x0, y0),) = np.round(frame.xy(pts)).astype(int)
    length = 0.5 * 100.0 * frame.scale
    row = img[y0, x0 - 5 : x0 + int(length) + 6]
    drawn = np.flatnonzero(np.any(row != 255, axis=1))
    assert drawn.min() >= 4 and drawn.max() == pytest.approx(5 + length, abs=2)
    assert not np.any(img[y0 - 30 : y0 - 15, x0 : x0 + int(length)] != 255)  # nothing above


def test_arrow_factor_draws_the_typical_residual_a_few_percent_of_the_width() -> None:
    res = [np.full((100, 2), 0.1)]  # length 0.141 px
    k = arrow_factor(res, (640, 480))
    assert k in (100.0, 200.0, 500.0)
    assert 0.01 * 640 <= 0.1414 * k <= 0.035 * 640
    assert arrow_factor([np.zeros((5, 2))], (640, 480)) == 1.0


def test_bar_lengths_are_proportional_to_the_values() -> None:
    img = bar_chart_image(["a", "b"], [("RMS", [0.1, 0.3], BLUE)], title="t")
    blue = np.all(img == BLUE, axis=2)
    rows = [r for r in range(img.shape[0]) if blue[r].any()]
    lengths = sorted({int(blue[r].sum()) for r in rows})
    assert len(lengths) == 2 and lengths[1] / lengths[0] == pytest.approx(3.0, rel=0.03)


def test_board_report_folder(mono: CalibrationResult, tmp_path: Path) -> None:
    folder = tmp_path / "cams_report"
    page = write_calibration_report(
        mono,
        folder,
        config={"flags": []},
        command=["meshwright", "calibrate", "chessboard"],
        warnings=["skipped 1 image(s) ..."],
        max_rms=0.23,
    )
    assert page == folder / "report.html"
    names = {p.name for p in folder.iterdir()}
    pictures = {
        "view_rms.png",
        "coverage.png",
        "residual_vectors.png",
        "residual_vectors_worst.png",
        "residual_scatter.png",
    }
    assert pictures <= names and {"config.json", "metrics.json"} <= names
    for name in pictures:
        with Image.open(folder / name) as im:
            assert im.format == "PNG" and im.mode == "RGB" and min(im.size) > 100
        assert f'src="{name}"' in page.read_text()
    text = _page_text(page)
    assert [r.name for r in mono.rejected] == ["left08.jpg"]
    assert "left08.jpg" in text and "max-rms 0.23 px" in text
    assert "left.jpg" in text and "612x459" in text  # the skipped image and why
    for view in mono.views:
        assert view.name in text
    assert f"± {mono.std['fx']:.3g} px" in text and f"± {mono.std['k1']:.3g}" in text
    assert f"{mono.rms:.4g}" in text and "Zhang" in text
    metrics = read_metrics(folder / "metrics.json")["calibration"]
    assert metrics["rms"]["value"] == mono.rms and metrics["n_views"]["skipped"] == 1


def test_stereo_report_folder(detections, tmp_path: Path) -> None:
    rig = calibrate_stereo_detections(*detections, BOARD)
    page = write_stereo_calibration_report(rig, tmp_path / "rig_report", reject_factor=3.0)
    names = {p.name for p in page.parent.iterdir()}
    for side in ("left", "right"):
        assert {f"coverage_{side}.png", f"residual_vectors_{side}.png"} <= names
    assert {"pair_rms.png", "residual_scatter.png"} <= names
    text = _page_text(page)
    assert f"{rig.baseline:.4g}" in text and f"± {rig.baseline_std:.3g} m" in text
    assert "right02.jpg" in text  # renumbered, noted
    for pair in rig.pairs:
        assert pair.name in text
