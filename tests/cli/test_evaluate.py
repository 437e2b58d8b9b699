"""``evaluate stereo``: valid JSON for maps without estimates, optional --json, the inferred
ground-truth scale, and the refusal of PGM ground truth without --gt-scale."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import typer
from PIL import Image
from typer.testing import CliRunner

from meshwright.cli import evaluate
from meshwright.io.pfm import write_disparity_pfm
from meshwright.report.metrics import read_metrics


def _strict_json(path: Path) -> dict[str, Any]:
    def refuse(name: str) -> None:
        raise ValueError(f"{name} is not valid JSON")

    return json.loads(path.read_text(), parse_constant=refuse)


def _root() -> typer.Typer:
    root = typer.Typer()
    root.add_typer(evaluate.app, name="evaluate")
    return root


def _run(*args: str | Path) -> Any:
    return CliRunner().invoke(_root(), ["evaluate", "stereo", *map(str, args)])


@pytest.fixture()
def gt_png(tmp_path: Path) -> Path:
    gt = np.tile(np.arange(10, 42, dtype=np.uint8), (8, 1))  # 8-bit PNG: value = px
    path = tmp_path / "gt.png"
    Image.fromarray(gt).save(path)
    return path


@pytest.mark.parametrize(
    "values", [np.inf, -5.0, np.nan], ids=["all-invalid", "all-negative", "all-nan"]
)
def test_a_map_without_estimates_writes_valid_json(
    tmp_path: Path, gt_png: Path, values: float
) -> None:
    pfm = tmp_path / "d.pfm"
    write_disparity_pfm(pfm, np.full((8, 32), values, np.float32))
    out = tmp_path / "e.json"
    res = _run(pfm, gt_png, "--json", out)
    assert res.exit_code == 0, res.output
    data = _strict_json(out)  # no NaN / Infinity anywhere
    assert data["all"]["rms"] is None and "no valid disparity" in data["all"]["rms_note"]
    assert data["all"]["density"] == 0.0 and data["all"]["bad-1"] == 1.0
    assert data["command"] == "evaluate stereo" and data["status"] == "ok"
    assert "rms n/a" in res.output
    assert any("no valid disparity" in w for w in data["warnings"])
    assert data["negative_disparities"] == (8 * 32 if values == -5.0 else 0)


def test_negative_disparities_are_holes_and_noted(tmp_path: Path, gt_png: Path) -> None:
    d = np.tile(np.arange(10, 42, dtype=np.float32), (8, 1))
    d[:, :8] = -1.0  # a quarter negative
    pfm = tmp_path / "d.pfm"
    write_disparity_pfm(pfm, d)
    out = tmp_path / "e.json"
    res = _run(pfm, gt_png, "--json", out)
    assert res.exit_code == 0, res.output
    data = _strict_json(out)
    assert data["negative_disparities"] == 64
    assert data["all"]["density"] == 0.75 and data["all"]["bad-1"] == 0.25
    assert data["all"]["rms"] == 0.0
    assert "64 pixels hold a negative disparity" in res.output


def test_json_is_optional_and_the_scale_is_inferred(tmp_path: Path, gt_png: Path) -> None:
    d = np.tile(np.arange(10, 42, dtype=np.float32), (8, 1)) + 1.5
    pfm = tmp_path / "d.pfm"
    write_disparity_pfm(pfm, d)
    res = _run(pfm, gt_png)
    assert res.exit_code == 0, res.output
    assert "ground truth scale 1 (8-bit PNG: Middlebury 2005/2006" in res.output
    assert "bad-1 100.00%  bad-2 0.00%" in res.output and "rms 1.500 px" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.pfm", "gt.png"]
    # 16-bit PNG: KITTI, value = disparity x 256
    kitti = tmp_path / "kitti.png"
    gt16 = (np.tile(np.arange(10, 42), (8, 1)) * 256).astype(np.uint16)
    Image.fromarray(gt16).save(kitti)
    res = _run(pfm, kitti, "--json", tmp_path / "k.json")
    assert res.exit_code == 0, res.output
    data = read_metrics(tmp_path / "k.json")
    assert data["gt_scale"] == 256.0 and "KITTI" in data["gt_scale_source"]
    assert data["all"]["rms"] == pytest.approx(1.5)
    # PFM: float disparities
    gt_pfm = tmp_path / "gt.pfm"
    write_disparity_pfm(gt_pfm, np.tile(np.arange(10, 42, dtype=np.float32), (8, 1)))
    res = _run(pfm, gt_pfm)
    assert res.exit_code == 0 and "ground truth scale 1 (PFM" in res.output
    # a given scale wins and is said to be given
    res = _run(pfm, gt_png, "--gt-scale", "2")
    assert "ground truth scale 2 (given with --gt-scale)" in res.output


def test_pgm_without_gt_scale_exits_2_with_one_line(tmp_path: Path) -> None:
    pgm = tmp_path / "disp.pgm"
    Image.fromarray(np.full((8, 32), 80, np.uint8)).save(pgm)
    pfm = tmp_path / "d.pfm"
    write_disparity_pfm(pfm, np.full((8, 32), 5.0, np.float32))
    out = tmp_path / "e.json"
    res = subprocess.run(
        [sys.executable, "-m", "meshwright", "evaluate", "stereo", pfm, pgm, "--json", out],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1 and lines[0].startswith("error: disp.pgm:"), res.stderr
    assert "--gt-scale" in lines[0] and "tsukuba 16, venus 8" in lines[0]
    assert "16-bit PNG: 256 (KITTI)" in lines[0]
    assert not out.exists()


@pytest.mark.slow
def test_real_middlebury_scores(data_dir: Path, tmp_path: Path) -> None:
    """Ground truth shifted by a known amount on a known share of its pixels."""
    folder = data_dir / "stereo"
    cases = [
        (folder / "middlebury/tsukuba/disp3.pgm", ["--gt-scale", "16"], 16.0),
        (folder / "middlebury/venus/disp2.pgm", ["--gt-scale", "8"], 8.0),
        (folder / "aloe/aloeGT.png", [], 1.0),  # inferred
    ]
    for gt_path, extra, scale in cases:
        raw = np.asarray(Image.open(gt_path)).astype(np.float32)
        truth = np.where(raw > 0, raw / scale, np.inf).astype(np.float32)
        est = truth.copy()
        est[::4] += 3.0  # every 4th row off by 3 px
        pfm = tmp_path / f"{gt_path.stem}.pfm"
        write_disparity_pfm(pfm, est)
        out = tmp_path / f"{gt_path.stem}.json"
        res = _run(pfm, gt_path, *extra, "--json", out)
        assert res.exit_code == 0, res.output
        data = _strict_json(out)["all"]
        known = raw > 0
        share = known[::4].sum() / known.sum()
        assert data["n_pixels"] == int(known.sum())
        assert data["bad-2"] == pytest.approx(share) and data["bad-4"] == 0.0
        assert data["rms"] == pytest.approx(3.0 * np.sqrt(share), rel=1e-6)
        assert data["density"] == 1.0
