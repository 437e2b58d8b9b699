"""glTF 2.0 / GLB: round trips, validity of what is written, .gltf with data URIs, node
transforms, files from another writer (trimesh), and errors."""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np
import pygltflib
import pytest
import trimesh

import meshwright.io
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io._images import decode_texture, encode_png
from meshwright.io.gltf import read_glb, write_glb
from meshwright.io.obj import read_obj

F32 = 2.0**-23  # float32 relative precision


def _mesh(offset: float = 0.0) -> Mesh:
    rng = np.random.default_rng(5)
    n, m = 50, 80
    normals = rng.normal(size=(n, 3))
    return Mesh(
        rng.normal(size=(n, 3)) + offset,
        rng.integers(0, n, (m, 3)),
        vertex_colors=rng.integers(0, 256, (n, 3)),
        vertex_normals=normals / np.linalg.norm(normals, axis=1, keepdims=True),
        uvs=rng.random((m, 3, 2)),
        texture=rng.integers(0, 256, (6, 10, 3)).astype(np.uint8),
        unit="mm",
    )


def _split(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    size = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20 : 20 + size]), data[28 + size :]


def _assert_valid_glb(path: Path) -> pygltflib.GLTF2:
    """What GLTFLoader relies on: consistent buffers, views, accessors, min/max on POSITION."""
    gltf = pygltflib.GLTF2().load(str(path))
    blob = gltf.binary_blob()
    assert gltf.asset.version == "2.0"
    assert len(gltf.buffers) == 1 and gltf.buffers[0].byteLength == len(blob)
    for view in gltf.bufferViews:
        assert view.byteOffset % 4 == 0 and view.byteOffset + view.byteLength <= len(blob)
    sizes = {5121: 1, 5123: 2, 5125: 4, 5126: 4}
    widths = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
    (primitive,) = gltf.meshes[0].primitives
    attributes = {k: v for k, v in vars(primitive.attributes).items() if v is not None}
    counts = set()
    for name, index in [*attributes.items(), ("indices", primitive.indices)]:
        if index is None:
            continue
        acc = gltf.accessors[index]
        view = gltf.bufferViews[acc.bufferView]
        size = sizes[acc.componentType] * widths[acc.type]
        assert (view.byteOffset + (acc.byteOffset or 0)) % sizes[acc.componentType] == 0
        assert (acc.byteOffset or 0) + acc.count * size <= view.byteLength
        assert size % 4 == 0 or name == "indices"  # vertex attributes 4-byte aligned
        assert view.target == (34963 if name == "indices" else 34962)
        if name != "indices":
            counts.add(acc.count)
    assert len(counts) == 1
    pos = gltf.accessors[attributes["POSITION"]]
    view = gltf.bufferViews[pos.bufferView]
    xyz = np.frombuffer(blob, "<f4", pos.count * 3, view.byteOffset).reshape(-1, 3)
    assert pos.min == xyz.min(axis=0).tolist() and pos.max == xyz.max(axis=0).tolist()
    if primitive.indices is not None:
        acc = gltf.accessors[primitive.indices]
        view = gltf.bufferViews[acc.bufferView]
        assert np.frombuffer(blob, "<u4", acc.count, view.byteOffset).max() < pos.count
    for image in gltf.images:
        view = gltf.bufferViews[image.bufferView]
        assert image.mimeType == "image/png"
        decode_texture(blob[view.byteOffset : view.byteOffset + view.byteLength], path=path)
    return gltf


def test_textured_coloured_round_trip(tmp_path: Path) -> None:
    mesh = _mesh()
    path = tmp_path / "m.glb"
    write_glb(mesh, path)
    gltf = _assert_valid_glb(path)
    assert gltf.nodes[0].translation is None  # near the origin: no offset needed
    assert gltf.materials[0].pbrMetallicRoughness.metallicFactor == 0
    back = read_glb(path)
    np.testing.assert_allclose(back.vertices, mesh.vertices, rtol=0, atol=4 * F32)
    np.testing.assert_array_equal(back.faces, mesh.faces)
    np.testing.assert_array_equal(back.vertex_colors, mesh.vertex_colors)
    np.testing.assert_allclose(back.vertex_normals, mesh.vertex_normals, atol=F32)
    np.testing.assert_allclose(back.uvs, mesh.uvs, atol=F32)
    np.testing.assert_array_equal(back.texture, mesh.texture)
    assert back.unit == "mm"
    split = read_glb(path, merge_vertices=False)
    pairs = np.concatenate([mesh.faces.reshape(-1, 1), mesh.uvs.reshape(-1, 2)], axis=1)
    unused = mesh.n_vertices - len(np.unique(mesh.faces))  # kept, with uv (0, 0)
    assert split.n_vertices == len(np.unique(pairs, axis=0)) + unused
    np.testing.assert_allclose(split.triangles(), mesh.triangles(), atol=4 * F32)


