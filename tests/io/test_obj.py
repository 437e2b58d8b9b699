"""OBJ + MTL + texture: exact round trips, every index form, real meshes, materials, errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

import meshwright.io
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.io._images import encode_png
from meshwright.io.obj import read_obj, write_obj

MY_FILES = {"m.obj", "m.mtl", "m.png"}


def _textured() -> Mesh:
    rng = np.random.default_rng(4)
    n, m = 40, 60
    return Mesh(
        rng.normal(size=(n, 3)) * [1.0, 1e-4, 1e5],
        rng.integers(0, n, (m, 3)),
        vertex_colors=rng.integers(0, 256, (n, 3)),
        vertex_normals=rng.normal(size=(n, 3)),
        uvs=rng.random((m, 3, 2)),
        texture=rng.integers(0, 256, (7, 9, 3)).astype(np.uint8),
        unit="mm",
    )


def test_textured_round_trip_is_exact(tmp_path: Path) -> None:
    mesh = _textured()
    write_obj(mesh, tmp_path / "m.obj")
    assert {p.name for p in tmp_path.iterdir()} == MY_FILES
    back = read_obj(tmp_path / "m.obj")
    for field in ("vertices", "faces", "vertex_colors", "vertex_normals", "uvs", "texture"):
        np.testing.assert_array_equal(getattr(back, field), getattr(mesh, field), err_msg=field)
    assert back.unit == "mm"
    assert back.meta["materials"] == ["material_0"]
    assert back.meta["texture_file"] == str(tmp_path / "m.png")
    assert "warnings" not in back.meta


@pytest.mark.parametrize("drop", ["texture", "uvs", "vertex_normals", "vertex_colors"])
def test_partial_round_trips_are_exact(tmp_path: Path, drop: str) -> None:
    mesh = _textured().replace(texture=None)
    mesh = mesh.replace(**{drop: None})
    write_obj(mesh, tmp_path / "m.obj")
    assert {p.name for p in tmp_path.iterdir()} == {"m.obj"}
    back = read_obj(tmp_path / "m.obj")
    for field in ("vertices", "faces", "vertex_colors", "vertex_normals", "uvs"):
        expected = getattr(mesh, field)
        if expected is None:
            assert getattr(back, field) is None, field
        else:
            np.testing.assert_array_equal(getattr(back, field), expected, err_msg=field)


def test_every_index_form_and_polygon(tmp_path: Path) -> None:
    text = """# a square and a triangle, all index forms
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 1
f 1/1/1 2/2/1 3/3/1 4/4/1
f -4/-4/-1 -3/-3/-1 -1/-1/-1
v 2 2 2
f 5/1 -4/2 -3/3
"""
    (tmp_path / "a.obj").write_text(text)
    mesh = read_obj(tmp_path / "a.obj")
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 1, 3], [4, 1, 2]]
    assert mesh.meta["triangulated_polygons"] == 1
    np.testing.assert_array_equal(mesh.uvs[1], [[0, 0], [1, 1], [0, 1]])
    np.testing.assert_array_equal(mesh.uvs[3], [[0, 0], [1, 0], [1, 1]])
    assert mesh.vertex_normals is None  # the last face has none
    assert "normals on only some face corners" in mesh.meta["warnings"][0]
    (tmp_path / "b.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n")
    np.testing.assert_array_equal(read_obj(tmp_path / "b.obj").vertex_normals, [[0, 0, 1]] * 3)


def test_colours_in_0_255_and_tabs_and_comments(tmp_path: Path) -> None:
    text = "v\t0 0 0 255 0 10 # red\nv 1 0 0 0 255 0\nv 0 1 0 0 0 255\nf 1 2 3 # face\n"
    (tmp_path / "c.obj").write_text(text)
    mesh = read_obj(tmp_path / "c.obj")
    assert mesh.vertex_colors.tolist() == [[255, 0, 10], [0, 255, 0], [0, 0, 255]]
    assert mesh.faces.tolist() == [[0, 1, 2]]


def test_material_with_map_options(tmp_path: Path) -> None:
    texture = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    (tmp_path / "my tex.png").write_bytes(encode_png(texture))
    (tmp_path / "mat.mtl").write_text(
        "newmtl plain\nKd 1 0 0\nnewmtl skin\nKd 1 1 1\nmap_Kd -s 1 1 1 -clamp on my tex.png\n"
    )
    (tmp_path / "t.obj").write_text(
        "mtllib mat.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"
        "usemtl plain\nf 1/1 2/2 3/3\nusemtl skin\nf 3/3 2/2 1/1\n"
    )
    mesh = read_obj(tmp_path / "t.obj")
    np.testing.assert_array_equal(mesh.texture, texture)
    assert mesh.meta["materials"] == ["plain", "skin"]
    assert "'plain' has no map_Kd" in mesh.meta["warnings"][0]


def _nearest(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    h, w = texture.shape[:2]
    x = np.clip(np.floor(uv[:, 0] * w).astype(int), 0, w - 1)
    y = np.clip(np.floor((1.0 - uv[:, 1]) * h).astype(int), 0, h - 1)
    return texture[y, x]


def test_several_textures_are_merged_into_one_atlas(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    images = {"a": rng.integers(0, 256, (4, 6, 3)).astype(np.uint8),
              "b": rng.integers(0, 256, (7, 3, 3)).astype(np.uint8)}  # fmt: skip
    for name, image in images.items():
        (tmp_path / f"{name}.png").write_bytes(encode_png(image))
    (tmp_path / "mat.mtl").write_text(
        "newmtl a\nmap_Kd a.png\nnewmtl b\nmap_Kd b.png\nnewmtl plain\nKd 1 0 0\n"
    )
    (tmp_path / "t.obj").write_text(
        "mtllib mat.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.1 0.1\nvt 0.9 0.2\nvt 0.3 0.8\n"
        "usemtl a\nf 1/1 2/2 3/3\nusemtl b\nf 3/3 2/2 1/1\nusemtl plain\nf 1/1 3/3 2/2\n"
    )
    mesh = read_obj(tmp_path / "t.obj")
    assert mesh.texture is not None and mesh.uvs.shape == (3, 3, 2)
    assert "faces use 2 texture images: merged them into one" in " ".join(mesh.meta["warnings"])
    table = np.array([[0.1, 0.1], [0.9, 0.2], [0.3, 0.8]])
    weights = rng.dirichlet([1, 1, 1], size=100)
    for face, (name, order) in enumerate([("a", [0, 1, 2]), ("b", [2, 1, 0])]):
        original = weights @ table[order]
        merged = weights @ mesh.uvs[face]
        np.testing.assert_array_equal(
            _nearest(mesh.texture, merged), _nearest(images[name], original)
        )
    assert np.all(_nearest(mesh.texture, mesh.uvs[2]) == 255)  # untextured: the white tile
    mesh = read_obj(tmp_path / "t.obj", load_texture=False)
    assert mesh.texture is None and mesh.uvs[0].tolist() == table.tolist()


def test_missing_mtl_or_image_keeps_uvs_with_a_warning(tmp_path: Path) -> None:
    write_obj(_textured(), tmp_path / "m.obj")
    (tmp_path / "m.png").unlink()
    mesh = read_obj(tmp_path / "m.obj")
    assert mesh.texture is None and mesh.uvs is not None
    assert any("'m.png' not found" in w for w in mesh.meta["warnings"])
    (tmp_path / "m.mtl").unlink()
    mesh = read_obj(tmp_path / "m.obj")
    assert any("library 'm.mtl' not found" in w for w in mesh.meta["warnings"])
    (tmp_path / "m.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    (tmp_path / "m.mtl").write_text("newmtl material_0\nmap_Kd m.png\n")
    with pytest.raises(FormatError, match=r"m\.png: cannot decode texture image"):
        read_obj(tmp_path / "m.obj")


def test_spot_with_and_without_its_texture(data_dir: Path, tmp_path: Path) -> None:
    folder = data_dir / "meshes" / "spot_textured"
    spot = meshwright.io.load(folder / "spot_triangulated.obj")
    assert (spot.n_vertices, spot.n_faces) == (2930, 5856)
    assert spot.texture is None
    assert -0.1 < spot.uvs.min() < 0.1 and 0.9 < spot.uvs.max() < 1.1  # spot has UVs just below 0
    assert "UVs but no texture" in spot.meta["warnings"][-1]
    tm = trimesh.load(folder / "spot_triangulated.obj", process=False)  # splits UV seams
    np.testing.assert_array_equal(spot.triangles(), tm.vertices[tm.faces])
    np.testing.assert_array_equal(spot.uvs, tm.visual.uv[tm.faces])
    # the same OBJ with an MTL that names the texture: the image is loaded
    shutil.copy(folder / "spot_texture.png", tmp_path / "spot_texture.png")
    (tmp_path / "spot.mtl").write_text("newmtl spot\nmap_Kd spot_texture.png\n")
    text = (folder / "spot_triangulated.obj").read_text()
    (tmp_path / "spot.obj").write_text("mtllib spot.mtl\nusemtl spot\n" + text)
    textured = read_obj(tmp_path / "spot.obj")
    assert textured.texture.shape == (1024, 1024, 3)
    np.testing.assert_array_equal(textured.uvs, spot.uvs)


@pytest.mark.parametrize(
    ("name", "n_quads"), [("spot_quadrangulated", 2928), ("spot_control_mesh", 176)]
)
def test_quad_spots_are_triangulated_like_trimesh(data_dir: Path, name: str, n_quads: int) -> None:
    path = data_dir / "meshes" / "spot_textured" / f"{name}.obj"
    quads = meshwright.io.load(path)
    assert quads.meta["triangulated_polygons"] == n_quads
    tm = trimesh.load(path, process=False)  # splits quads along the same diagonal, reordered
    ours = np.concatenate([quads.triangles(), quads.uvs], axis=2)
    theirs = np.concatenate([tm.vertices[tm.faces], tm.visual.uv[tm.faces]], axis=2)
    np.testing.assert_array_equal(_canonical(ours), _canonical(theirs))


def _canonical(corners: np.ndarray) -> np.ndarray:
    """Triangles (m, 3, k) as a sorted set: each triangle's corners sorted, then the rows."""
    rows = np.sort(corners.view([("", corners.dtype)] * corners.shape[2])[..., 0], axis=1)
    flat = rows.view(corners.dtype).reshape(len(corners), -1)
    return flat[np.lexsort(flat.T[::-1])]


