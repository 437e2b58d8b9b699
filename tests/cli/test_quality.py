"""``quality`` and ``mesh remesh`` commands, run through throwaway typer apps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
import typer
from scipy.spatial import Delaunay
from typer.testing import CliRunner

from meshwright.cli import mesh_remesh, quality
from meshwright.core.errors import FormatError, MeshwrightError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    root = typer.Typer()
    quality.register(root)
    mesh_app = typer.Typer()
    mesh_remesh.register(mesh_app)
    root.add_typer(mesh_app, name="mesh")
    return root


def _run(app: typer.Typer, args: list[str]) -> str:
    result = CliRunner().invoke(app, args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert result.exit_code == 0, result.output
    return result.output


@pytest.fixture()
def sphere_file(tmp_path: Path) -> tuple[Path, Mesh]:
    ico = trimesh.creation.icosphere(subdivisions=3)
    mesh = Mesh(np.asarray(ico.vertices, float), np.asarray(ico.faces), unit="m")
    path = tmp_path / "sphere.ply"
    save(mesh, path)
    return path, load(path)


def test_quality_writes_the_json_keys(app: typer.Typer, sphere_file, tmp_path: Path) -> None:
    path, mesh = sphere_file
    out = tmp_path / "report" / "q.json"
    text = _run(app, ["quality", str(path), "--json", str(out)])
    report = json.loads(out.read_text())
    for key in ("reliability", "min_angle_deg", "area_ratio", "edge_ratio", "n_faces"):
        assert key in report
    assert report["n_faces"] == mesh.n_faces == 1280
    assert report["n_boundary_loops"] == 0 and report["is_manifold"] is True
    assert report["euler_characteristic"] == 2
    assert set(report["min_angle_deg"]) >= {"p0", "p1", "p5", "p25", "p50", "mean"}
    assert "deviation_hausdorff" not in report and "deviation" not in report
    assert "reliability" in text and "manifold True" in text and str(out) in text


def test_quality_with_a_reference_cloud_and_threshold(
    app: typer.Typer, sphere_file, tmp_path: Path
) -> None:
    path, mesh = sphere_file
    cloud = PointCloud(mesh.vertices * 1.02, unit=mesh.unit)  # 2 cm outside a 1 m sphere
    ref = tmp_path / "ref.xyz"
    save(cloud, ref)
    out = tmp_path / "q.json"
    text = _run(
        app,
        [
            "quality",
            str(path),
            "--reference",
            str(ref),
            "--angle-threshold",
            "55",
            "--json",
            str(out),
        ],
    )
    report = json.loads(out.read_text())
    for name in ("to_reference", "from_reference"):
        assert report[f"deviation_{name}_rms"] == pytest.approx(0.02, rel=1e-3)
        assert report[f"deviation_{name}_max"] == pytest.approx(0.02, rel=1e-3)
    assert report["deviation_hausdorff"] == pytest.approx(0.02, rel=1e-3)
    assert report["angle_threshold_deg"] == pytest.approx(55)
    assert report["reliability"] < 0.9  # icosphere angles ~ 50-60 degrees
    assert report["unit"] == "m" and report["deviation"]["reference_kind"] == "cloud"
    assert "deviation mesh -> reference: RMS 0.02 m" in text
    assert "deviation reference -> mesh: RMS 0.02 m" in text


def test_remesh_command_saves_mesh_and_metrics(app: typer.Typer, tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    xy = rng.uniform(0, 1, (300, 2))
    patch = Mesh(np.c_[xy, 0.05 * xy[:, 0] ** 2], Delaunay(xy).simplices, unit="m")
    src = tmp_path / "patch.ply"
    save(patch, src)
    out = tmp_path / "out" / "remeshed.ply"
    text = _run(app, ["mesh", "remesh", str(src), "--out", str(out), "--iterations", "6"])
    remeshed = load(out)
    metrics = json.loads((out.with_name(out.stem + ".metrics.json")).read_text())["remesh"]
    assert metrics["n_faces_after"] == remeshed.n_faces
    assert metrics["reliability_after"] > 0.9 > metrics["reliability_before"]
    assert metrics["iterations"] == 6 and metrics["unit"] == "m"
    assert metrics["deviation_to_reference_rms"] < 1e-4
    assert metrics["deviation"]["from_reference"]["max"] == metrics["deviation_from_reference_max"]
    assert "reliability" in text
    assert "new mesh -> input: RMS" in text and "input -> new mesh: RMS" in text
    assert "Hausdorff" in text
    out2 = tmp_path / "coarse.ply"
    _run(app, ["mesh", "remesh", str(src), "--out", str(out2), "--target-edge", "0.2"])
    assert load(out2).n_faces < remeshed.n_faces / 4


def test_bad_input_raises_meshwright_errors(app: typer.Typer, tmp_path: Path) -> None:
    cloud_file = tmp_path / "cloud.xyz"
    save(PointCloud(np.random.default_rng(0).random((20, 3))), cloud_file)
    with pytest.raises(FormatError, match="not a triangle mesh"):
        _run(app, ["quality", str(cloud_file), "--json", str(tmp_path / "q.json")])
    with pytest.raises(FormatError, match="not a triangle mesh"):
        _run(app, ["mesh", "remesh", str(cloud_file), "--out", str(tmp_path / "o.ply")])
    broken = tmp_path / "broken.ply"
    broken.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n0 0\n")
    with pytest.raises(MeshwrightError):
        _run(app, ["quality", str(broken), "--json", str(tmp_path / "q.json")])
    assert not (tmp_path / "q.json").exists()
    result = CliRunner().invoke(app, ["quality", str(broken), "--angle-threshold", "70"])
    assert result.exit_code == 2  # typer's own usage error: missing --json / out of range


def test_remesh_refuses_a_tiny_target_edge_before_any_work(
    app: typer.Typer, sphere_file, tmp_path: Path
) -> None:
    path, _ = sphere_file  # unit sphere, 1280 faces
    out = tmp_path / "tiny.ply"
    with pytest.raises(MeshwrightError) as err:
        _run(app, ["mesh", "remesh", str(path), "--out", str(out), "--target-edge", "1e-5"])
    text = str(err.value)
    assert text.startswith("--target-edge 1e-05 m")
    assert "use --target-edge of at least" in text and "mean edge is" in text
    assert not out.exists() and not out.with_name("tiny.metrics.json").exists()
    args = ["mesh", "remesh", str(path), "--out", str(out), "--target-edge", "0.05"]
    with pytest.raises(MeshwrightError, match=r"more than the limit of 2,000 \(set with --max-f"):
        _run(app, [*args, "--max-faces", "2000"])


def test_remesh_of_a_non_manifold_mesh_points_to_mesh_repair(
    app: typer.Typer, tmp_path: Path
) -> None:
    from meshwright.core.errors import DegenerateGeometryError

    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]], float)
    fin = tmp_path / "fin.ply"
    save(Mesh(v, np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])), fin)
    out = tmp_path / "o.ply"
    with pytest.raises(DegenerateGeometryError) as err:
        _run(app, ["mesh", "remesh", str(fin), "--out", str(out)])
    assert "edge-manifold" in str(err.value)
    assert f"`meshwright mesh repair {fin} --out FIXED.ply`" in str(err.value)
    assert not out.exists()