def test_vertex_coloured_mesh_and_point_only_mesh(tmp_path: Path) -> None:
    mesh = _mesh().replace(uvs=None, texture=None, vertex_normals=None)
    write_glb(mesh, tmp_path / "c.glb")
    _assert_valid_glb(tmp_path / "c.glb")
    back = read_glb(tmp_path / "c.glb")
    np.testing.assert_array_equal(back.vertex_colors, mesh.vertex_colors)
    np.testing.assert_array_equal(back.faces, mesh.faces)
    assert back.uvs is None and back.texture is None and back.vertex_normals is None
    points = Mesh(mesh.vertices, np.zeros((0, 3)), vertex_colors=mesh.vertex_colors)
    write_glb(points, tmp_path / "p.glb")
    assert _split(tmp_path / "p.glb")[0]["meshes"][0]["primitives"][0]["mode"] == 0
    back = read_glb(tmp_path / "p.glb")  # no triangles: a point cloud, as in every reader
    assert isinstance(back, PointCloud) and len(back) == mesh.n_vertices
    np.testing.assert_array_equal(back.colors, mesh.vertex_colors)
    assert "read as a point cloud of its 50 vertices" in " ".join(back.meta["warnings"])
    write_glb(back, tmp_path / "p2.glb")  # and back: a POINTS primitive again
    again = read_glb(tmp_path / "p2.glb")
    assert isinstance(again, PointCloud)
    np.testing.assert_allclose(again.points, back.points, atol=1e-6)


def test_far_from_origin_keeps_detail_through_a_node_translation(tmp_path: Path) -> None:
    mesh = _mesh(offset=0.0)
    mesh = mesh.replace(vertices=mesh.vertices + np.array([512_345.0, 5_401_234.0, 310.0]))
    write_glb(mesh, tmp_path / "utm.glb")
    gltf = _assert_valid_glb(tmp_path / "utm.glb")
    assert gltf.nodes[0].translation is not None
    back = read_glb(tmp_path / "utm.glb")
    # float32 of the raw coordinates would be off by up to 0.25; relative to the centre ~1e-6
    assert np.abs(back.vertices - mesh.vertices).max() < 1e-5
    np.testing.assert_array_equal(back.faces, mesh.faces)


def test_trimesh_reads_what_is_written(tmp_path: Path) -> None:
    mesh = _mesh()
    write_glb(mesh, tmp_path / "m.glb")
    scene = trimesh.load(tmp_path / "m.glb")
    (geometry,) = scene.geometry.values()
    assert len(geometry.faces) == mesh.n_faces
    np.testing.assert_allclose(geometry.vertices[geometry.faces], mesh.triangles(), atol=4 * F32)
    image = geometry.visual.material.baseColorTexture
    np.testing.assert_array_equal(np.asarray(image.convert("RGB")), mesh.texture)
    np.testing.assert_allclose(geometry.visual.uv[geometry.faces], mesh.uvs, atol=F32)


def test_reads_a_glb_written_by_trimesh(tmp_path: Path) -> None:
    box = trimesh.creation.box(extents=(1, 2, 3))
    box.visual.vertex_colors = np.tile([200, 10, 30, 255], (len(box.vertices), 1))
    box.export(tmp_path / "box.glb")
    mesh = read_glb(tmp_path / "box.glb")
    assert mesh.n_faces == 12
    np.testing.assert_allclose(mesh.area(), box.area, rtol=1e-6)
    assert mesh.vertex_colors.tolist() == [[200, 10, 30]] * mesh.n_vertices


def test_gltf_with_data_uris_and_external_buffer(tmp_path: Path) -> None:
    mesh = _mesh()
    write_glb(mesh, tmp_path / "m.glb")
    doc, blob = _split(tmp_path / "m.glb")
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(
        blob
    ).decode("ascii")
    (tmp_path / "embedded.gltf").write_text(json.dumps(doc))
    embedded = meshwright.io.load(tmp_path / "embedded.gltf")
    np.testing.assert_allclose(embedded.vertices, mesh.vertices, atol=4 * F32)
    np.testing.assert_array_equal(embedded.texture, mesh.texture)
    (tmp_path / "my data.bin").write_bytes(blob)
    doc["buffers"][0]["uri"] = "my%20data.bin"
    (tmp_path / "external.gltf").write_text(json.dumps(doc))
    external = read_glb(tmp_path / "external.gltf")
    np.testing.assert_array_equal(external.faces, embedded.faces)
    doc["buffers"][0]["uri"] = "missing.bin"
    (tmp_path / "missing.gltf").write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=r"cannot read 'missing\.bin' beside the glTF"):
        read_glb(tmp_path / "missing.gltf")


