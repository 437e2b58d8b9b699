"""``nurbs fit``: through a throwaway typer app, and as a user runs it (exit codes, real scans)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.cli.nurbs import app as nurbs_app
from meshwright.cli.nurbs import register
from meshwright.core.errors import FormatError, MeshwrightError, TooFewPointsError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save
from meshwright.surface.bspline import NurbsSurface, evaluate
from meshwright.surface.nurbs import read_surface_json


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    sub = typer.Typer()

    @sub.callback()
    def _group() -> None:  # keep ``fit`` a subcommand, as under ``meshwright nurbs``
        """Throwaway group."""

    register(sub)
    return sub


@pytest.fixture()
def cloud_file(tmp_path: Path) -> Path:
    rng = np.random.default_rng(0)
    gx, gy = np.meshgrid(np.linspace(0, 0.074, 4), np.linspace(0, 0.054, 4), indexing="ij")
    true = NurbsSurface.bspline(np.dstack([gx, gy, rng.uniform(0, 0.012, (4, 4))]))
    pts = evaluate(true, rng.uniform(0, 1, (300, 2))) + rng.normal(0, 1e-5, (300, 3))
    path = tmp_path / "plate.ply"
    save(PointCloud(pts, unit="m"), path)
    return path


def _run(app: typer.Typer, args: list[str]) -> str:
    result = CliRunner().invoke(app, args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert result.exit_code == 0, result.output
    return result.output


def run_cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "meshwright", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


def _inside_box(mesh: Mesh, points: np.ndarray, share: float) -> float:
    """How far the mesh leaves the points' bounding box, as a share of its diagonal."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    out = np.maximum(np.maximum(lo - mesh.vertices, mesh.vertices - hi), 0.0)
    excess = float(np.sqrt((out**2).sum(axis=1)).max())
    return excess / float(np.linalg.norm(hi - lo)) / share


