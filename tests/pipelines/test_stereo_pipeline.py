"""The seed-003 stereo pipeline end to end on the synthetic three-camera capture, the
``meshwright stereo run`` / ``synth`` commands, and clear errors for bad input."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.cli.stereo_run import build_config, register
from meshwright.core.errors import (
    ConfigError,
    DegenerateGeometryError,
    FormatError,
    MeshwrightError,
    ValidationError,
)
from meshwright.io import load
from meshwright.io._images import read_texture
from meshwright.io.cameras import write_cameras
from meshwright.io.pfm import read_disparity_pfm
from meshwright.pipelines.stereo import (
    PRESETS,
    StereoConfig,
    StereoInputs,
    StereoResult,
    calibrate_rig,
    find_board_pairs,
    run_stereo,
)
from meshwright.report.images import save_image
from meshwright.stereo.rectify import board_rectification_check, rectify_pair, rectify_rig
from meshwright.synth.stereo_dataset import dataset_cameras, write_stereo_dataset


def _value(q: Any) -> float:
    return float(q["value"])


@pytest.mark.slow
def test_chessboards_to_mesh_end_to_end(tmp_path: Path) -> None:
    """One run (~10-20 s), checked in three parts; one test so that pytest-xdist does not run
    the pipeline once per worker."""
    data = write_stereo_dataset(tmp_path / "data", seed=0)
    inputs = StereoInputs.discover(data.images_dir, boards=data.boards_dir)
    assert inputs.ground_truth == data.ground_truth
    run = run_stereo(StereoConfig(), inputs, tmp_path / "run")
    check_accuracy_and_reliability(run)
    check_calibration_rectification_and_masks(run)
    check_outputs_and_metrics(run)


def check_accuracy_and_reliability(run: StereoResult) -> None:
    m = run.metrics
    acc = m["accuracy"]
    # point error against the true surface, in the scene unit (m): 0.8 mm RMS measured at
    # 0.55 m with a 7 cm baseline, i.e. ~0.1 px of disparity (dZ = Z^2 / (f B) dd)
    assert _value(acc["merged_cloud"]["rms"]) < 0.0015
    assert _value(acc["merged_cloud"]["median"]) < 0.001
    assert _value(acc["mesh_delaunay"]["rms"]) < 0.0015
    assert _value(acc["mesh_poisson"]["rms"]) < 0.0015
    # eq. 14 (seed 003: 0.538): the seed's Delaunay is far below, the remeshed one above 0.95
    assert m["mesh"]["delaunay"]["reliability_before_remesh"] < 0.8
    assert m["mesh"]["reliability"] >= 0.95
    assert m["mesh"]["delaunay"]["remeshed"] is True
    assert m["mesh"]["poisson"]["reliability"] >= 0.95
    assert run.mesh.n_faces > 10_000


def check_calibration_rectification_and_masks(run: StereoResult) -> None:
    m = run.metrics
    for k in (0, 1):
        truth = m["calibration_truth"][f"pair{k}"]
        assert abs(_value(truth["baseline_error"])) < 1e-3  # metres
        assert _value(truth["rotation_error"]) < 0.5  # degrees
        assert _value(m["calibration"][f"pair{k}"]["rms"]) < 0.3  # px
        pair = m["pair_results"][f"pair{k}"]
        vd = pair["rectification_check"]["mapped_from_original"]
        assert vd["rms_px"] < 0.3 and vd["n"] == 54
        masks = pair["masks"]
        # the seed's Canny mask keeps the textured ground; depth and GrabCut find the face
        assert masks["canny"]["iou"] < 0.5
        assert masks["disparity"]["iou"] > 0.85
        assert masks["grabcut"]["iou"] > 0.95
        assert masks["grabcut"]["iou"] > masks["disparity"]["iou"] > masks["canny"]["iou"]
        assert _value(pair["refinement"]["density"]) == 100.0
    # colour normalisation (eq. 4-6) gives every image the middle one's mean and std
    colour = m["colour"]
    ref = colour["cam1"]["after"]
    for k in (0, 2):
        assert abs(colour[f"cam{k}"]["before"]["mean"] - ref["mean"]) > 5.0
        assert abs(colour[f"cam{k}"]["after"]["mean"] - ref["mean"]) < 1.0
        assert abs(colour[f"cam{k}"]["after"]["std"] - ref["std"]) < 1.0


def check_outputs_and_metrics(run: StereoResult) -> None:
    out = run.out_dir
    for name in (
        "rig.json",
        "config.json",
        "metrics.json",
        "report.html",
        "merged.ply",
        "mesh.ply",
        "mesh_poisson.ply",
        "quality_min_angle.png",
        "cloud.png",
        "mesh.png",
    ):
        assert (out / name).is_file(), name
    for k in (0, 1):
        for name in (
            f"rectified/pair{k}_left.png",
            f"rectified/pair{k}_epipolar.png",
            f"disparity/pair{k}.pfm",
            f"disparity/pair{k}.png",
            f"masks/pair{k}_grabcut.png",
            f"clouds/pair{k}.ply",
        ):
            assert (out / name).is_file(), name
    d = read_disparity_pfm(out / "disparity/pair0.pfm")
    assert d.dtype == np.float32 and d.shape == (360, 480) and np.isfinite(d).all()
    metrics = json.loads((out / "metrics.json").read_text())
    for key in (
        "unit",
        "calibration",
        "undistortion",
        "colour",
        "pair_results",
        "merge",
        "mesh",
        "accuracy",
    ):
        assert key in metrics, key
    assert metrics["unit"] == "m"
    assert metrics["merge"]["icp_pair1"]["ok"] is True
    merged = load(out / "merged.ply")
    assert len(merged) == metrics["merge"]["points"] and merged.colors is not None
    html = (out / "report.html").read_text()
    for picture in ("pair0_epipolar.png", "pair1.png", "quality_min_angle.png", "mesh.png"):
        assert picture in html
    assert "remeshed" in html  # the report says that the mesh was remeshed


@pytest.mark.slow
def test_cli_synthetic_one_command(tmp_path: Path) -> None:
    app = typer.Typer()
    register(app)
    cfg = tmp_path / "cfg.json"
    cfg.write_text(
        json.dumps({"poisson_beside": False, "render": False, "refine": "joint-bilateral"})
    )
    out = tmp_path / "run"
    result = CliRunner().invoke(
        app, ["run", "--synthetic", "--out", str(out), "--config", str(cfg), "--no-icp"]
    )
    assert result.exit_code == 0, result.output
    assert "report:" in result.output and (out / "data" / "ground_truth.json").is_file()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["mesh"]["reliability"] >= 0.95
    assert _value(metrics["accuracy"]["merged_cloud"]["rms"]) < 0.004
    recorded = json.loads((out / "config.json").read_text())["config"]
    assert recorded["refine"] == "joint-bilateral" and recorded["icp"] is False
    assert not (out / "mesh_poisson.ply").exists()


def test_cli_synth_writes_the_layout(tmp_path: Path) -> None:
    app = typer.Typer()
    register(app)
    result = CliRunner().invoke(
        app,
        [
            "synth",
            str(tmp_path),
            "--cameras",
            "2",
            "--width",
            "96",
            "--height",
            "72",
            "--views",
            "3",
        ],
    )
    assert result.exit_code == 0, result.output
    paths = json.loads(result.output.strip().splitlines()[-1])
    assert sorted(p.name for p in Path(paths["images"]).iterdir()) == ["cam0.png", "cam1.png"]
    left, right = find_board_pairs(paths["boards"], 0, 1)
    help_text = CliRunner().invoke(app, ["run", "--help"]).output
    assert "cam0_<id>.png" in help_text and "--synthetic" in help_text
    assert [p.name for p in left] == ["cam0_00.png", "cam0_01.png", "cam0_02.png"]
    assert [p.name for p in right] == ["cam1_00.png", "cam1_01.png", "cam1_02.png"]


@pytest.mark.slow
def test_real_rig_calibrates_and_rectifies_pair_01(data_dir: Path, tmp_path: Path) -> None:
    """OpenCV's 13 chessboard pairs, laid out as boards/cam0_<id>, cam1_<id> (links)."""
    src = data_dir / "calibration" / "opencv_stereo_chessboard_9x6"
    for left_file in sorted(src.glob("left[0-9]*.jpg")):
        view = left_file.stem[len("left") :]
        (tmp_path / f"cam0_{view}.jpg").symlink_to(left_file)
        (tmp_path / f"cam1_{view}.jpg").symlink_to(src / f"right{view}.jpg")
    cams, metrics = calibrate_rig(tmp_path, 2, StereoConfig(), (640, 480))
    pair = metrics["pair0"]
    assert pair["pairs_used"] == 13 and _value(pair["rms"]) < 0.4  # px (0.20 measured)
    assert _value(pair["rotation_angle"]) < 2.0  # degrees: a near-parallel rig
    assert abs(cams[0].fx - 535.9) < 10.0  # OpenCV's own calibration: fx = 535.92 px
    rig = rectify_rig(cams[0], cams[1])
    left, right = read_texture(src / "left01.jpg"), read_texture(src / "right01.jpg")
    check = board_rectification_check(rig, left, right, *rectify_pair(rig, left, right))
    assert check.mapped is not None and check.detected is not None
    assert check.mapped.n == 54 and check.mapped.rms < 0.3  # px (0.14 measured)
    assert check.detected.rms < 0.3  # corners found again in the rectified images (0.15)


