"""glTF 2.0: binary GLB (read and write) and JSON .gltf with embedded or external buffers (read).

Writing (pygltflib builds the document and packs the GLB): one mesh, one primitive, one node.
POSITION is float32 (the only type glTF allows) with min/max; when the mesh lies far from the
origin (centre farther than its size) the positions are stored relative to their bounding-box
centre and the node carries that translation, so float32 keeps the detail. NORMAL float32,
COLOR_0 as normalised uint8 RGBA (alpha 255; the uint8 values are stored as they are, no
sRGB-to-linear conversion), TEXCOORD_0 float32 with ``t = 1 - v``, indices uint32, the texture
as an embedded PNG on a non-metallic PBR material. glTF keeps UVs per vertex, so vertices are
split where their corners have different UVs (numpy ``unique`` over (vertex, uv) pairs).
``Mesh.unit`` goes into ``asset.extras.unit`` (glTF itself is in metres); vertex and face
attributes are not stored.

Reading is hand-written over the JSON (pygltflib's loader raises struct.error, AttributeError
or only warns on damaged files): every node of the default scene with its world transform,
every triangle / strip / fan primitive (points give vertices only, lines are skipped), indices,
POSITION, NORMAL, COLOR_0, TEXCOORD_n of the base-colour texture, accessors with byteStride and
normalised integer types (KHR_mesh_quantization), buffers from the GLB chunk, data URIs or
files beside the .gltf. Vertices that were split for UVs are merged back (equal position,
normal and colour), restoring the mesh's connectivity and, for files written here, its vertex
order. Primitives that use several different textures get one atlas: the images side by side
(edge-padded), each primitive's UVs remapped into its tile, untextured primitives on a white
tile (noted in ``meta["warnings"]``). A file without triangles is read as a PointCloud.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
import struct
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import numpy as np
import pygltflib

from meshwright.core.atomic import write_bytes_atomic
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io._files import read_bytes
from meshwright.io._images import decode_texture, encode_png, texture_atlas
from meshwright.io._polygons import fan_triangulate, strips_to_triangles

__all__ = ["read_glb", "write_glb"]

_GLB_MAGIC = b"glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_COMPONENTS: dict[int, np.dtype[Any]] = {
    5120: np.dtype("<i1"),
    5121: np.dtype("<u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_SUPPORTED_EXTENSIONS = {"KHR_mesh_quantization", "KHR_materials_unlit"}
_MAX_DEPTH = 64
_MAX_NODE_VISITS = 100_000  # shared children can make a small file's tree exponentially large
_MAX_VERTICES = 100_000_000  # all instances together; a small file can reference much data


# ----------------------------------------------------------------------------- reading


def read_glb(
    path: str | os.PathLike[str], *, load_texture: bool = True, merge_vertices: bool = True
) -> Mesh | PointCloud:
    """Read a binary glTF (.glb) or JSON glTF (.gltf) file into one Mesh.

    Args:
        path: the .glb or .gltf file.
        load_texture: decode the base-colour texture (default); with False UVs are still read.
        merge_vertices: merge vertices with equal position, normal and colour (default), which
            undoes the per-UV splitting glTF needs; False keeps the file's vertices as they are.

    Returns:
        Mesh with vertices (n, 3) float64 in world coordinates (node transforms applied), in
        ``asset.extras.unit`` if set, else metres; faces (m, 3) int64; vertex_colors (n, 3)
        uint8, vertex_normals (n, 3) float64, uvs (m, 3, 2) float64 (v up) and texture
        (h, w, 3) uint8 where the file has them (several textures merged into one atlas).
        ``meta["warnings"]`` lists what was skipped or changed. A file with no triangles
        gives a PointCloud of its vertices.

    Raises:
        FormatError: missing file, not glTF, damaged container/JSON/accessors, indices out of
            range, required extensions meshwright cannot decode (Draco, meshopt, ...),
            textures too large to merge into one atlas.
    """
    path = Path(path)
    data = read_bytes(path)
    if data[:4] == _GLB_MAGIC:
        doc, blob = _parse_glb(data, path)
    else:
        try:
            doc = json.loads(data.decode("utf-8-sig"))
        except (ValueError, RecursionError):
            raise FormatError("neither binary glTF (GLB) nor glTF JSON", path=path) from None
        blob = None
        if not isinstance(doc, dict):
            raise FormatError("glTF JSON must be an object", path=path)
    reader = _Reader(doc, blob, path)
    try:
        # Damaged data may hold signalling NaNs or huge values: conversions must not warn
        # (the finite checks after them decide).
        with np.errstate(all="ignore"):
            return reader.mesh(load_texture=load_texture, merge_vertices=merge_vertices)
    except ValidationError as exc:
        raise FormatError(str(exc), path=path) from None


def _parse_glb(data: bytes, path: Path) -> tuple[dict[str, Any], bytes | None]:
    """The GLB container: 12-byte header, a JSON chunk, an optional BIN chunk."""
    if len(data) < 20:
        raise FormatError("truncated GLB header", path=path)
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise FormatError(f"GLB version {version}; meshwright reads glTF 2.0", path=path)
    if length > len(data):
        raise FormatError(
            f"truncated: the GLB header says {length} bytes, the file holds {len(data)}",
            path=path,
        )
    offset, doc, blob = 12, None, None
    while offset + 8 <= length:
        size, kind = struct.unpack_from("<II", data, offset)
        start, offset = offset + 8, offset + 8 + size
        if offset > length:
            raise FormatError("truncated GLB chunk", path=path)
        if doc is None:
            if kind != _CHUNK_JSON:
                raise FormatError("the first GLB chunk is not JSON", path=path)
            try:
                doc = json.loads(data[start:offset].decode("utf-8"))
            except (ValueError, RecursionError) as exc:
                raise FormatError(f"damaged GLB JSON chunk: {exc}", path=path) from None
        elif kind == _CHUNK_BIN and blob is None:
            blob = data[start:offset]
    if not isinstance(doc, dict):
        raise FormatError("GLB holds no JSON object", path=path)
    return doc, blob


class _Reader:
    """Walks one glTF document; every lookup checks type and range and raises FormatError."""

    def __init__(self, doc: dict[str, Any], blob: bytes | None, path: Path) -> None:
        self.doc, self.blob, self.path = doc, blob, path
        self.buffers: dict[int, bytes] = {}
        self.notes: list[str] = []
        self.vertex_total = 0

    # --- checked JSON access
    def fail(self, message: str) -> FormatError:
        return FormatError(message, path=self.path)

    def items(self, key: str) -> list[Any]:
        value = self.doc.get(key, [])
        if not isinstance(value, list):
            raise self.fail(f"glTF '{key}' must be a list")
        return value

    def item(self, key: str, index: Any) -> dict[str, Any]:
        values = self.items(key)
        if (
            not _is_int(index)
            or not 0 <= index < len(values)
            or not isinstance(values[index], dict)
        ):
            raise self.fail(f"glTF refers to {key}[{index!r}], which does not exist")
        found: dict[str, Any] = values[index]
        return found

    def integer(self, obj: dict[str, Any], key: str, default: int | None = None) -> int:
        value = obj.get(key, default)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise self.fail(f"glTF '{key}' must be a non-negative integer, got {value!r}")
        return value

    def numbers(self, obj: dict[str, Any], key: str, n: int, default: list[float]) -> np.ndarray:
        value = obj.get(key, default)
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.fail(f"glTF '{key}' must be {n} numbers") from None
        if arr.shape != (n,) or not np.isfinite(arr).all():
            raise self.fail(f"glTF '{key}' must be {n} finite numbers")
        return arr

    # --- binary data
    def buffer(self, index: Any) -> bytes:
        buf = self.item("buffers", index)
        if index in self.buffers:
            return self.buffers[index]
        uri = buf.get("uri")
        if uri is None:
            if self.blob is None:
                raise self.fail(f"buffer {index} has no uri and the file has no GLB BIN chunk")
            data = self.blob
        elif not isinstance(uri, str):
            raise self.fail(f"buffer {index} uri must be a string")
        else:
            data = self.uri_bytes(uri)
        length = self.integer(buf, "byteLength", 0)
        if length > len(data):
            raise self.fail(f"truncated: buffer {index} needs {length} bytes, has {len(data)}")
        self.buffers[index] = data
        return data

    def uri_bytes(self, uri: str) -> bytes:
        if uri.startswith("data:"):
            head, sep, payload = uri.partition(",")
            if not sep or not head.endswith(";base64"):
                raise self.fail("data URIs must be base64 encoded")
            try:
                return base64.b64decode(payload, validate=True)
            except (binascii.Error, ValueError) as exc:
                raise self.fail(f"bad base64 data URI: {exc}") from None
        target = self.path.parent / unquote(uri)
        try:
            return target.read_bytes()
        except OSError as exc:
            raise self.fail(f"cannot read {uri!r} beside the glTF: {exc.strerror or exc}") from None

    def view_bytes(self, index: Any) -> tuple[bytes, int, int, int | None]:
        """(buffer, start, length, byteStride) of a bufferView, checked against the buffer."""
        view = self.item("bufferViews", index)
        data = self.buffer(view.get("buffer"))
        start = self.integer(view, "byteOffset", 0)
        length = self.integer(view, "byteLength")
        stride = view.get("byteStride")
        if stride is not None:
            stride = self.integer(view, "byteStride")
        if start + length > len(data):
            raise self.fail(f"bufferView {index} runs past the end of its buffer")
        return data, start, length, stride

    def accessor(self, index: Any) -> np.ndarray:
        """(count, width) values; normalised integers become floats in [0, 1] / [-1, 1]."""
        acc = self.item("accessors", index)
        if "sparse" in acc:
            raise self.fail(f"accessor {index} is sparse, which meshwright does not read")
        count = self.integer(acc, "count")
        component, kind = acc.get("componentType"), acc.get("type")
        dtype = _COMPONENTS.get(component) if isinstance(component, int) else None
        width = _WIDTH.get(kind) if isinstance(kind, str) else None
        if dtype is None or width is None:
            raise self.fail(f"accessor {index} has an unknown componentType or type")
        elem = dtype.itemsize * width
        if "bufferView" not in acc:  # all zeros, by the spec
            if count > _MAX_VERTICES:
                raise self.fail(f"accessor {index} claims {count} values without data")
            out = np.zeros((count, width), dtype=dtype)
        else:
            data, start, length, stride = self.view_bytes(acc["bufferView"])
            stride = stride or elem
            offset = self.integer(acc, "byteOffset", 0)
            if stride < elem:
                raise self.fail(f"accessor {index}: byteStride {stride} is below its size {elem}")
            if count and offset + stride * (count - 1) + elem > length:
                raise self.fail(f"truncated: accessor {index} runs past the end of its bufferView")
            out = np.ndarray(
                (count, width), dtype, buffer=data, offset=start + offset,
                strides=(stride, dtype.itemsize),
            ).copy()  # fmt: skip
        if acc.get("normalized") and dtype.kind in "iu":
            scale = float(np.iinfo(dtype).max)
            return np.maximum(out.astype(np.float64) / scale, -1.0)
        return out.astype(np.float64) if dtype.kind == "f" else out.astype(np.int64)

    # --- scene
    def mesh(self, *, load_texture: bool, merge_vertices: bool) -> Mesh | PointCloud:
        required = self.doc.get("extensionsRequired", [])
        if not isinstance(required, list):
            raise self.fail("'extensionsRequired' must be a list")
        unknown = [
            str(e) for e in required if not (isinstance(e, str) and e in _SUPPORTED_EXTENSIONS)
        ]
        if unknown:
            raise self.fail(f"requires glTF extensions meshwright cannot decode: {unknown}")
        used = self.doc.get("extensionsUsed", [])
        if isinstance(used, list) and "KHR_texture_transform" in used:
            self.notes.append("KHR_texture_transform is not applied: UVs are as stored")
        found = [self.primitive(p, m) for p, m in self.primitives()]
        parts = [p for p in found if p is not None]
        if not parts:
            raise self.fail("glTF holds no mesh primitive with POSITION")
        return self.combine(parts, load_texture=load_texture, merge_vertices=merge_vertices)

    def primitives(self) -> list[tuple[dict[str, Any], np.ndarray]]:
        """Every primitive of every mesh node in the default scene, with its world matrix."""
        scenes = self.items("scenes")
        if scenes:
            scene = self.item("scenes", self.doc.get("scene", 0))
            roots = scene.get("nodes", [])
        else:
            children = {
                c
                for n in self.items("nodes")
                if isinstance(n, dict) and isinstance(n.get("children"), list)
                for c in n["children"]
                if _is_int(c)
            }
            roots = [i for i in range(len(self.items("nodes"))) if i not in children]
        if not isinstance(roots, list):
            raise self.fail("scene 'nodes' must be a list")
        out: list[tuple[dict[str, Any], np.ndarray]] = []
        stack = [(r, np.eye(4), 0) for r in reversed(roots)]
        visits = 0
        while stack:
            index, parent, depth = stack.pop()
            visits += 1
            if depth > _MAX_DEPTH or visits > _MAX_NODE_VISITS:
                raise self.fail("node hierarchy is too deep or too large (a cycle?)")
            node = self.item("nodes", index)
            moved = any(k in node for k in ("matrix", "translation", "rotation", "scale"))
            world = parent @ self.node_matrix(node) if moved else parent
            if "mesh" in node:
                prims = self.item("meshes", node["mesh"]).get("primitives", [])
                if not isinstance(prims, list):
                    raise self.fail("mesh 'primitives' must be a list")
                out += [(p, world) for p in prims]
            children = node.get("children", [])
            if not isinstance(children, list):
                raise self.fail("node 'children' must be a list")
            stack += [(c, world, depth + 1) for c in reversed(children)]
        return out

    def node_matrix(self, node: dict[str, Any]) -> np.ndarray:
        if "matrix" in node:
            return self.numbers(node, "matrix", 16, []).reshape(4, 4).T
        t = self.numbers(node, "translation", 3, [0.0, 0.0, 0.0])
        x, y, z, w = self.numbers(node, "rotation", 4, [0.0, 0.0, 0.0, 1.0])
        s = self.numbers(node, "scale", 3, [1.0, 1.0, 1.0])
        norm = np.sqrt(x * x + y * y + z * z + w * w) or 1.0
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        m = np.eye(4)
        m[:3, :3] = rot * s[None, :]
        m[:3, 3] = t
        return m

    def primitive(self, prim: Any, world: np.ndarray) -> dict[str, Any] | None:
        if not isinstance(prim, dict) or not isinstance(prim.get("attributes"), dict):
            raise self.fail("a mesh primitive has no 'attributes' object")
        attrs = prim["attributes"]
        if "POSITION" not in attrs:
            self.notes.append("a primitive without POSITION was skipped")
            return None
        mode = prim.get("mode", 4)
        if mode in (1, 2, 3):
            self.notes.append("line primitives were skipped")
            return None
        if mode not in (0, 4, 5, 6):
            raise self.fail(f"unknown primitive mode {mode!r}")
        pos = self.accessor(attrs["POSITION"])
        if pos.shape[1] != 3:
            raise self.fail("POSITION must be VEC3")
        n = len(pos)
        self.vertex_total += n
        if self.vertex_total > _MAX_VERTICES:
            raise self.fail(f"the scene's mesh instances hold more than {_MAX_VERTICES} vertices")
        linear = world[:3, :3]
        part: dict[str, Any] = {"vertices": pos @ linear.T + world[:3, 3]}
        if "indices" in prim:
            idx = self.accessor(prim["indices"])
            if idx.shape[1] != 1 or idx.dtype.kind != "i":
                raise self.fail("primitive indices must be an integer SCALAR accessor")
            idx = idx[:, 0]
        else:
            idx = np.arange(n, dtype=np.int64)
        if idx.size and idx.max() >= n:
            raise self.fail(f"primitive index {int(idx.max())} is beyond its {n} vertices")
        if mode == 4:
            if idx.size % 3:
                self.notes.append("a triangle list's trailing indices were ignored")
            faces = idx[: idx.size - idx.size % 3].reshape(-1, 3)
        elif mode == 5:
            faces = strips_to_triangles(idx, np.array([idx.size]))
        elif mode == 6:
            faces = idx[fan_triangulate(np.array([idx.size]))[0]]
        else:
            faces = np.zeros((0, 3), np.int64)
        if np.linalg.det(linear) < 0:
            faces = faces[:, [0, 2, 1]]
        part["faces"] = faces
        if "NORMAL" in attrs:
            nrm = self.accessor(attrs["NORMAL"])
            if nrm.shape[1] != 3:
                raise self.fail("NORMAL must be VEC3")
            if abs(np.linalg.det(linear)) > 0:
                nrm = nrm @ np.linalg.inv(linear)
                length = np.linalg.norm(nrm, axis=1, keepdims=True)
                nrm = np.divide(nrm, length, out=np.zeros_like(nrm), where=length > 0)
            part["normals"] = nrm
        if "COLOR_0" in attrs:
            col = self.accessor(attrs["COLOR_0"])
            if col.shape[1] not in (3, 4):
                raise self.fail("COLOR_0 must be VEC3 or VEC4")
            rgb = np.nan_to_num(col[:, :3].astype(np.float64), nan=0.0)
            part["colors"] = np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)
        image, tex_coord = self.material_image(prim)
        part["image"] = image
        key = f"TEXCOORD_{tex_coord}"
        if key in attrs:
            uv = self.accessor(attrs[key])
            if uv.shape[1] != 2:
                raise self.fail(f"{key} must be VEC2")
            part["uv"] = np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1)
        for k in ("normals", "colors", "uv"):
            if k in part and len(part[k]) != n:
                raise self.fail(f"primitive attribute counts differ ({k}: {len(part[k])} vs {n})")
        return part

    def material_image(self, prim: dict[str, Any]) -> tuple[int | None, int]:
        """(image index of the base-colour texture or None, its TEXCOORD set)."""
        if "material" not in prim:
            return None, 0
        pbr = self.item("materials", prim["material"]).get("pbrMetallicRoughness", {})
        info = pbr.get("baseColorTexture") if isinstance(pbr, dict) else None
        if not isinstance(info, dict) or "index" not in info:
            return None, 0
        tex_coord = self.integer(info, "texCoord", 0)
        texture = self.item("textures", info["index"])
        source = texture.get("source")
        if source is None:
            self.notes.append("a texture without a PNG/JPEG source was skipped")
            return None, tex_coord
        self.item("images", source)
        return int(source), tex_coord

    def image(self, index: int) -> np.ndarray:
        img = self.item("images", index)
        if "bufferView" in img:
            data, start, length, _ = self.view_bytes(img["bufferView"])
            encoded = data[start : start + length]
        elif isinstance(img.get("uri"), str):
            encoded = self.uri_bytes(img["uri"])
        else:
            raise self.fail(f"image {index} has neither a bufferView nor a uri")
        return decode_texture(encoded, path=self.path)

    def combine(
        self, parts: list[dict[str, Any]], *, load_texture: bool, merge_vertices: bool
    ) -> Mesh | PointCloud:
        offsets = np.cumsum([0] + [len(p["vertices"]) for p in parts])
        vertices = np.concatenate([p["vertices"] for p in parts])
        faces = np.concatenate([p["faces"] + o for p, o in zip(parts, offsets, strict=False)])
        colors = normals = uv = None
        if any("colors" in p for p in parts):
            colors = np.concatenate(
                [p.get("colors", np.full((len(p["vertices"]), 3), 255, np.uint8)) for p in parts]
            )
        if all("normals" in p for p in parts):
            normals = np.concatenate([p["normals"] for p in parts])
        elif any("normals" in p for p in parts):
            self.notes.append("normals on only some primitives: dropped")
        extras = self.doc.get("asset", {})
        extras = extras.get("extras", {}) if isinstance(extras, dict) else {}
        unit = extras.get("unit", "m") if isinstance(extras, dict) else "m"
        unit = unit if isinstance(unit, str) else None
        if len(faces) == 0:
            # points only: a point cloud, as in the other readers (no merging: the split for
            # UVs that merging undoes only happens on faces)
            self.notes.append(
                f"holds no triangles: read as a point cloud of its {len(vertices)} vertices"
            )
            return PointCloud(vertices, colors, normals, unit=unit, meta={"warnings": self.notes})
        texture = uvs = None
        textured = [p for p in parts if p["image"] is not None and "uv" in p]
        images = sorted({p["image"] for p in textured})
        single = len(images) == 1 and len(textured) == len(parts)
        if load_texture and textured and not single:
            texture, uvs = self.atlas(parts, images)
        else:
            if all("uv" in p for p in parts):
                uv = np.concatenate([p["uv"] for p in parts])
                uvs = uv[faces]
            elif any("uv" in p for p in parts):
                self.notes.append("texture coordinates on only some primitives: dropped")
            if load_texture and uvs is not None and images:
                texture = self.image(images[0])
        if merge_vertices and len(vertices):
            vertices, faces, colors, normals = _merge(vertices, faces, colors, normals)
        meta: dict[str, Any] = {"warnings": self.notes} if self.notes else {}
        return Mesh(
            vertices, faces, colors, normals, uvs, texture, unit=unit, meta=meta,
        )  # fmt: skip

    def atlas(
        self, parts: list[dict[str, Any]], images: list[int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """One texture for primitives that use several (:func:`texture_atlas`): each
        primitive's UVs mapped into its image's tile, primitives without a texture (or
        without UVs) onto a white tile. Returns the atlas and per-corner uvs (m, 3, 2)."""
        slot = {image: k for k, image in enumerate(images)}
        face_tile, corners = [], []
        for p in parts:
            m = len(p["faces"])
            if p["image"] is None or "uv" not in p:
                face_tile.append(np.full(m, -1, np.int64))
                corners.append(np.full((m, 3, 2), 0.5))
            else:
                face_tile.append(np.full(m, slot[p["image"]], np.int64))
                corners.append(p["uv"][p["faces"]])
        atlas, uvs, notes = texture_atlas(
            [self.image(i) for i in images],
            np.concatenate(face_tile),
            np.concatenate(corners),
            path=self.path,
        )
        self.notes.append(f"primitives use {len(images)} textures: {notes[0]}")
        self.notes.extend(notes[1:])
        return atlas, uvs


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _merge(
    vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray | None, normals: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Merge vertices equal in position, normal and colour; keep first-occurrence order."""
    key = [vertices] + [a.astype(np.float64) for a in (normals, colors) if a is not None]
    _, first, inverse = np.unique(
        np.concatenate(key, axis=1), axis=0, return_index=True, return_inverse=True
    )
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    keep = first[order]
    new_index = rank[inverse.ravel()]
    return (
        vertices[keep],
        new_index[faces],
        None if colors is None else colors[keep],
        None if normals is None else normals[keep],
    )


