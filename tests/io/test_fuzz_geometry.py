"""Fuzzing the geometry readers: random bytes, truncations and byte corruptions of tiny valid
files must give a valid PointCloud/Mesh or a MeshwrightError, never any other exception."""

from __future__ import annotations

import copy
import json
import struct
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from meshwright.core.errors import MeshwrightError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io.gltf import read_glb, write_glb
from meshwright.io.obj import read_obj, write_obj
from meshwright.io.off import read_off, write_off
from meshwright.io.pcd import read_pcd, write_pcd
from meshwright.io.ply import read_ply, write_ply

pytestmark = pytest.mark.fuzz

Reader = Callable[[Path], Any]


def _tiny_cloud() -> PointCloud:
    rng = np.random.default_rng(7)
    return PointCloud(
        rng.normal(size=(4, 3)),
        rng.integers(0, 256, (4, 3)),
        rng.normal(size=(4, 3)),
        {"intensity": rng.random(4).astype(np.float32)},
        unit="m",
    )


def _tiny_mesh(*, textured: bool) -> Mesh:
    rng = np.random.default_rng(8)
    texture = rng.integers(0, 256, (2, 2, 3)).astype(np.uint8) if textured else None
    return Mesh(
        rng.normal(size=(4, 3)),
        [[0, 1, 2], [0, 2, 3]],
        vertex_colors=rng.integers(0, 256, (4, 3)),
        vertex_normals=rng.normal(size=(4, 3)),
        uvs=rng.random((2, 3, 2)),
        texture=texture,
    )