def test_node_transforms_are_applied(tmp_path: Path) -> None:
    mesh = _mesh().replace(texture=None, uvs=None)
    write_glb(mesh, tmp_path / "m.glb")
    doc, blob = _split(tmp_path / "m.glb")
    doc["nodes"] = [
        {"children": [1], "translation": [10.0, 0.0, 0.0], "scale": [2.0, 2.0, 2.0]},
        {"mesh": 0, "rotation": [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)]},  # 90 degrees about z
    ]
    doc["scenes"] = [{"nodes": [0]}]
    (tmp_path / "t.gltf").write_text(json.dumps(doc))
    (tmp_path / "t.bin").write_bytes(blob)
    doc["buffers"][0]["uri"] = "t.bin"
    (tmp_path / "t.gltf").write_text(json.dumps(doc))
    back = read_glb(tmp_path / "t.gltf")
    x, y, z = mesh.vertices.T
    expected = np.stack([10.0 - 2 * y, 2 * x, 2 * z], axis=1)
    np.testing.assert_allclose(back.vertices, expected, atol=1e-5)
    rotated = np.stack([-mesh.vertex_normals[:, 1], mesh.vertex_normals[:, 0],
                        mesh.vertex_normals[:, 2]], axis=1)  # fmt: skip
    np.testing.assert_allclose(back.vertex_normals, rotated, atol=1e-6)


def test_spot_textured_round_trip(data_dir: Path, tmp_path: Path) -> None:
    folder = data_dir / "meshes" / "spot_textured"
    spot = read_obj(folder / "spot_triangulated.obj")
    texture = decode_texture((folder / "spot_texture.png").read_bytes(), path=None)
    spot = spot.replace(texture=texture, meta={})
    meshwright.io.save(spot, tmp_path / "spot.glb")
    _assert_valid_glb(tmp_path / "spot.glb")
    back = meshwright.io.load(tmp_path / "spot.glb")
    assert (back.n_vertices, back.n_faces) == (2930, 5856)
    np.testing.assert_array_equal(back.faces, spot.faces)
    np.testing.assert_allclose(back.uvs, spot.uvs, atol=2 * F32)
    np.testing.assert_array_equal(back.texture, texture)


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="no such file"):
        read_glb(tmp_path / "absent.glb")
    png = tmp_path / "image.glb"
    png.write_bytes(encode_png(np.zeros((2, 2, 3), np.uint8)))
    with pytest.raises(FormatError, match=r"image\.glb: neither binary glTF"):
        meshwright.io.load(png)
    write_glb(_mesh(), tmp_path / "m.glb")
    data = (tmp_path / "m.glb").read_bytes()
    (tmp_path / "cut.glb").write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="truncated: the GLB header says"):
        read_glb(tmp_path / "cut.glb")
    doc, blob = _split(tmp_path / "m.glb")
    cases = [
        ({"extensionsRequired": ["KHR_draco_mesh_compression"]}, "cannot decode.*draco"),
        ({"accessors": doc["accessors"][:1]}, r"accessors\[\d\], which does not exist"),
    ]  # fmt: skip
    for change, message in cases:
        broken = {**doc, **change}
        (tmp_path / "b.bin").write_bytes(blob)
        broken["buffers"] = [{"byteLength": len(blob), "uri": "b.bin"}]
        (tmp_path / "b.gltf").write_text(json.dumps(broken))
        with pytest.raises(FormatError, match=message):
            read_glb(tmp_path / "b.gltf")
    with pytest.raises(ValidationError, match="no vertices"):
        write_glb(Mesh(np.zeros((0, 3)), np.zeros((0, 3))), tmp_path / "e.glb")
    with pytest.raises(ValidationError, match="must be a Mesh"):
        write_glb(np.zeros((3, 3)), tmp_path / "e.glb")  # type: ignore[arg-type]
    assert not (tmp_path / "e.glb").exists()


