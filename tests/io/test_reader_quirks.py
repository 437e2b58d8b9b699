"""Files from tools nobody here wrote: what trimesh and Open3D read, meshwright reads too, and
says what it left out; a file with vertices and no faces is a point cloud in every reader."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import trimesh

from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save
from meshwright.io.gltf import write_glb
from meshwright.io.ply import write_ply

_QUAD = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"


def _notes(obj: object) -> str:
    return " | ".join(getattr(obj, "meta", {}).get("warnings", []))


def test_obj_faces_naming_undefined_uv_and_normal_indices(tmp_path: Path) -> None:
    path = tmp_path / "a.obj"
    path.write_text(_QUAD + "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
    mesh = load(path)
    assert isinstance(mesh, Mesh) and mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert mesh.uvs is None and mesh.vertex_normals is None
    note = _notes(mesh)
    assert "6 face corners name a texture coordinate (vt) the file does not define" in note
    assert "all vt indices ignored" in note and "all vn indices ignored" in note
    # the same faces as the reference readers
    ref = trimesh.load(path, process=False, force="mesh")
    assert len(ref.faces) == mesh.n_faces
    np.testing.assert_array_equal(np.asarray(ref.vertices), mesh.vertices)
    o3d_mesh = o3d.io.read_triangle_mesh(str(path))
    assert len(o3d_mesh.triangles) == mesh.n_faces
    # defined normals with undefined uvs: the normals stay
    path.write_text(_QUAD + "vn 0 0 1\nf 1/5/1 2/5/1 3/5/1\n")
    mesh = load(path)
    assert mesh.uvs is None and np.allclose(mesh.vertex_normals[:3], [0, 0, 1])
    assert "texture coordinate (vt)" in _notes(mesh) and "normal (vn)" not in _notes(mesh)


def test_obj_line_and_point_records_are_counted(tmp_path: Path) -> None:
    path = tmp_path / "l.obj"
    path.write_text(_QUAD + "f 1 2 3\nl 1 2\nl 2 3 4\np 4\n")
    mesh = load(path)
    assert isinstance(mesh, Mesh) and mesh.n_faces == 1
    assert "ignored 2 line records ('l')" in _notes(mesh)
    assert "ignored 1 point record ('p')" in _notes(mesh)


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".glb", ".ply-ascii", ".off"])
def test_vertices_without_faces_are_a_point_cloud_in_every_reader(
    tmp_path: Path, suffix: str
) -> None:
    rng = np.random.default_rng(5)
    vertices = rng.normal(size=(20, 3))
    empty = Mesh(vertices, np.zeros((0, 3), np.int64), vertex_colors=rng.integers(0, 256, (20, 3)))
    path = tmp_path / ("m" + suffix.split("-")[0])
    if suffix == ".obj":
        path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in vertices.tolist()))
    elif suffix == ".glb":
        write_glb(empty, path)
    elif suffix == ".off":
        save(empty, path)
    else:
        write_ply(empty, path, binary=suffix == ".ply")  # a 'face' element with 0 rows
    back = load(path)
    assert isinstance(back, PointCloud) and len(back) == 20
    np.testing.assert_allclose(back.points, vertices, atol=1e-6 if suffix == ".glb" else 0)
    assert "read as a point cloud of its 20 vertices" in _notes(back)


def test_info_shows_a_faceless_obj_as_a_point_cloud(tmp_path: Path) -> None:
    path = tmp_path / "pts.obj"
    path.write_text(_QUAD + "l 1 2\n")
    res = subprocess.run(
        [sys.executable, "-m", "meshwright", "info", str(path), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["type"] == "point cloud" and summary["points"] == 4
    assert any("line record" in w for w in summary["warnings"])


@pytest.mark.slow
def test_reference_meshes_read_with_the_faces_trimesh_reads(data_dir: Path) -> None:
    files = sorted((data_dir / "meshes").glob("*/*.obj")) + sorted(
        (data_dir / "scans" / "stanford_bunny" / "reconstruction").glob("*.ply")
    )
    assert len(files) >= 8
    for path in files:
        mesh = load(path)
        ref = trimesh.load(path, process=False, force="mesh")
        assert isinstance(mesh, Mesh), path
        assert mesh.n_faces == len(ref.faces), path
        # the same surface: equal triangle areas in total (trimesh splits vertices for UVs)
        assert mesh.area() == pytest.approx(float(ref.area), rel=1e-9), path


def test_write_then_read_of_every_mesh_format_keeps_a_cloud_a_cloud(tmp_path: Path) -> None:
    cloud = PointCloud(np.random.default_rng(6).normal(size=(10, 3)), unit="m")
    for suffix in (".ply", ".obj", ".glb", ".off"):
        save(cloud, tmp_path / f"c{suffix}")
        back = load(tmp_path / f"c{suffix}")
        assert isinstance(back, PointCloud) and len(back) == 10, suffix
