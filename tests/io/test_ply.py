"""PLY: exact round trips of every variant, real Stanford scans and meshes, and error messages."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import open3d as o3d
import plyfile
import pytest
import trimesh

import meshwright.io
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io._images import encode_png
from meshwright.io.ply import read_ply, write_ply

_HEAD3 = (
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\n"
)
VARIANTS = [(True, "<"), (True, ">"), (False, "<")]
HEADS = {(True, "<"): b"binary_little_endian", (True, ">"): b"binary_big_endian"}


def _cloud(n: int = 60) -> PointCloud:
    rng = np.random.default_rng(1)
    a = rng.normal(size=(n, 3, 3))
    return PointCloud(
        rng.normal(size=(n, 3)) * 100.0,
        rng.integers(0, 256, (n, 3)),
        rng.normal(size=(n, 3)),
        {
            "covariance": a @ a.transpose(0, 2, 1),
            "intensity": rng.random(n).astype(np.float32),
            "ring": rng.integers(-5, 5, n).astype(np.int16),
            "label": rng.integers(0, 255, n).astype(np.uint8),
            "timestamp": rng.random(n) * 1e9,
        },
        unit="mm",
    )


def _mesh() -> Mesh:
    rng = np.random.default_rng(2)
    n, m = 30, 40
    return Mesh(
        rng.normal(size=(n, 3)),
        rng.integers(0, n, (m, 3)),
        vertex_colors=rng.integers(0, 256, (n, 3)),
        vertex_normals=rng.normal(size=(n, 3)),
        uvs=rng.random((m, 3, 2)),
        vertex_attributes={"quality": rng.random(n)},
        face_attributes={"region": rng.integers(0, 9, m).astype(np.int32)},
        unit="m",
    )


@pytest.mark.parametrize(("binary", "order"), VARIANTS)
def test_cloud_round_trip_is_exact(tmp_path: Path, binary: bool, order: str) -> None:
    cloud = _cloud()
    path = tmp_path / "c.ply"
    write_ply(cloud, path, binary=binary, byte_order=order)
    assert (
        path.read_bytes().split(b"\n")[1]
        == b"format " + HEADS.get((binary, order), b"ascii") + b" 1.0"
    )
    back = read_ply(path)
    assert isinstance(back, PointCloud)
    np.testing.assert_array_equal(back.points, cloud.points)
    np.testing.assert_array_equal(back.colors, cloud.colors)
    np.testing.assert_array_equal(back.normals, cloud.normals)
    assert set(back.attributes) == set(cloud.attributes)
    for name, values in cloud.attributes.items():
        np.testing.assert_array_equal(back.attributes[name], values)
        assert back.attributes[name].dtype == values.dtype
    assert back.unit == "mm"


@pytest.mark.parametrize(("binary", "order"), VARIANTS)
def test_mesh_round_trip_is_exact(tmp_path: Path, binary: bool, order: str) -> None:
    mesh = _mesh()
    path = tmp_path / "m.ply"
    write_ply(mesh, path, binary=binary, byte_order=order)
    back = read_ply(path)
    assert isinstance(back, Mesh)
    for field in ("vertices", "faces", "vertex_colors", "vertex_normals", "uvs"):
        np.testing.assert_array_equal(getattr(back, field), getattr(mesh, field))
    np.testing.assert_array_equal(
        back.vertex_attributes["quality"], mesh.vertex_attributes["quality"]
    )
    np.testing.assert_array_equal(back.face_attributes["region"], mesh.face_attributes["region"])
    assert back.unit == "m"


def test_written_files_read_in_plyfile_and_trimesh(tmp_path: Path) -> None:
    mesh = _mesh().replace(uvs=None)
    path = tmp_path / "m.ply"
    write_ply(mesh, path, byte_order=">")
    ply = plyfile.PlyData.read(str(path))
    np.testing.assert_array_equal(ply["vertex"]["x"], mesh.vertices[:, 0])
    np.testing.assert_array_equal(np.stack(ply["face"]["vertex_indices"]), mesh.faces)
    tm = trimesh.load(path, process=False)
    np.testing.assert_array_equal(tm.vertices, mesh.vertices)
    np.testing.assert_array_equal(tm.faces, mesh.faces)
    cloud_path = tmp_path / "c.ply"
    write_ply(_cloud(), cloud_path, binary=False)
    o3d_cloud = o3d.io.read_point_cloud(str(cloud_path))
    np.testing.assert_allclose(np.asarray(o3d_cloud.points), _cloud().points)
    np.testing.assert_allclose(np.asarray(o3d_cloud.colors) * 255, _cloud().colors, atol=1e-6)


def test_wide_integer_attribute_is_kept(tmp_path: Path) -> None:
    ids = np.array([0, 2**40, -(2**45)], dtype=np.int64)
    small = np.array([1, 2, 3], dtype=np.int64)
    path = tmp_path / "w.ply"
    write_ply(PointCloud(np.zeros((3, 3)), attributes={"id": ids, "track_id": small}), path)
    back = read_ply(path)
    np.testing.assert_array_equal(back.attributes["id"], ids)
    assert back.attributes["track_id"].dtype == np.int32
    np.testing.assert_array_equal(back.attributes["track_id"], small)


def test_texture_is_dropped_with_a_note_not_a_python_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mesh = _mesh().replace(texture=np.zeros((4, 8, 3), np.uint8))
    path = tmp_path / "t.ply"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no UserWarning may leak
        write_ply(mesh, path)
    err = capsys.readouterr().err
    assert re.search(r"note: t\.ply: .*8x4 texture was dropped .* \.obj or \.glb", err), err
    back = read_ply(path)
    assert back.texture is None
    np.testing.assert_array_equal(back.uvs, mesh.uvs)


def test_meshlab_texture_file_comment_loads_texture(tmp_path: Path) -> None:
    mesh = _mesh().replace(vertex_colors=None, vertex_normals=None, vertex_attributes={},
                           face_attributes={})  # fmt: skip
    path = tmp_path / "t.ply"
    write_ply(mesh, path, binary=False)
    texture = np.random.default_rng(3).integers(0, 256, (5, 6, 3)).astype(np.uint8)
    (tmp_path / "tex.png").write_bytes(encode_png(texture))
    text = path.read_text().replace("comment written", "comment TextureFile tex.png\ncomment w")
    path.write_text(text)
    back = read_ply(path)
    np.testing.assert_array_equal(back.texture, texture)
    (tmp_path / "tex.png").unlink()
    missing = read_ply(path)
    assert missing.texture is None and "texture not loaded" in missing.meta["warnings"][0]


def test_polygons_are_fan_triangulated(tmp_path: Path) -> None:
    text = (
        "ply\nformat ascii 1.0\ncomment unit cm\nelement vertex 6\nproperty float x\n"
        "property float y\nproperty float z\nproperty float r\nproperty float g\n"
        "property float b\nelement face 3\nproperty list uchar int vertex_index\n"
        "property uchar flag\nend_header\n"
        + "".join(f"{i} {i * i} 0 0.5 1.0 0.0\n" for i in range(6))
        + "4 0 1 2 3 7\n5 0 1 2 3 4 8\n3 3 4 5 9\n"
    )
    path = tmp_path / "p.ply"
    path.write_text(text)
    mesh = read_ply(path)
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 1, 2], [0, 2, 3], [0, 3, 4], [3, 4, 5]]
    assert mesh.meta["triangulated_polygons"] == 2
    assert mesh.face_attributes["flag"].tolist() == [7, 7, 8, 8, 8, 9]
    assert mesh.vertex_colors.tolist() == [[128, 255, 0]] * 6
    assert mesh.unit == "cm"
    quads = plyfile.PlyData(
        [
            plyfile.PlyElement.describe(
                np.array([(i, i, 0.0) for i in range(6)], dtype=[(k, "f4") for k in "xyz"]),
                "vertex",
            ),
            plyfile.PlyElement.describe(
                np.array([([0, 1, 2, 3],), ([3, 4, 5],)], dtype=[("vertex_indices", "O")]), "face"
            ),
        ],
        byte_order=">",
    )
    quads.write(str(tmp_path / "pb.ply"))
    assert read_ply(tmp_path / "pb.ply").faces.tolist() == [[0, 1, 2], [0, 2, 3], [3, 4, 5]]


def test_nonfinite_points_are_dropped_from_clouds_but_refused_in_meshes(tmp_path: Path) -> None:
    path = tmp_path / "n.ply"
    head = _HEAD3
    path.write_text(head + "end_header\n0 0 0\nnan 1 1\n2 2 2\n")
    cloud = read_ply(path)
    assert cloud.points.tolist() == [[0, 0, 0], [2, 2, 2]]
    assert cloud.meta["dropped_nonfinite"] == 1
    path.write_text(head + "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                    "0 0 0\nnan 1 1\n2 2 2\n3 0 1 2\n")  # fmt: skip
    with pytest.raises(FormatError, match="1 mesh vertices have non-finite coordinates"):
        read_ply(path)


def test_stanford_range_scans(data_dir: Path) -> None:
    counts = {"bun000": 40256, "bun045": 40097, "bun090": 30379, "bun180": 40251,
              "bun270": 31701, "bun315": 35336}  # fmt: skip
    for name, count in counts.items():
        path = data_dir / "scans" / "stanford_bunny" / f"{name}.ply"
        cloud = meshwright.io.load(path)
        assert isinstance(cloud, PointCloud)
        assert len(cloud) == count
        assert cloud.meta["ignored_elements"] == ["range_grid"]
        assert "num_cols 512" in cloud.meta["obj_info"]
        reference = np.asarray(o3d.io.read_point_cloud(str(path)).points)
        np.testing.assert_allclose(cloud.points, reference, atol=1e-7)
        lo, hi = cloud.bounds()
        assert np.all(hi - lo < 0.25) and np.all(hi - lo > 0.03)  # a bunny in metres


def test_stanford_reconstructions(data_dir: Path) -> None:
    folder = data_dir / "scans" / "stanford_bunny" / "reconstruction"
    sizes = {"bun_zipper": (35947, 69451), "bun_zipper_res2": (8171, 16301),
             "bun_zipper_res3": (1889, 3851), "bun_zipper_res4": (453, 948)}  # fmt: skip
    for name, (n, m) in sizes.items():
        mesh = meshwright.io.load(folder / f"{name}.ply")
        assert isinstance(mesh, Mesh)
        assert (mesh.n_vertices, mesh.n_faces) == (n, m)
        assert set(mesh.vertex_attributes) == {"confidence", "intensity"}
        tm = trimesh.load(folder / f"{name}.ply", process=False)
        np.testing.assert_array_equal(mesh.faces, tm.faces)
        np.testing.assert_allclose(mesh.vertices, tm.vertices, atol=1e-7)


def test_igea_triangle_strips_decode_to_a_closed_consistent_surface(data_dir: Path) -> None:
    mesh = meshwright.io.load(data_dir / "meshes" / "common3d" / "igea.ply")
    assert mesh.n_vertices == 134345
    assert mesh.n_faces == 268686
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    assert tm.is_watertight and tm.is_winding_consistent
    assert tm.volume > 0  # outward orientation kept through the strips' alternation


def test_missing_and_wrong_format_files(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="no such file"):
        read_ply(tmp_path / "absent.ply")
    png = tmp_path / "image.ply"
    png.write_bytes(encode_png(np.zeros((2, 2, 3), np.uint8)))
    with pytest.raises(FormatError, match=r"image\.ply: not a PLY file"):
        meshwright.io.load(png)
    no_end = tmp_path / "noend.ply"
    no_end.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 1\n")
    with pytest.raises(FormatError, match="no 'end_header'"):
        read_ply(no_end)
    bad_type = tmp_path / "badtype.ply"
    bad_type.write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n1\n"
    )
    with pytest.raises(FormatError, match="bad PLY header"):
        read_ply(bad_type)


def test_truncated_and_oversized_files_fail_before_reading(tmp_path: Path) -> None:
    path = tmp_path / "c.ply"
    write_ply(_cloud(), path)
    data = path.read_bytes()
    path.write_bytes(data[:-7])
    with pytest.raises(FormatError, match="truncated: 60 'vertex' rows need at least 6840 bytes"):
        read_ply(path)
    huge = data.replace(b"element vertex 60", b"element vertex 1000000000000")
    path.write_bytes(huge)
    with pytest.raises(FormatError, match="1000000000000 'vertex' rows need at least"):
        read_ply(path)
    write_ply(_cloud(), path, binary=False)
    text = path.read_bytes()
    path.write_bytes(text.replace(b"element vertex 60", b"element vertex 1000000000000"))
    with pytest.raises(FormatError, match="rows need at least 1000000000000 lines"):
        read_ply(path)
    path.write_bytes(text[: len(text) // 2])
    with pytest.raises(FormatError, match=r"truncated|values, expected"):
        read_ply(path)


def test_bad_content_errors_name_the_problem(tmp_path: Path) -> None:
    head = _HEAD3
    face = "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    path = tmp_path / "e.ply"
    path.write_text(head + face + "0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n")
    with pytest.raises(FormatError, match=r"face indices must lie in 0\.\.2, got \[0, 9\]"):
        read_ply(path)
    path.write_text(head + face + "0 0 0\n1 0 0\n0 1 0\n3 0 1.5 2\n")
    with pytest.raises(FormatError, match=r"'vertex_indices': 1\.5 is not a valid int32"):
        read_ply(path)
    path.write_text(head + "end_header\n0 0 0\n1 x 0\n0 1 0\n")
    with pytest.raises(FormatError, match="malformed value in element 'vertex'"):
        read_ply(path)
    path.write_text(head.replace("property float z\n", "") + "end_header\n0 0\n1 0\n0 1\n")
    with pytest.raises(FormatError, match="no z property"):
        read_ply(path)


def test_writer_validates_its_input(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="`byte_order` must be"):
        write_ply(_cloud(), tmp_path / "x.ply", byte_order="=")
    with pytest.raises(ValidationError, match="PointCloud or Mesh"):
        write_ply(np.zeros((3, 3)), tmp_path / "x.ply")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="one ASCII word"):
        write_ply(PointCloud(np.zeros((1, 3)), attributes={"a b": [1.0]}), tmp_path / "x.ply")
    with pytest.raises(ValidationError, match="clashes"):
        write_ply(PointCloud(np.zeros((1, 3)), attributes={"x": [1.0]}), tmp_path / "x.ply")
    assert not (tmp_path / "x.ply").exists()


def test_registry_save_and_load(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        meshwright.io.save(_mesh(), tmp_path / "r.ply")
    back = meshwright.io.load(tmp_path / "r.ply")
    np.testing.assert_array_equal(back.faces, _mesh().faces)
    assert [p.name for p in tmp_path.iterdir()] == ["r.ply"]  # no temporary file left behind


def test_grid_shape_of_organised_data_survives_a_ply_round_trip(tmp_path: Path) -> None:
    from meshwright.surface.grid_mesh import organised_grid_mesh

    rng = np.random.default_rng(0)
    grid = np.dstack([*np.meshgrid(np.arange(6.0), np.arange(4.0)), rng.normal(size=(4, 6))])
    grid[1, 2] = np.nan  # a hole in the scan
    mesh = organised_grid_mesh(grid)
    path = tmp_path / "grid.ply"
    meshwright.io.save(mesh, path)
    back = meshwright.io.load(path)
    assert tuple(back.meta["grid_shape"]) == (4, 6)
    np.testing.assert_array_equal(
        back.vertex_attributes["grid_index"], mesh.vertex_attributes["grid_index"]
    )
    assert tuple(back.to_pointcloud().meta["grid_shape"]) == (4, 6)
