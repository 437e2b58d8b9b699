"""The conventions every command follows: exit codes 0/2/3, one-line errors, --quiet/--log,
--unit, --strict, non-finite input reported, output paths checked, metrics beside outputs."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest

from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save
from meshwright.synth import default_scene
from tests.cli.runner import run


def lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


@pytest.fixture()
def scene(tmp_path: Path) -> Path:
    cloud = default_scene().sample_surface(4_000, seed=3)
    path = tmp_path / "scene.ply"
    save(cloud.replace(unit=None), path)
    return path


@pytest.fixture()
def nan_scene(tmp_path: Path) -> Path:
    """A PLY cloud whose points are 14 % NaN or inf (600 of 4,200)."""
    points = default_scene().sample_surface(3_600, seed=4).points
    bad = np.full((600, 3), np.nan)
    bad[::3, 1] = np.inf
    rows = np.vstack([points, bad])
    path = tmp_path / "nan.ply"
    header = (
        f"ply\nformat ascii 1.0\nelement vertex {len(rows)}\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n"
    )
    body = "\n".join(" ".join(repr(float(v)) for v in row) for row in rows)
    path.write_text(header + body + "\n")
    return path


# -- exit codes ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args",
    [
        ("info", "--bogus", "x"),
        ("cloud", "crop"),
        ("cloud", "downsample", "in.ply", "--random", "0", "--out", "o.ply"),
        ("render", "in.ply", "o.png", "--width", "nine"),
    ],
)
def test_usage_errors_are_one_error_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], args: tuple[str, ...]
) -> None:
    code, _, err = run(capsys, *args)
    assert code == 2
    assert len(lines(err)) == 1 and err.startswith("error: "), err
    assert "╭" not in err and "Traceback" not in err


def test_help_documents_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "Exit status: 0 = success" in out and "3 = the command ran" in out
    code, out, _ = run(capsys, "cloud", "crop", "--help")
    assert code == 0 and "--allow-failed" in out and "--unit" in out and "Exit status" in out


def test_failed_check_writes_outputs_and_exits_3(
    capsys: pytest.CaptureFixture[str], scene: Path, tmp_path: Path
) -> None:
    out = tmp_path / "adaptive.ply"
    args = ("mesh", "adaptive", scene, "--max-deviation", "1e-7", "--max-iterations", "2")
    code, _, err = run(capsys, *args, "--out", out)
    assert code == 3, err
    assert lines(err)[-1].startswith("failed: adaptive meshing did not reach --max-deviation")
    assert out.exists() and load(out).n_faces > 0
    metrics = json.loads((tmp_path / "adaptive.metrics.json").read_text())
    assert metrics["status"] == "failed" and metrics["adaptive"]["converged"] is False
    code, _, err = run(capsys, *args, "--out", out, "--allow-failed")
    assert code == 0 and "warning: result failed its check (allowed)" in err
    code, _, err = run(capsys, "--allow-failed", *args, "--out", out)
    assert code == 0, "root-level --allow-failed applies too"


def test_filter_removing_nearly_everything_exits_3(
    capsys: pytest.CaptureFixture[str], scene: Path, tmp_path: Path
) -> None:
    out = tmp_path / "clean.ply"
    code, _, err = run(
        capsys, "cloud", "denoise", scene, "--method", "radius", "--radius", "0.01",
        "--min-neighbors", "3", "--out", out,
    )  # fmt: skip
    kept = len(load(out))
    assert code == 3 and 0 < kept < 400, (kept, err)
    assert "more than 90 %" in lines(err)[-1]


def test_empty_results_are_refused(
    capsys: pytest.CaptureFixture[str], scene: Path, tmp_path: Path
) -> None:
    out = tmp_path / "o.ply"
    code, _, err = run(capsys, "cloud", "crop", scene, "--box", "5,5,5,6,6,6", "--out", out)
    assert code == 2 and "keeps none of the 4,000 points" in err and "spans" in err
    code, _, err = run(capsys, "cloud", "downsample", scene, "--voxel", "50", "--out", out)
    assert code == 2 and "--voxel 50 is larger than the data" in err and "spacing" in err
    assert not out.exists() and not (tmp_path / "o.metrics.json").exists()


# -- status output ---------------------------------------------------------------------------
def test_quiet_leaves_stderr_empty_and_log_keeps_everything(
    capsys: pytest.CaptureFixture[str], nan_scene: Path, tmp_path: Path
) -> None:
    out = tmp_path / "d.ply"
    log = tmp_path / "run.log"
    code, stdout, err = run(
        capsys, "cloud", "downsample", nan_scene, "--voxel", "0.02", "--out", out, "--quiet",
        "--log", log,
    )  # fmt: skip
    assert code == 0 and err == "", err
    assert "downsample (voxel)" in stdout, "results still go to stdout"
    text = log.read_text()
    assert "dropped 600 points with non-finite" in text
    code, _, err = run(capsys, "--quiet", "cloud", "downsample", nan_scene, "--voxel", "0.02",
                       "--out", out)  # fmt: skip
    assert code == 0 and err == ""


def test_verbose_shows_debug_lines(
    capsys: pytest.CaptureFixture[str], scene: Path, tmp_path: Path
) -> None:
    code, _, err = run(capsys, "render", scene, tmp_path / "a.png", "--verbose")
    assert code == 0 and "debug: up axis" in err


# -- input rules -----------------------------------------------------------------------------
def test_non_finite_points_are_reported_and_strict_refuses(
    capsys: pytest.CaptureFixture[str], nan_scene: Path, tmp_path: Path
) -> None:
    out = tmp_path / "crop.ply"
    code, _, err = run(capsys, "cloud", "crop", nan_scene, "--box", "-9,-9,-9,9,9,9", "--out", out)
    assert code == 0 and "note: nan.ply: dropped 600 points with non-finite x/y/z" in err
    record = json.loads((tmp_path / "crop.metrics.json").read_text())["inputs"][str(nan_scene)]
    assert record == {"points": 3600, "dropped_nonfinite": 600, "unit": None, "notes": [
        "dropped 600 points with non-finite x/y/z"]}  # fmt: skip
    code, _, err = run(capsys, "cloud", "crop", nan_scene, "--box", "-9,-9,-9,9,9,9", "--out",
                       tmp_path / "s.ply", "--strict")  # fmt: skip
    assert code == 2 and "600 points with non-finite (NaN/inf) coordinates" in err
    assert "--strict" in err and not (tmp_path / "s.ply").exists()


def test_all_nan_cloud_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    src = tmp_path / "allnan.xyz"
    src.write_text("nan nan nan\nnan 1 2\ninf 0 0\n")
    code, _, err = run(capsys, "convert", src, tmp_path / "o.ply")
    assert code == 2 and lines(err)[-1].startswith("error:") and not (tmp_path / "o.ply").exists()


def test_unit_labels_inputs_without_one(
    capsys: pytest.CaptureFixture[str], scene: Path, tmp_path: Path
) -> None:
    out = tmp_path / "n.ply"
    code, _, err = run(capsys, "cloud", "normals", scene, "--radius", "0.05", "--out", out,
                       "--unit", "mm")  # fmt: skip
    assert code == 0, err
    assert load(out).unit == "mm"
    metrics = json.loads((tmp_path / "n.metrics.json").read_text())
    assert metrics["normals"]["radius"] == {"value": 0.05, "unit": "mm"}
    code, _, err = run(capsys, "cloud", "normals", scene, "--out", out, "--unit", "furlong")
    assert code == 2 and "`--unit` must be one of mm, cm, m, in" in err


def test_stated_unit_wins_over_unit_option(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    src = tmp_path / "m.ply"
    save(default_scene().sample_surface(500, seed=1), src)  # states unit m
    out = tmp_path / "o.ply"
    code, _, err = run(capsys, "cloud", "downsample", src, "--voxel", "0.05", "--out", out,
                       "--unit", "mm")  # fmt: skip
    assert code == 0 and "m.ply states its unit as m; --unit mm is ignored" in err
    assert load(out).unit == "m"


def test_messages_never_print_the_word_unit(
    capsys: pytest.CaptureFixture[str], scene: Path, tmp_path: Path
) -> None:
    code, out, err = run(capsys, "cloud", "fit", scene, "--shape", "plane", "--out",
                         tmp_path / "p.json")  # fmt: skip
    assert code == 0
    assert " unit" not in out.replace("unitless", "") and " unit" not in err


# -- outputs ---------------------------------------------------------------------------------
def test_output_path_problems_are_one_line(
    capsys: pytest.CaptureFixture[str], scene: Path, tmp_path: Path
) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    code, _, err = run(capsys, "convert", scene, blocker / "x.ply")
    assert code == 2 and lines(err) == [f"error: cannot write {blocker / 'x.ply'}: {blocker} "
                                        "is a file, not a folder"]  # fmt: skip
    folder = tmp_path / "adir"
    folder.mkdir()
    code, _, err = run(capsys, "cloud", "crop", scene, "--box", "-9,-9,-9,9,9,9", "--out", folder)
    assert code == 2 and lines(err) == [
        f"error: cannot write {folder}: is a folder; give a file name"
    ]
    code, _, err = run(capsys, "register", scene, scene, "--out", blocker)
    assert code == 2 and "it is a file" in err


def test_write_failure_inside_a_writer_is_one_line(
    capsys: pytest.CaptureFixture[str], scene: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def read_only(src: object, dst: object) -> None:
        raise OSError(errno.EROFS, "Read-only file system", str(dst))

    monkeypatch.setattr(os, "replace", read_only)
    out = tmp_path / "x.ply"
    code, _, err = run(capsys, "convert", scene, out)
    assert code == 2 and lines(err) == [f"error: cannot write {out}: read-only file system"]
    assert not list(tmp_path.glob(".x.ply.*")), "the temporary file is removed"


def test_nothing_written_when_register_refuses_its_input(
    capsys: pytest.CaptureFixture[str], scene: Path, tmp_path: Path
) -> None:
    one = tmp_path / "one.xyz"
    one.write_text("0 0 0\n")
    same = tmp_path / "same.xyz"
    same.write_text("1 2 3\n" * 50)
    cases = [
        ((one, scene), "usable points"),
        ((same, scene), "identical"),
        ((scene, scene, "--voxel", "0"), "`--voxel` must be a finite length > 0"),
        ((scene, scene, "--method", "magic"), "`--method` must be auto, ransac or fgr"),
        ((scene, scene, "--voxel", "10"), "too coarse"),
    ]
    for args, message in cases:
        out = tmp_path / "reg"
        code, _, err = run(capsys, "register", *args, "--out", out)
        assert code == 2 and message in err, (args, err)
        assert not out.exists(), f"register {args} left its run folder"


def test_metrics_of_two_commands_in_one_folder_do_not_collide(
    capsys: pytest.CaptureFixture[str], scene: Path, tmp_path: Path
) -> None:
    run(capsys, "cloud", "downsample", scene, "--voxel", "0.05", "--out", tmp_path / "a.ply")
    run(capsys, "cloud", "crop", scene, "--box", "-9,-9,-9,9,9,9", "--out", tmp_path / "b.ply")
    a = json.loads((tmp_path / "a.metrics.json").read_text())
    b = json.loads((tmp_path / "b.metrics.json").read_text())
    assert a["command"] == "cloud downsample" and b["command"] == "cloud crop"
    assert "downsample" in a and "crop" in b and a["status"] == b["status"] == "ok"


def test_stale_temporary_files_are_cleaned_on_the_next_write(tmp_path: Path) -> None:
    from meshwright.core.atomic import write_text_atomic

    target = tmp_path / "m.ply"
    dead = tmp_path / ".m.ply.999999999.abcd.tmp.ply"  # no such process
    alive = tmp_path / f".m.ply.{os.getpid()}.efgh.tmp.ply"  # a writer that still runs
    other = tmp_path / ".n.ply.999999999.abcd.tmp.ply"  # another target's
    for p in (dead, alive, other):
        p.write_text("partial")
    write_text_atomic(target, "ply\n")
    assert target.read_text() == "ply\n"
    assert not dead.exists() and alive.exists() and other.exists()


def test_point_cloud_unit_is_kept_through_commands(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    src = tmp_path / "c.ply"
    save(PointCloud(np.random.default_rng(0).normal(size=(300, 3)), unit="cm"), src)
    code, out, _ = run(capsys, "cloud", "fit", src, "--shape", "sphere", "--out",
                       tmp_path / "s.json")  # fmt: skip
    assert code == 0 and " cm" in out
