"""``stereo disparity`` and ``evaluate stereo`` through typer's CliRunner."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from PIL import Image
from typer.testing import CliRunner

from meshwright.cli import evaluate
from meshwright.cli.stereo_disparity import register
from meshwright.core.errors import DegenerateGeometryError, FormatError, ValidationError
from meshwright.io.pfm import read_pfm, write_disparity_pfm
from tests.stereo.test_sgm import planes_pair


@pytest.fixture()
def root() -> typer.Typer:
    app = typer.Typer()
    stereo = typer.Typer()
    register(stereo)
    app.add_typer(stereo, name="stereo")
    app.add_typer(evaluate.app, name="evaluate")
    return app


@pytest.fixture()
def pair(tmp_path: Path) -> tuple[Path, Path, Path]:
    left, right, gt, _ = planes_pair()
    Image.fromarray(left).save(tmp_path / "l.png")
    Image.fromarray(right).save(tmp_path / "r.png")
    Image.fromarray((gt * 8).astype(np.uint8)).save(tmp_path / "gt.png")
    return tmp_path / "l.png", tmp_path / "r.png", tmp_path / "gt.png"


def test_disparity_then_evaluate(root: typer.Typer, pair: tuple[Path, Path, Path]) -> None:
    left, right, gt = pair
    out = left.parent / "d.pfm"
    res = CliRunner().invoke(
        root, ["stereo", "disparity", str(left), str(right), "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    d = read_pfm(out)
    assert d.shape == (160, 224) and d.dtype == np.float32 and np.isfinite(d).all()
    js = left.parent / "s.json"
    args = ["evaluate", "stereo", str(out), str(gt), "--gt-scale", "8", "--json", str(js)]
    res = CliRunner().invoke(root, args)
    assert res.exit_code == 0, res.output
    scores = json.loads(js.read_text())
    assert scores["all"]["density"] == 1.0
    assert scores["all"]["bad-2"] < 0.05  # the left border band is filled from the right
    assert "bad-2" in res.output and "nonocc" not in scores
    mask = left.parent / "m.png"
    Image.fromarray(np.full((160, 224), 255, np.uint8)).save(mask)
    res = CliRunner().invoke(root, [*args, "--mask", str(mask)])
    assert res.exit_code == 0 and "nonocc" in json.loads(js.read_text())


def test_no_refine_writes_inf_holes(root: typer.Typer, pair: tuple[Path, Path, Path]) -> None:
    left, right, _ = pair
    out = left.parent / "raw.pfm"
    args = ["stereo", "disparity", str(left), str(right), "--out", str(out)]
    res = CliRunner().invoke(root, [*args, "--no-refine", "--max-disparity", "30"])
    assert res.exit_code == 0, res.output
    d = read_pfm(out)
    assert np.isposinf(d).any() and not np.isnan(d).any()
    assert np.nanmedian(np.where(np.isinf(d), np.nan, d)[60:100, 100:140]) == pytest.approx(
        20, abs=0.1
    )


def test_mode_and_method_options(root: typer.Typer, pair: tuple[Path, Path, Path]) -> None:
    left, right, _ = pair
    out = left.parent / "hh.pfm"
    args = ["stereo", "disparity", str(left), str(right), "--out", str(out)]
    res = CliRunner().invoke(root, [*args, "--mode", "hh", "--method", "fill"])
    assert res.exit_code == 0, res.output
    assert "block 3" in res.output and "density 100.0%" in res.output
    assert np.isfinite(read_pfm(out)).all()


def test_errors(root: typer.Typer, pair: tuple[Path, Path, Path], tmp_path: Path) -> None:
    left, right, gt = pair
    run = CliRunner().invoke
    small = tmp_path / "small.png"
    Image.fromarray(np.zeros((100, 100, 3), np.uint8)).save(small)
    out = tmp_path / "o.pfm"
    res = run(root, ["stereo", "disparity", str(left), str(small), "--out", str(out)])
    assert isinstance(res.exception, ValidationError) and "one size" in str(res.exception)
    flat = tmp_path / "flat.png"
    Image.fromarray(np.full((160, 224, 3), 77, np.uint8)).save(flat)
    res = run(root, ["stereo", "disparity", str(flat), str(flat), "--out", str(out)])
    assert isinstance(res.exception, DegenerateGeometryError)
    assert "no disparity found" in str(res.exception)
    res = run(
        root, ["stereo", "disparity", str(left), str(right), "--out", str(out), "--method", "x"]
    )
    assert isinstance(res.exception, ValidationError) and "--method" in str(res.exception)
    assert not out.exists()
    res = run(
        root, ["stereo", "disparity", str(left), str(right), "--out", str(out), "--mode", "x"]
    )
    assert isinstance(res.exception, ValidationError) and "--mode" in str(res.exception)
    assert not out.exists()
    junk = tmp_path / "junk.pfm"
    junk.write_bytes(b"Pf\n9 9\n-1\n")
    js = tmp_path / "s.json"
    res = run(
        root, ["evaluate", "stereo", str(junk), str(gt), "--gt-scale", "8", "--json", str(js)]
    )
    assert isinstance(res.exception, FormatError) and "truncated" in str(res.exception)
    other = tmp_path / "other.pfm"
    write_disparity_pfm(other, np.zeros((10, 10), np.float32))
    res = run(
        root, ["evaluate", "stereo", str(other), str(gt), "--gt-scale", "8", "--json", str(js)]
    )
    assert isinstance(res.exception, ValidationError) and "must match" in str(res.exception)
    assert not js.exists()


def test_huge_max_disparity_and_memory_are_refused_before_matching(
    root: typer.Typer, pair: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    from meshwright.core.errors import ResourceError

    left, right, _ = pair  # 224 x 160
    out = tmp_path / "d.pfm"
    args = ["stereo", "disparity", str(left), str(right), "--out", str(out)]
    res = CliRunner().invoke(root, [*args, "--max-disparity", "100000"])
    assert isinstance(res.exception, ValidationError)
    assert str(res.exception).startswith("--max-disparity 100000 px is not below the image width")
    res = CliRunner().invoke(
        root, [*args, "--max-disparity", "150", "--mode", "hh", "--memory", "20M"]
    )
    assert isinstance(res.exception, ResourceError)
    text = str(res.exception)
    assert text.startswith("--max-disparity 150 --mode hh: SGBM (hh) on 224x160 px images")
    assert "budget 20.0 MiB, set with --memory" in text and "--mode 3way" in text
    assert not out.exists()
    res = CliRunner().invoke(root, [*args, "--max-disparity", "30"])
    assert res.exit_code == 0, res.output
    metrics = json.loads(out.with_name("d.metrics.json").read_text())
    assert metrics["command"] == "stereo disparity" and metrics["status"] == "ok"
    assert metrics["disparity"]["max_disparity"] == 31 and metrics["disparity"]["density"] == 1.0