# ----------------------------------------------------------------------------- writing


def _points_as_mesh(cloud: PointCloud) -> Mesh:
    """A point cloud as a mesh without faces (its points, colours and normals)."""
    return Mesh(
        cloud.points,
        np.zeros((0, 3), np.int64),
        vertex_colors=cloud.colors,
        vertex_normals=cloud.normals,
        unit=cloud.unit,
    )


def write_glb(mesh: Mesh | PointCloud, path: str | os.PathLike[str]) -> None:
    """Write a mesh as binary glTF 2.0 (.glb), atomically; see the module docstring.

    Args:
        mesh: Mesh with at least one vertex; vertex colours, normals, uvs + texture are kept
            (a mesh without faces, or a PointCloud, is written as a POINTS primitive).
        path: target .glb file.

    Raises:
        ValidationError: not a Mesh, or a mesh without vertices.
    """
    if isinstance(mesh, PointCloud):
        mesh = _points_as_mesh(mesh)
    if not isinstance(mesh, Mesh):
        raise ValidationError(f"`mesh` must be a Mesh, got {type(mesh).__name__}")
    if mesh.n_vertices == 0:
        raise ValidationError("`mesh` has no vertices: glTF cannot hold an empty mesh")
    vertices, faces, colors, normals, uv = _split_by_uv(mesh)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre = (lo + hi) / 2.0
    far = float(np.abs(centre).max()) > float((hi - lo).max())
    origin = centre if far else np.zeros(3)
    builder = _Builder()
    position = (vertices - origin).astype(np.float32)
    attributes = pygltflib.Attributes(
        POSITION=builder.accessor(position, pygltflib.ARRAY_BUFFER, "VEC3", min_max=True)
    )
    if normals is not None:
        attributes.NORMAL = builder.accessor(
            normals.astype(np.float32), pygltflib.ARRAY_BUFFER, "VEC3"
        )
    if colors is not None:
        rgba = np.concatenate([colors, np.full((len(colors), 1), 255, np.uint8)], axis=1)
        attributes.COLOR_0 = builder.accessor(rgba, pygltflib.ARRAY_BUFFER, "VEC4", normalized=True)
    if uv is not None:
        st = np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1).astype(np.float32)
        attributes.TEXCOORD_0 = builder.accessor(st, pygltflib.ARRAY_BUFFER, "VEC2")
    primitive = pygltflib.Primitive(attributes=attributes, material=0, mode=pygltflib.POINTS)
    if len(faces):
        primitive.indices = builder.accessor(
            faces.astype(np.uint32).reshape(-1, 1), pygltflib.ELEMENT_ARRAY_BUFFER, "SCALAR"
        )
        primitive.mode = pygltflib.TRIANGLES
    pbr = pygltflib.PbrMetallicRoughness(
        baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=1.0
    )
    gltf = pygltflib.GLTF2(
        asset=pygltflib.Asset(version="2.0", generator="meshwright", extras={"unit": mesh.unit}),
        scene=0,
        scenes=[pygltflib.Scene(nodes=[0])],
        nodes=[pygltflib.Node(mesh=0, translation=origin.tolist() if far else None)],
        meshes=[pygltflib.Mesh(primitives=[primitive])],
        materials=[pygltflib.Material(pbrMetallicRoughness=pbr, name="material_0")],
    )
    if mesh.texture is not None and uv is not None:
        view = builder.view(encode_png(mesh.texture), None)
        gltf.images = [pygltflib.Image(bufferView=view, mimeType="image/png")]
        gltf.samplers = [
            pygltflib.Sampler(
                magFilter=pygltflib.LINEAR, minFilter=pygltflib.LINEAR_MIPMAP_LINEAR,
                wrapS=pygltflib.REPEAT, wrapT=pygltflib.REPEAT,
            )
        ]  # fmt: skip
        gltf.textures = [pygltflib.Texture(sampler=0, source=0)]
        pbr.baseColorTexture = pygltflib.TextureInfo(index=0, texCoord=0)
    gltf.accessors = builder.accessors
    gltf.bufferViews = builder.views
    gltf.buffers = [pygltflib.Buffer(byteLength=len(builder.blob))]
    gltf.set_binary_blob(bytes(builder.blob))
    write_bytes_atomic(path, b"".join(gltf.save_to_bytes()))


