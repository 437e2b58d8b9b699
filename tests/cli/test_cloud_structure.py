"""``cloud normals|segment|merge`` through typer's CliRunner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.cli.cloud_structure import register
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save
from meshwright.report.metrics import read_metrics
from meshwright.synth.scene import sphere_scene


@pytest.fixture(scope="module")
def root() -> typer.Typer:
    app = typer.Typer()
    cloud = typer.Typer()
    register(cloud)
    app.add_typer(cloud, name="cloud")

    @app.callback()
    def _root() -> None:
        """Test root."""

    return app


def _run(root: typer.Typer, args: list[str]) -> str:
    result = CliRunner().invoke(root, args)
    assert result.exit_code == 0, result.output + repr(result.exception)
    return result.output


def test_normals_consistent_and_towards(root: typer.Typer, tmp_path: Path) -> None:
    truth = sphere_scene(1.0).sample_surface(2000, seed=0)
    src = tmp_path / "in.ply"
    save(truth.replace(normals=None), src)
    out = tmp_path / "out" / "normals.ply"
    out.parent.mkdir()
    text = _run(root, ["cloud", "normals", str(src), "--k", "15", "--out", str(out)])
    assert "2000 normals" in text
    got = load(out)
    assert isinstance(got, PointCloud) and got.normals is not None
    assert np.all(np.einsum("ij,ij->i", got.normals, got.points) > 0.95)
    assert got.attributes["curvature"].shape == (2000,)
    assert (
        read_metrics(out.with_name(out.stem + ".metrics.json"))["normals"]["orientation"]
        == "consistent"
    )
    _run(root, ["cloud", "normals", str(src), "--towards", "0,0,0", "--out", str(out)])
    assert np.all(np.einsum("ij,ij->i", load(out).normals, got.points) < -0.95)


def test_normals_with_a_radius_below_the_spacing(root: typer.Typer, tmp_path: Path) -> None:
    from meshwright.core.errors import CheckFailedError, DegenerateGeometryError

    truth = sphere_scene(1.0).sample_surface(2000, seed=0)  # spacing ~0.04 m
    src = tmp_path / "in.ply"
    save(truth.replace(normals=None, unit="m"), src)
    out = tmp_path / "n.ply"
    result = CliRunner().invoke(
        root, ["cloud", "normals", str(src), "--radius", "1e-9", "--out", str(out)]
    )
    assert isinstance(result.exception, DegenerateGeometryError)
    text = str(result.exception)
    assert "no point got a normal" in text and "--radius 1e-09 m holds fewer than 3" in text
    assert "less than a thousandth of the point spacing" in result.output
    assert not out.exists()
    # a radius that leaves almost every point alone: written, flagged, exit 3
    result = CliRunner().invoke(
        root, ["cloud", "normals", str(src), "--radius", "0.03", "--out", str(out)]
    )
    # the real entry point turns CheckFailedError into "failed: ..." and exit 3
    assert isinstance(result.exception, CheckFailedError), result.output
    got = load(out)
    valid = got.attributes["normal_valid"]
    assert np.all(np.isfinite(got.normals))
    metrics = read_metrics(out.with_name("n.metrics.json"))
    assert metrics["status"] == "failed" and "got no normal of their own" in metrics["failures"][0]
    assert metrics["normals"]["valid_normals"] == int(valid.sum()) < 200
    # with a sane radius every normal is valid and outward
    result = CliRunner().invoke(
        root, ["cloud", "normals", str(src), "--radius", "0.3", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    got = load(out)
    assert got.attributes["normal_valid"].all()
    assert np.all(np.einsum("ij,ij->i", got.normals, got.points) > 0.9)


def test_segment_explode_and_plane(root: typer.Typer, tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    floor = np.c_[rng.uniform(0, 2, (1500, 2)), rng.normal(0, 0.001, 1500)]
    blob = rng.normal(0, 0.02, (300, 3)) + np.array([1.0, 1.0, 0.5])
    noise = np.array([[5.0, 5.0, 5.0]])
    src = tmp_path / "scene.ply"
    save(PointCloud(np.r_[floor, blob, noise]), src)
    out = tmp_path / "seg.ply"
    _run(
        root,
        ["cloud", "segment", str(src), "--method", "explode", "--distance", "0.1",
         "--min-size", "10", "--out", str(out)],
    )  # fmt: skip
    seg = load(out).attributes["segment"]
    assert seg[:1500].tolist() == [0] * 1500 and seg[1500:1800].tolist() == [1] * 300
    assert seg[-1] == -1
    metrics = read_metrics(out.with_name(out.stem + ".metrics.json"))["segment"]
    assert metrics["segments"] == 2 and metrics["sizes"] == [1500, 300]
    _run(
        root,
        ["cloud", "segment", str(src), "--method", "plane", "--distance", "0.005",
         "--min-size", "100", "--out", str(out)],
    )  # fmt: skip
    seg = load(out).attributes["segment"]
    assert np.count_nonzero(seg[:1500] == 0) >= 1495
    assert len(read_metrics(out.with_name(out.stem + ".metrics.json"))["segment"]["planes"]) == 1


def test_merge_with_distance(root: typer.Typer, tmp_path: Path) -> None:
    g = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0), indexing="ij"), -1).reshape(-1, 2)
    a = PointCloud(np.c_[g, np.zeros(100)], np.full((100, 3), 10, np.uint8))
    b = PointCloud(a.points + 0.001, np.full((100, 3), 30, np.uint8))
    paths = [tmp_path / "a.ply", tmp_path / "b.ply"]
    save(a, paths[0])
    save(b, paths[1])
    out = tmp_path / "m.ply"
    _run(root, ["cloud", "merge", *map(str, paths), "--out", str(out)])
    assert len(load(out)) == 200
    text = _run(root, ["cloud", "merge", *map(str, paths), "--distance", "0.01", "--out", str(out)])
    assert "200 points in, 100 out" in text
    merged = load(out)
    assert len(merged) == 100 and np.all(merged.colors == 20)


def test_bad_input_errors(root: typer.Typer, tmp_path: Path) -> None:
    src = tmp_path / "flat.ply"
    save(PointCloud(np.ones((10, 3))), src)
    result = CliRunner().invoke(
        root, ["cloud", "normals", str(src), "--out", str(tmp_path / "o.ply")]
    )
    assert result.exit_code != 0 and "identical" in str(result.exception)
    result = CliRunner().invoke(
        root, ["cloud", "segment", str(src), "--method", "x", "--distance", "1", "--out", "o.ply"]
    )
    assert "--method" in str(result.exception)
    result = CliRunner().invoke(
        root, ["cloud", "normals", str(src), "--towards", "1,2", "--out", str(tmp_path / "o.ply")]
    )
    assert result.exit_code != 0


def test_normals_beyond_the_memory_budget_are_refused(root: typer.Typer, tmp_path: Path) -> None:
    from meshwright.cloud.normals import normals_memory
    from meshwright.core.errors import ResourceError

    src = tmp_path / "in.ply"
    save(sphere_scene(1.0).sample_surface(2000, seed=0).replace(normals=None), src)
    out = tmp_path / "n.ply"
    need = normals_memory(2000, 20)
    assert 2000 * 160 < need < 64 * 2**20
    result = CliRunner().invoke(
        root, ["cloud", "normals", str(src), "--out", str(out), "--memory", "1M"]
    )
    assert isinstance(result.exception, ResourceError)
    text = str(result.exception)
    assert text.startswith("--k 20: normals of 2,000 points would need about")
    assert "budget 1.0 MiB" in text and "use a smaller --k" in text and not out.exists()