# -- several textures ---------------------------------------------------------------------------
def _two_texture_glb(path: Path, *, with_plain: bool = False) -> tuple[list, list, list]:
    """A GLB with two quads, each on its own texture (and a third, untextured quad if
    ``with_plain``); returns the textures, each quad's per-vertex uvs and its positions."""
    rng = np.random.default_rng(3)
    textures = [
        rng.integers(0, 256, (4, 6, 3)).astype(np.uint8),
        rng.integers(0, 256, (8, 5, 3)).astype(np.uint8),
    ]
    uv_sets = [
        np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32),
        np.array([[1.1, 0.2], [1.9, 0.2], [1.9, 0.9], [1.1, 0.9]], np.float32),  # 2nd repeat
    ]
    quads = [np.array([[0, 0, k], [1, 0, k], [1, 1, k], [0, 1, k]], np.float32) for k in range(3)]
    blob = bytearray()
    views: list[pygltflib.BufferView] = []
    accessors: list[pygltflib.Accessor] = []

    def add(data: bytes, **acc: object) -> int:
        blob.extend(b"\0" * (-len(blob) % 4))
        views.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(data)))
        blob.extend(data)
        if not acc:
            return len(views) - 1
        accessors.append(pygltflib.Accessor(bufferView=len(views) - 1, **acc))  # type: ignore[arg-type]
        return len(accessors) - 1

    faces = np.array([0, 1, 2, 0, 2, 3], np.uint32)
    primitives = []
    for k in range(3 if with_plain else 2):
        position = add(quads[k].tobytes(), componentType=5126, count=4, type="VEC3",
                       min=quads[k].min(0).tolist(), max=quads[k].max(0).tolist())  # fmt: skip
        indices = add(faces.tobytes(), componentType=5125, count=6, type="SCALAR")
        attributes = pygltflib.Attributes(POSITION=position)
        if k < 2:
            st_ = np.stack([uv_sets[k][:, 0], 1 - uv_sets[k][:, 1]], axis=1).astype(np.float32)
            attributes.TEXCOORD_0 = add(st_.tobytes(), componentType=5126, count=4, type="VEC2")
        primitives.append(
            pygltflib.Primitive(attributes=attributes, indices=indices, material=min(k, 2))
        )
    images = [
        pygltflib.Image(bufferView=add(encode_png(t)), mimeType="image/png") for t in textures
    ]
    materials = [
        pygltflib.Material(pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
            baseColorTexture=pygltflib.TextureInfo(index=k))) for k in range(2)
    ] + [pygltflib.Material()]  # fmt: skip
    gltf = pygltflib.GLTF2(
        asset=pygltflib.Asset(version="2.0"),
        scene=0,
        scenes=[pygltflib.Scene(nodes=[0])],
        nodes=[pygltflib.Node(mesh=0)],
        meshes=[pygltflib.Mesh(primitives=primitives)],
        materials=materials,
        textures=[pygltflib.Texture(source=k) for k in range(2)],
        images=images,
        accessors=accessors,
        bufferViews=views,
        buffers=[pygltflib.Buffer(byteLength=len(blob))],
    )
    gltf.set_binary_blob(bytes(blob))
    path.write_bytes(b"".join(gltf.save_to_bytes()))
    return textures, uv_sets, quads


def _texel(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Nearest texel colours at (k, 2) uvs (v up, repeating)."""
    h, w = texture.shape[:2]
    x = np.floor((uv[:, 0] % 1.0) * w).astype(int)
    y = np.floor((1.0 - uv[:, 1] % 1.0) * h).astype(int)
    return texture[np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)]


@pytest.mark.parametrize("with_plain", [False, True])
def test_primitives_with_two_textures_share_one_atlas(tmp_path: Path, with_plain: bool) -> None:
    textures, uv_sets, _ = _two_texture_glb(tmp_path / "two.glb", with_plain=with_plain)
    mesh = read_glb(tmp_path / "two.glb")
    assert isinstance(mesh, Mesh) and mesh.n_faces == (6 if with_plain else 4)
    notes = " ".join(mesh.meta["warnings"])
    assert "primitives use 2 textures: merged them into one" in notes
    atlas = mesh.texture
    assert atlas is not None and mesh.uvs is not None
    # every point of every textured triangle shows the texel it showed in its own texture
    weights = np.random.default_rng(0).dirichlet([1, 1, 1], size=200)
    corners = np.array([0, 1, 2, 0, 2, 3]).reshape(2, 3)
    for k in range(2):
        for tri in range(2):
            face = 2 * k + tri
            original = weights @ uv_sets[k][corners[tri]].astype(np.float64)
            merged = weights @ mesh.uvs[face]
            np.testing.assert_array_equal(_texel(atlas, merged), _texel(textures[k], original))
    assert np.all((mesh.uvs >= 0) & (mesh.uvs <= 1))
    if with_plain:  # the untextured quad samples a white tile
        centre = mesh.uvs[4:].reshape(-1, 2)
        assert np.all(_texel(atlas, centre) == 255)
    # without textures the UVs of the textured quads are kept as stored
    bare = read_glb(tmp_path / "two.glb", load_texture=False)
    assert bare.texture is None


def test_writer_output_with_one_texture_is_not_an_atlas(tmp_path: Path) -> None:
    mesh = _mesh()
    write_glb(mesh, tmp_path / "one.glb")
    back = read_glb(tmp_path / "one.glb")
    np.testing.assert_array_equal(back.texture, mesh.texture)
    assert not any("atlas" in w for w in back.meta.get("warnings", []))