@pytest.mark.parametrize(
    ("name", "n_faces"),
    [
        ("stanford-bunny.obj", 69451),
        ("cow.obj", 5804),
        ("fandisk.obj", 12946),
        ("beetle.obj", 2053),
    ],
)
def test_common3d_meshes_agree_with_trimesh(data_dir: Path, name: str, n_faces: int) -> None:
    path = data_dir / "meshes" / "common3d" / name
    mesh = meshwright.io.load(path)
    assert mesh.n_faces == n_faces
    tm = trimesh.load(path, process=False, maintain_order=True, force="mesh")
    np.testing.assert_allclose(mesh.triangles(), tm.vertices[tm.faces])
    if name == "beetle.obj":  # hard edges: 45 vertices carry several normals
        assert "45 vertices had several normals: averaged" in mesh.meta["warnings"]
        assert any("VWBugMesh002.mtl' not found" in w for w in mesh.meta["warnings"])
        np.testing.assert_allclose(np.linalg.norm(mesh.vertex_normals, axis=1), 1.0, atol=1e-3)


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="no such file"):
        read_obj(tmp_path / "absent.obj")
    png = tmp_path / "image.obj"
    png.write_bytes(encode_png(np.zeros((2, 2, 3), np.uint8)))
    with pytest.raises(FormatError, match=r"image\.obj: holds binary data"):
        meshwright.io.load(png)
    cases = {
        "f 1 2 3\n": "no vertices",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n": "face vertex index 4 is out of range",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n": "vertex index 0",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n": "index -4 is out of range",
        "v 0 0\n": "'v' line 1 of its kind has 2 numbers",
        "v 0 0 zero\n": "malformed number in 'v' lines",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3.5\n": "malformed face index",
        "v 0 0 nan\n": "non-finite",
    }
    for text, message in cases.items():
        (tmp_path / "bad.obj").write_text(text)
        with pytest.raises(FormatError, match=message):
            read_obj(tmp_path / "bad.obj")
    with pytest.raises(ValidationError, match="must be a Mesh"):
        write_obj(np.zeros((3, 3)), tmp_path / "x.obj")  # type: ignore[arg-type]


def test_registry_save(tmp_path: Path) -> None:
    meshwright.io.save(_textured(), tmp_path / "m.obj")
    assert {p.name for p in tmp_path.iterdir()} == MY_FILES
    np.testing.assert_array_equal(
        meshwright.io.load(tmp_path / "m.obj").texture, _textured().texture
    )
