"""OFF: exact round trips, files trimesh writes, the counts line checked, faceless files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshwright.core.errors import FormatError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save
from meshwright.io.off import read_off


def _notes(obj: object) -> str:
    return " | ".join(getattr(obj, "meta", {}).get("warnings", []))


def test_round_trip_is_exact_and_trimesh_reads_it(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(30, 3))
    colors = rng.integers(0, 256, (30, 3))
    vertices, faces = rng.normal(size=(30, 3)), rng.integers(0, 30, (40, 3))
    mesh = Mesh(vertices, faces, vertex_colors=colors, vertex_normals=normals, unit="mm")
    save(mesh, tmp_path / "m.off")
    assert (tmp_path / "m.off").read_text().startswith("CNOFF\n")
    back = load(tmp_path / "m.off")
    assert isinstance(back, Mesh) and back.unit == "mm"
    np.testing.assert_array_equal(back.vertices, mesh.vertices)
    np.testing.assert_array_equal(back.faces, mesh.faces)
    np.testing.assert_array_equal(back.vertex_colors, mesh.vertex_colors)
    np.testing.assert_array_equal(back.vertex_normals, mesh.vertex_normals)
    plain = mesh.replace(vertex_colors=None, vertex_normals=None)
    save(plain, tmp_path / "p.off")
    ref = trimesh.load(tmp_path / "p.off", process=False)
    np.testing.assert_array_equal(np.asarray(ref.faces), mesh.faces)
    np.testing.assert_allclose(np.asarray(ref.vertices), mesh.vertices, rtol=1e-15)


def test_files_written_by_trimesh(tmp_path: Path, data_dir: Path) -> None:
    ref = trimesh.load(data_dir / "meshes" / "common3d" / "cow.obj", process=False)
    ref.export(tmp_path / "cow.off")
    mesh = load(tmp_path / "cow.off")
    assert (mesh.n_vertices, mesh.n_faces) == (2903, 5804)
    np.testing.assert_allclose(mesh.vertices, ref.vertices, atol=1e-9)
    np.testing.assert_array_equal(mesh.faces, ref.faces)


def test_polygons_face_colours_and_counts_on_the_keyword_line(tmp_path: Path) -> None:
    (tmp_path / "q.off").write_text(
        "OFF 5 2 0\n# a comment\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 2 0\n4 0 1 2 3 255 0 0\n3 1 4 2\n"
    )
    mesh = read_off(tmp_path / "q.off")
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    assert mesh.meta["triangulated_polygons"] == 1
    assert "per-face colours on 1 faces ignored" in _notes(mesh)


def test_vertices_only_is_a_point_cloud(tmp_path: Path) -> None:
    (tmp_path / "v.off").write_text("COFF\n3 0 0\n0 0 0 1 0 0 1\n1 0 0 0 1 0 1\n0 1 0 0 0 1 1\n")
    cloud = load(tmp_path / "v.off")
    assert isinstance(cloud, PointCloud) and len(cloud) == 3
    assert cloud.colors.tolist() == [[255, 0, 0], [0, 255, 0], [0, 0, 255]]
    assert "read as a point cloud of its 3 vertices" in _notes(cloud)


def test_cut_and_broken_files(tmp_path: Path) -> None:
    body = "OFF\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n"
    (tmp_path / "a.off").write_text(body[:-1])  # no final line break: noted
    assert "may be cut short: '3 0 2 3'" in _notes(load(tmp_path / "a.off"))
    (tmp_path / "b.off").write_text(body[:-3])  # '3 0 2': dropped
    back = load(tmp_path / "b.off")
    assert back.n_faces == 1 and "2 of the 3 indices it announces): dropped it" in _notes(back)
    (tmp_path / "c.off").write_text(body[: body.rfind("3 0 2 3")])
    with pytest.raises(FormatError, match="declares 4 vertices and 2 faces \\(6 rows\\), the file"):
        load(tmp_path / "c.off")
    (tmp_path / "d.off").write_text(body.replace("3 0 2 3", "3 0 2 9"))
    with pytest.raises(FormatError, match=r"face indices must lie in 0\.\.3, got \[0, 9\]"):
        load(tmp_path / "d.off")
    (tmp_path / "e.off").write_text("ply\n")
    with pytest.raises(FormatError, match="not an OFF file"):
        load(tmp_path / "e.off")
    (tmp_path / "f.off").write_text("4OFF\n1 0 0\n0 0 0 1\n")
    with pytest.raises(FormatError, match="4-D or n-D OFF"):
        load(tmp_path / "f.off")