def _seeds(folder: Path) -> dict[str, list[bytes]]:
    """Tiny valid files of every variant, as bytes."""
    folder.mkdir(parents=True, exist_ok=True)
    seeds: dict[str, list[bytes]] = {".ply": [], ".obj": [], ".glb": [], ".pcd": [], ".off": []}
    cloud, mesh = _tiny_cloud(), _tiny_mesh(textured=False)
    for i, (binary, order) in enumerate([(True, "<"), (True, ">"), (False, "<")]):
        for j, obj in enumerate((cloud, mesh)):
            p = folder / f"seed{i}{j}.ply"
            write_ply(obj, p, binary=binary, byte_order=order)
            seeds[".ply"].append(p.read_bytes())
    for data in ("ascii", "binary", "binary_compressed"):
        p = folder / f"seed_{data}.pcd"
        write_pcd(cloud, p, data=data)
        seeds[".pcd"].append(p.read_bytes())
    p = folder / "seed.glb"
    write_glb(_tiny_mesh(textured=True), p)
    seeds[".glb"].append(p.read_bytes())
    for k, obj in enumerate((mesh, mesh.replace(vertex_colors=None), cloud)):
        p = folder / f"seed{k}.off"
        write_off(obj, p)
        seeds[".off"].append(p.read_bytes())
    seeds[".off"].append(b"OFF 4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 255 0 0\n3 0 1 2\n")
    p = folder / "seed.obj"
    write_obj(mesh, p)
    seeds[".obj"].append(p.read_bytes())
    seeds[".obj"].append(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 1\nvn 0 0 1\n"
                         b"f 1/1/1 2/2/1 3/1/1 4/2/1\nf -1 -2 -3\nf 1//1 2//1 3//1\n")  # fmt: skip
    return seeds


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One folder for every example of this module (files are overwritten, not re-created)."""
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module")
def seeds(fuzz_dir: Path) -> dict[str, list[bytes]]:
    return _seeds(fuzz_dir / "seeds")


def _check(reader: Reader, path: Path, data: bytes) -> None:
    path.write_bytes(data)
    try:
        result = reader(path)
    except MeshwrightError:
        return
    assert isinstance(result, PointCloud | Mesh)


def _damage(seed: bytes, cut: int, pos: int, value: int, op: str) -> bytes:
    data = bytearray(seed)
    if op in ("corrupt", "both") and data:
        data[pos % len(data)] = value
    if op in ("truncate", "both"):
        data = data[: cut % (len(data) + 1)]
    return bytes(data)


_READERS: dict[str, Reader] = {
    ".ply": read_ply,
    ".obj": read_obj,
    ".glb": read_glb,
    ".pcd": read_pcd,
    ".off": read_off,
}
_damages = st.tuples(
    st.integers(0, 2**20),
    st.integers(0, 2**20),
    st.integers(0, 255),
    st.sampled_from(["truncate", "corrupt", "both"]),
)
_obj_lines = st.lists(
    st.tuples(
        st.sampled_from(["v", "vt", "vn", "f", "usemtl", "mtllib", "#", "o", "g", "s"]),
        st.lists(
            st.one_of(
                st.integers(-6, 6).map(str),
                st.floats(allow_nan=True, allow_infinity=True).map(repr),
                st.sampled_from(["1/1", "1//1", "1/1/1", "-1/-1/-1", "2/", "/", "x", "seed.mtl"]),
            ),
            max_size=5,
        ),
    ).map(lambda t: (t[0] + " " + " ".join(t[1])).encode()),
    max_size=8,
).map(b"\n".join)


@pytest.mark.parametrize("suffix", sorted(_READERS))
@given(data=st.binary(max_size=512))
def test_random_bytes(fuzz_dir: Path, suffix: str, data: bytes) -> None:
    _check(_READERS[suffix], fuzz_dir / f"random{suffix}", data)


@given(data=_obj_lines)
def test_random_obj_lines(fuzz_dir: Path, data: bytes) -> None:
    _check(read_obj, fuzz_dir / "lines.obj", data)


@pytest.mark.parametrize("suffix", sorted(_READERS))
@given(pick=st.integers(0, 100), damage=_damages)
def test_damaged_files(
    fuzz_dir: Path, seeds: dict[str, list[bytes]], suffix: str, pick: int, damage: Any
) -> None:
    variants = seeds[suffix]
    _check(
        _READERS[suffix],
        fuzz_dir / f"damaged{suffix}",
        _damage(variants[pick % len(variants)], *damage),
    )


@given(damage=_damages)
def test_damaged_obj_texture(fuzz_dir: Path, damage: Any) -> None:
    """A damaged PNG behind an intact OBJ + MTL: the texture decoder must fail cleanly."""
    folder = fuzz_dir / "textured"
    if not (folder / "t.obj").exists():
        write_obj(_tiny_mesh(textured=True), folder / "t.obj")
        (folder / "good.png").write_bytes((folder / "t.png").read_bytes())
    (folder / "t.png").write_bytes(_damage((folder / "good.png").read_bytes(), *damage))
    try:
        result = read_obj(folder / "t.obj")
    except MeshwrightError:
        return
    assert isinstance(result, Mesh)


_JSON_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-2, 6),
    st.sampled_from([5120, 5121, 5123, 5125, 5126, 2**40, "VEC2", "VEC3", "SCALAR", "MAT4"]),
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([[], {}, [0], [1.0, 2.0, 3.0], [0.0] * 16, {"index": 0}, "", "x"]),
)


def _json_paths(node: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    if path:
        yield path
    items = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else []
    )
    for key, value in items:
        yield from _json_paths(value, (*path, key))


@given(edits=st.lists(st.tuples(st.integers(0, 10**6), _JSON_VALUES, st.booleans()), max_size=3))
def test_damaged_glb_json(fuzz_dir: Path, seeds: dict[str, list[bytes]], edits: Any) -> None:
    """Well-formed JSON with wrong types, missing keys and out-of-range indices."""
    seed = seeds[".glb"][0]
    size = struct.unpack_from("<I", seed, 12)[0]
    doc, blob = json.loads(seed[20 : 20 + size]), seed[28 + size :]
    for where, value, delete in edits:
        paths = list(_json_paths(doc))
        *parents, key = paths[where % len(paths)]
        node = doc
        for k in parents:
            node = node[k]
        if delete and isinstance(node, dict):
            del node[key]
        else:
            node[key] = copy.deepcopy(value)  # a value drawn twice must not alias
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    body = (
        struct.pack("<I", len(text))
        + b"JSON"
        + text
        + struct.pack("<I", len(blob))
        + b"BIN\0"
        + blob
    )
    _check(read_glb, fuzz_dir / "json.glb", b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body)
