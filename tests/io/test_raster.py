"""Disparity PFM and depth PNG read as measurements, and ``meshwright info`` on them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from meshwright.core.errors import FormatError
from meshwright.io import load
from meshwright.io.pfm import write_disparity_pfm, write_pfm
from meshwright.io.raster import RasterImage, read_raster
from meshwright.report.summary import format_summary, summarize, summarize_image


def test_disparity_pfm_summary(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    disparity = rng.uniform(4.0, 60.0, (30, 40)).astype(np.float32)
    disparity[:5] = np.nan  # written as +inf, Middlebury's "no disparity"
    write_disparity_pfm(tmp_path / "disp.pfm", disparity)
    image = load(tmp_path / "disp.pfm")
    assert isinstance(image, RasterImage) and image.kind == "disparity" and image.unit == "px"
    summary = summarize(image)
    assert summary["type"] == "disparity map" and summary["size"] == "40x30"
    assert summary["valid"] == 25 * 40 and summary["valid_share"] == pytest.approx(25 / 30)
    finite = disparity[5:]
    assert summary["range"] == [float(finite.min()), float(finite.max())]
    assert summary["median"] == pytest.approx(float(np.median(finite)))
    assert "scale" not in summary and summary["unit"] == "px"


def test_depth_png_summary(data_dir: Path) -> None:
    path = data_dir / "rgbd" / "redwood_livingroom1_5frames" / "depth" / "00000.png"
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    image = load(path)
    assert image.kind == "depth" and image.unit == "m" and image.scale == 1000.0
    summary = summarize_image(image)
    valid = raw > 0
    assert summary["size"] == f"{raw.shape[1]}x{raw.shape[0]}" and summary["stored_as"] == "uint16"
    assert summary["valid"] == int(valid.sum())
    assert summary["range"] == [raw[valid].min() / 1000.0, raw[valid].max() / 1000.0]
    assert summary["scale"] == "1000 stored units per m"
    assert "read as a depth image at 1000 stored units per metre" in image.meta["warnings"][0]
    # a TUM-style scale is read when given, and hinted at when values are large
    tum = read_raster(path, depth_scale=5000)
    np.testing.assert_allclose(tum.values, raw / 5000.0)


def test_large_depth_values_hint_at_tum_scale(tmp_path: Path) -> None:
    depth = np.full((8, 8), 40_000, np.uint16)
    depth[0] = 0
    cv2.imwrite(str(tmp_path / "d.png"), depth)
    image = load(tmp_path / "d.png")
    assert "TUM RGB-D" in " ".join(image.meta["warnings"]) and "8 m" in image.meta["warnings"][1]
    assert summarize_image(image)["valid_share"] == pytest.approx(56 / 64)


def test_other_images_and_errors(tmp_path: Path) -> None:
    grey = np.zeros((6, 9), np.uint8)
    grey[2:, :] = 77
    cv2.imwrite(str(tmp_path / "gt.png"), grey)
    summary = summarize(load(tmp_path / "gt.png"))
    assert summary["type"] == "image" and summary["valid"] == 36 and summary["range"] == [77, 77]
    write_pfm(tmp_path / "rgb.pfm", np.ones((4, 5, 3), np.float32))
    assert summarize(load(tmp_path / "rgb.pfm"))["channels"] == 3
    (tmp_path / "bad.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    with pytest.raises(FormatError, match=r"bad\.png: is not a readable image"):
        load(tmp_path / "bad.png")
    (tmp_path / "bad.pfm").write_bytes(b"Pf\n4 4\n-1.0\n" + b"\0" * 10)
    with pytest.raises(FormatError, match="truncated PFM"):
        load(tmp_path / "bad.pfm")


def test_info_on_disparity_and_depth(tmp_path: Path) -> None:
    disparity = np.full((10, 20), 12.5, np.float32)
    disparity[0, :5] = np.nan
    write_disparity_pfm(tmp_path / "disp.pfm", disparity)
    res = subprocess.run(
        [sys.executable, "-m", "meshwright", "info", str(tmp_path / "disp.pfm")],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "type: disparity map" in res.stdout and "size: 20x10" in res.stdout
    assert "valid_share: 0.975" in res.stdout and "range: [12.5, 12.5]" in res.stdout
    text = format_summary(summarize(load(tmp_path / "disp.pfm")))
    assert text.splitlines()[0] == "type: disparity map"
    res = subprocess.run(
        [sys.executable, "-m", "meshwright", "info", str(tmp_path / "disp.pfm"), "--json"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert json.loads(res.stdout)["valid"] == 195