# -- bad input ------------------------------------------------------------------------------
def _capture(tmp_path: Path, sizes: list[tuple[int, int]], *, grey: bool = False) -> Path:
    """cam<k>.png images of the given (w, h) sizes: random texture, or uniform grey."""
    images = tmp_path / "images"
    images.mkdir()
    rng = np.random.default_rng(1)
    for k, (w, h) in enumerate(sizes):
        img = np.full((h, w, 3), 128, np.uint8) if grey else rng.integers(0, 256, (h, w, 3))
        save_image(img.astype(np.uint8), images / f"cam{k}.png")
    return images


def _rig(tmp_path: Path, width: int, height: int, n: int = 2) -> Path:
    path = tmp_path / "rig.json"
    write_cameras(list(dataset_cameras(n, width=width, height=height)), path, unit="m")
    return path


def test_pairs_of_different_sizes_raise(tmp_path: Path) -> None:
    images = _capture(tmp_path, [(64, 48), (80, 60)])
    inputs = StereoInputs(images, rig=_rig(tmp_path, 64, 48))
    with pytest.raises(ValidationError, match=r"differ in size \(cam0.png 64x48, cam1.png 80x60\)"):
        run_stereo(StereoConfig(), inputs, tmp_path / "out")
    assert not (tmp_path / "out").exists()  # nothing written for input that cannot work