def _split_by_uv(
    mesh: Mesh,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """One glTF vertex per distinct (vertex, uv) pair; unused vertices are kept (uv 0, 0)."""
    if mesh.uvs is None or mesh.n_faces == 0:
        return mesh.vertices, mesh.faces, mesh.vertex_colors, mesh.vertex_normals, None
    uv_unique, uv_id = np.unique(mesh.uvs.reshape(-1, 2), axis=0, return_inverse=True)
    n_uv = len(uv_unique)
    corner_vertex = mesh.faces.ravel()
    unused = np.setdiff1d(np.arange(mesh.n_vertices), corner_vertex)
    keys = np.concatenate([corner_vertex * n_uv + uv_id.ravel(), unused * n_uv])
    unique, inverse = np.unique(keys, return_inverse=True)
    vertex, uv = unique // n_uv, unique % n_uv
    faces = inverse[: corner_vertex.size].reshape(-1, 3)
    colors = None if mesh.vertex_colors is None else mesh.vertex_colors[vertex]
    normals = None if mesh.vertex_normals is None else mesh.vertex_normals[vertex]
    return mesh.vertices[vertex], faces, colors, normals, uv_unique[uv]


class _Builder:
    """Accumulates the binary buffer, its bufferViews and accessors (4-byte aligned)."""

    def __init__(self) -> None:
        self.blob = bytearray()
        self.views: list[pygltflib.BufferView] = []
        self.accessors: list[pygltflib.Accessor] = []

    def view(self, data: bytes, target: int | None) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.views.append(
            pygltflib.BufferView(
                buffer=0, byteOffset=len(self.blob), byteLength=len(data), target=target
            )
        )
        self.blob += data
        return len(self.views) - 1

    def accessor(
        self,
        array: np.ndarray,
        target: int,
        kind: str,
        *,
        normalized: bool = False,
        min_max: bool = False,
    ) -> int:
        component = {v.newbyteorder("="): k for k, v in _COMPONENTS.items()}
        array = np.ascontiguousarray(array)
        view = self.view(array.astype(array.dtype.newbyteorder("<")).tobytes(), target)
        acc = pygltflib.Accessor(
            bufferView=view,
            byteOffset=0,
            componentType=component[array.dtype.newbyteorder("=")],
            count=len(array),
            type=kind,
            normalized=True if normalized else None,
        )
        if min_max:
            acc.min = [float(v) for v in array.min(axis=0)]
            acc.max = [float(v) for v in array.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1