def test_fit_writes_surface_sampled_mesh_and_metrics(
    app: typer.Typer, cloud_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "fit"
    text = _run(
        app,
        [
            "fit", str(cloud_file), "--out", str(out), "--control", "4,4",
            "--iterations", "10", "--samples", "20,15",
        ],
    )  # fmt: skip
    assert "RMS" in text and "surface.json" in text and " m " in text
    surface = read_surface_json(out / "surface.json")
    assert surface.shape == (4, 4) and surface.degree_u == 3
    mesh = load(out / "sampled.ply")
    # trimmed to where the 300 points lie: most of the 19 x 14 cells, none outside the data
    assert isinstance(mesh, Mesh) and 0.8 * 2 * 19 * 14 <= mesh.n_faces <= 2 * 19 * 14
    pts = load(cloud_file).points
    assert _inside_box(mesh, pts, 0.05) < 1.0
    record = json.loads((out / "metrics.json").read_text())
    assert record["command"] == "nurbs fit" and record["status"] == "ok"
    assert record["inputs"][str(cloud_file)]["points"] == 300
    m = record["nurbs_fit"]
    assert m["rms"]["unit"] == "m" and m["n_points"] == 300
    assert m["rms"]["value"] <= m["rms_before_lm"]["value"]
    assert m["rms"]["value"] < 3e-5  # noise 1e-5 m per coordinate
    assert m["lm_iterations"] >= 1 and len(m["lm_cost_history"]) >= 2
    assert m["optimize"] is True and m["n_control"] == [4, 4]
    assert m["ok"] is True and m["reasons"] == [] and m["sampled_faces"] == mesh.n_faces
    assert "Levenberg-Marquardt" in m["method"]


def test_fit_without_optimization_and_untrimmed(
    app: typer.Typer, cloud_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "lin"
    _run(
        app,
        [
            "fit", str(cloud_file), "--out", str(out), "--control", "5", "--no-optimize",
            "--smoothing", "1e-4", "--knots", "uniform", "--samples", "20,15", "--no-trim",
        ],
    )  # fmt: skip
    m = json.loads((out / "metrics.json").read_text())["nurbs_fit"]
    assert m["lm_iterations"] == 0 and m["rms"] == m["rms_before_lm"]
    assert m["n_control"] == [5, 5] and m["smoothing"] == 1e-4 and m["knots"] == "uniform"
    mesh = load(out / "sampled.ply")
    assert isinstance(mesh, Mesh) and mesh.n_vertices == 300 and mesh.n_faces == 2 * 19 * 14


def test_fit_bad_input(app: typer.Typer, cloud_file: Path, tmp_path: Path) -> None:
    out = str(tmp_path / "x")
    with pytest.raises(MeshwrightError, match="--control"):
        _run(app, ["fit", str(cloud_file), "--out", out, "--control", "a,b"])
    with pytest.raises(MeshwrightError, match="--samples"):
        _run(app, ["fit", str(cloud_file), "--out", out, "--samples", "1,2,3"])
    with pytest.raises(MeshwrightError, match="--samples"):
        _run(app, ["fit", str(cloud_file), "--out", out, "--samples", "1"])
    with pytest.raises(TooFewPointsError, match="30 x 30 control net"):
        _run(app, ["fit", str(cloud_file), "--out", out, "--control", "30"])
    with pytest.raises(MeshwrightError, match="degree"):
        _run(app, ["fit", str(cloud_file), "--out", out, "--degree", "12"])
    with pytest.raises(MeshwrightError, match="--weight-constraint"):
        _run(
            app,
            ["fit", str(cloud_file), "--out", out, "--control", "4", "--weight-constraint", "x"],
        )
    with pytest.raises(MeshwrightError, match="--knots"):
        _run(app, ["fit", str(cloud_file), "--out", out, "--knots", "clever"])
    with pytest.raises(MeshwrightError, match="support_smoothing"):
        _run(app, ["fit", str(cloud_file), "--out", out, "--support-smoothing", "-1"])
    with pytest.raises(FormatError, match="no such file"):
        _run(app, ["fit", str(tmp_path / "missing.ply"), "--out", out])
    assert not Path(out).exists()


def test_module_app_has_the_fit_command() -> None:
    result = CliRunner().invoke(nurbs_app, ["fit", "--help"])  # the module's own app
    assert result.exit_code == 0 and "--control" in result.output
    res = run_cli("nurbs", "fit", "--help")
    assert res.returncode == 0, res.stderr
    for option in ("--control", "--no-optimize", "--support-smoothing", "--trim", "--allow-failed"):
        assert option in res.stdout
    assert "Levenberg-Marquardt over control points, weights and knots" in " ".join(
        res.stdout.split()
    )
    assert "seed" not in res.stdout.lower() and "unit)" not in res.stdout


def test_huge_samples_are_refused_before_any_work(cloud_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "huge"
    res = run_cli("nurbs", "fit", cloud_file, "--out", out, "--samples", "100000")
    assert res.returncode == 2, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: --samples 100000:"), res.stderr
    assert "use at most about" in lines[0] and "per direction" in lines[0]
    assert not out.exists()
    res = run_cli("nurbs", "fit", cloud_file, "--out", out, "--control", "5000")
    assert res.returncode == 2 and res.stderr.startswith("error: --control 5000:"), res.stderr
    assert not out.exists()


def _overfitted_cloud(tmp_path: Path) -> Path:
    """150 noisy points on a 50 mm wave for a 12 x 12 net (144 control points): the net is
    nearly interpolating, and bulges between the points far outside the data."""
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 50, (150, 2))
    z = 5 * np.sin(xy[:, 0] / 15) + rng.normal(0, 0.5, 150)
    path = tmp_path / "sparse.ply"
    save(PointCloud(np.column_stack([xy, z]), unit="mm"), path)
    return path


def test_net_the_data_cannot_support_fails_with_exit_3(tmp_path: Path) -> None:
    src = _overfitted_cloud(tmp_path)
    out = tmp_path / "over"
    res = run_cli("nurbs", "fit", src, "--out", out, "--control", "12")
    assert res.returncode == 3, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    # the reasons, '; '-joined: here also the LM ending worse and the box left (data dependent)
    assert last.startswith("failed: ")
    assert "the data cannot support the 12 x 12 control net: 150 points for" in last
    assert (out / "surface.json").is_file() and (out / "sampled.ply").is_file()
    record = json.loads((out / "metrics.json").read_text())
    assert record["status"] == "failed" and record["nurbs_fit"]["ok"] is False
    assert record["failures"] == record["nurbs_fit"]["reasons"]
    # the linear fit alone fails the same way
    res = run_cli(
        "nurbs", "fit", src, "--out", tmp_path / "lin", "--control", "12", "--no-optimize"
    )
    assert res.returncode == 3 and "cannot support" in res.stderr.strip().splitlines()[-1]
    # --allow-failed: a warning, exit 0, the same outputs
    res = run_cli(
        "nurbs", "fit", src, "--out", tmp_path / "allowed", "--control", "12", "--allow-failed",
        "--no-optimize",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "warning: result failed its check (allowed): the data cannot support" in res.stderr
    assert (tmp_path / "allowed" / "sampled.ply").is_file()
    # a net the data supports passes
    res = run_cli(
        "nurbs", "fit", src, "--out", tmp_path / "ok", "--control", "5", "--quiet",
        "--iterations", "5",
    )  # fmt: skip
    assert res.returncode == 0 and res.stderr == "", res.stderr


# ------------------------------------------------------------------ the real scan: bun000


@pytest.fixture(scope="module")
def bunny_grid(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """bun000's range grid as a mesh (``meshwright mesh grid``), as the user made it."""
    folder = tmp_path_factory.mktemp("bunny")
    grid = folder / "grid.ply"
    scan = data_dir / "scans" / "stanford_bunny" / "bun000.ply"
    res = run_cli("mesh", "grid", scan, "--out", grid, "--quiet")
    assert res.returncode == 0, res.stderr
    return grid


@pytest.fixture(scope="module")
def bunny_patch(bunny_grid: Path) -> Path:
    """A 6 x 6 cm (x, y) patch from the middle of the grid, like ``meshwright cloud crop``."""
    mesh = load(bunny_grid)
    assert isinstance(mesh, Mesh)
    cloud = mesh.to_pointcloud()
    centre = np.median(cloud.points, axis=0)
    inside = np.all(np.abs(cloud.points[:, :2] - centre[:2]) <= 0.03, axis=1)
    patch = bunny_grid.with_name("patch.ply")
    save(cloud.select(inside), patch)
    return patch


def _fit_bunny(src: Path, out: Path, *extra: str) -> tuple[dict, np.ndarray, Mesh]:
    res = run_cli("nurbs", "fit", src, "--out", out, *extra)
    assert res.returncode == 0, res.stderr
    m = json.loads((out / "metrics.json").read_text())["nurbs_fit"]
    mesh = load(out / "sampled.ply")
    data = load(src)
    points = data.vertices if isinstance(data, Mesh) else data.points
    assert isinstance(mesh, Mesh)
    return m, points, mesh


@pytest.mark.slow
@pytest.mark.parametrize("optimize", [True, False])
def test_bunny_grid_surface_stays_on_the_scan(
    bunny_grid: Path, tmp_path: Path, optimize: bool
) -> None:
    """The whole bun000 grid (0.156 m wide): the surface used to span 46 x 90 x 183 m."""
    flag = "--optimize" if optimize else "--no-optimize"
    m, points, mesh = _fit_bunny(bunny_grid, tmp_path / "fit", flag)
    assert m["n_points"] == len(points) == 40245 and m["ok"] is True
    # the sampled surface lies inside the scan's box (+ 5 % of its diagonal): measured 0.6 %
    # of the diagonal (0.4 % without LM)
    assert _inside_box(mesh, points, 0.05) < 1.0
    # covers most of the scan: every scan point within a few mm of the sampled surface
    from meshwright.evaluate.distances import point_to_mesh_distances

    to_surface = point_to_mesh_distances(points, mesh)
    assert np.percentile(to_surface, 95) < 0.006
    # RMS of an 8 x 8 net over the whole bunny: measured 4.5 mm linear, 0.8-1.5 mm after LM
    assert m["rms_before_lm"]["value"] < 0.006
    if optimize:
        assert m["rms"]["value"] < 0.5 * m["rms_before_lm"]["value"]
        assert m["rms"]["value"] < 0.002


@pytest.mark.slow
@pytest.mark.parametrize("optimize", [True, False])
def test_bunny_patch_surface_stays_on_the_scan(
    bunny_patch: Path, tmp_path: Path, optimize: bool
) -> None:
    """A 6 x 6 cm patch: the sampled surface used to span 0.23 x 0.45 m."""
    flag = "--optimize" if optimize else "--no-optimize"
    m, points, mesh = _fit_bunny(bunny_patch, tmp_path / "fit", flag)
    assert m["ok"] is True and np.ptp(points[:, :2], axis=0).max() <= 0.06
    assert _inside_box(mesh, points, 0.05) < 1.0  # measured 0.49 of the margin
    from meshwright.evaluate.distances import point_to_mesh_distances

    assert np.percentile(point_to_mesh_distances(points, mesh), 95) < 0.0015
    # measured 0.54 mm linear, 0.19 mm after LM
    assert m["rms_before_lm"]["value"] < 0.0008
    if optimize:
        assert m["rms"]["value"] < 0.0003