def test_rig_file_for_other_image_size_raises(tmp_path: Path) -> None:
    images = _capture(tmp_path, [(80, 60), (80, 60)])
    inputs = StereoInputs(images, rig=_rig(tmp_path, 64, 48))
    with pytest.raises(
        ValidationError, match="calibrated for 64x48 px images but the images are 80x60"
    ):
        run_stereo(StereoConfig(), inputs, tmp_path / "out")
    three = StereoInputs(images, rig=_rig(tmp_path, 80, 60, n=3))
    with pytest.raises(ValidationError, match="holds 3 cameras but there are 2 camera images"):
        run_stereo(StereoConfig(), three, tmp_path / "out")


def test_images_without_texture_find_no_disparity(tmp_path: Path) -> None:
    images = _capture(tmp_path, [(64, 48), (64, 48)], grey=True)
    inputs = StereoInputs(images, rig=_rig(tmp_path, 64, 48))
    with pytest.raises(DegenerateGeometryError, match=r"no disparity can be found in cam0\.png"):
        run_stereo(StereoConfig(), inputs, tmp_path / "out")


def test_missing_inputs_raise(tmp_path: Path) -> None:
    images = _capture(tmp_path, [(64, 48), (64, 48)])
    with pytest.raises(ConfigError, match=r"boards.*rig file"):
        run_stereo(StereoConfig(), StereoInputs(images), tmp_path / "out")
    with pytest.raises(FormatError, match="folder does not exist"):
        run_stereo(StereoConfig(), StereoInputs(tmp_path / "nope", rig=tmp_path), tmp_path / "o")
    (tmp_path / "boards").mkdir()
    save_image(np.zeros((48, 64), np.uint8), tmp_path / "boards" / "cam0_00.png")
    with pytest.raises(FormatError, match="at least 3 board poses seen by both cam0 and cam1"):
        run_stereo(StereoConfig(), StereoInputs(images, boards=tmp_path / "boards"), tmp_path / "o")
    single = tmp_path / "single"
    single.mkdir()
    save_image(np.zeros((48, 64), np.uint8), single / "cam0.png")
    with pytest.raises(FormatError, match="at least 2"):
        run_stereo(StereoConfig(), StereoInputs(single, rig=tmp_path), tmp_path / "o")


def test_bad_ground_truth_raises(tmp_path: Path) -> None:
    images = _capture(tmp_path, [(64, 48), (64, 48)])
    gt = tmp_path / "ground_truth.json"
    gt.write_text('{"format": "something else"}')
    inputs = StereoInputs.discover(images, rig=_rig(tmp_path, 64, 48))
    assert inputs.ground_truth == gt
    with pytest.raises(FormatError, match="not a stereo data set ground truth"):
        run_stereo(StereoConfig(), inputs, tmp_path / "out")
    gt.write_text("{not json")
    with pytest.raises(FormatError, match="not a JSON ground truth"):
        run_stereo(StereoConfig(), inputs, tmp_path / "out")


def test_bad_settings_raise_config_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="nope"):
        build_config(None, {"nope": 1})
    with pytest.raises(ConfigError, match="mask_method"):
        build_config(None, {"mask_method": "magic"})
    cfg = tmp_path / "cfg.json"
    cfg.write_text('{"square_size": -1}')
    with pytest.raises(ConfigError, match="square_size"):
        build_config(cfg, {})
    assert build_config(cfg, {"square_size": 0.03}).square_size == 0.03  # options win
    seed = build_config(None, {"refine": "wls"}, preset="paper")
    assert seed.mask_method == "canny" and seed.min_reliability == 0.0 and seed.refine == "wls"
    assert StereoConfig.preset("seed") == StereoConfig(**PRESETS["paper"]), "old name kept"
    assert StereoConfig(refine="seed").refine == "joint-bilateral", "old name kept"
    with pytest.raises(ConfigError, match="unknown"):
        build_config(None, {}, preset="fancy")
    app = typer.Typer()
    register(app)
    result = CliRunner().invoke(
        app, ["run", "--out", str(tmp_path / "o"), "--images", str(tmp_path)]
    )
    assert isinstance(result.exception, MeshwrightError)
    assert "--boards DIR" in str(result.exception)
