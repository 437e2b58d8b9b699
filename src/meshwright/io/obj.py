"""Wavefront OBJ (+ MTL + texture image): triangle meshes with UVs, normals and vertex colours.

Reading understands ``v x y z [r g b]`` (colours in [0, 1], or 0-255 when any exceeds 1),
``vt``, ``vn``, ``f`` with every index form (``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``, negative
indices relative to the elements defined so far), polygons (fan-triangulated, counted in
``meta["triangulated_polygons"]``), ``mtllib`` / ``usemtl`` and the ``map_Kd`` image of the
materials used, loaded with Pillow into ``Mesh.texture`` with per-corner ``uvs`` (m, 3, 2).

Choices, each recorded in ``meta["warnings"]`` when it applies:

- a missing MTL file, material or texture image: the UVs are kept, the texture is None;
- several different ``map_Kd`` images in use: merged into one atlas (a Mesh holds one
  texture), each face's UVs remapped into its material's tile, faces of untextured materials
  on a white tile;
- a vertex used with several normals (hard edges): its normals are averaged;
- colours or UVs on only some vertices / corners: dropped;
- face corners naming ``vt`` / ``vn`` entries the file does not define (``f 1/1/1`` with no
  ``vt`` lines): those indices are ignored;
- line (``l``) and point (``p``) records: ignored, with their count;
- no faces at all: the vertices are returned as a PointCloud;
- a file that ends without a line break: noted (its last line may be cut short); when the
  last line does not parse, it is dropped.

Writing puts ``name.png`` and ``name.mtl`` beside ``name.obj`` when the mesh has a texture
(each written atomically, the OBJ last so it never names a missing file), every number as the
shortest decimal that reads back exactly (float64 round trip) and vertex colours as
``v x y z r g b`` with r, g, b = colour / 255.

Hand-written (trimesh merges and reorders vertices and Open3D drops per-corner data; neither
reports what it changed): one pass sorts lines by keyword, then each kind is parsed by one
vectorised numpy conversion (stanford-bunny.obj, 69k faces, in ~0.15 s).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core.atomic import atomic_write, write_bytes_atomic, write_text_atomic
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io._files import read_bytes
from meshwright.io._images import encode_png, read_texture, texture_atlas
from meshwright.io._polygons import fan_triangulate
from meshwright.io._textlines import bare_message, cut_note, dropped_cut_note, unterminated_tail

__all__ = ["read_obj", "write_obj"]

# map_Kd options: those taking up to N numbers, and those taking one word (on/off, r, sphere).
_MAP_NUMERIC = {"-o": 3, "-s": 3, "-t": 3, "-mm": 2, "-bm": 1, "-boost": 1, "-texres": 1}
_MAP_WORD = {"-blendu", "-blendv", "-cc", "-clamp", "-imfchan", "-type"}


@dataclass
class _Scan:
    """The lines of an OBJ file sorted by keyword (text after the keyword)."""

    v: list[str] = field(default_factory=list)
    vt: list[str] = field(default_factory=list)
    vn: list[str] = field(default_factory=list)
    f: list[str] = field(default_factory=list)
    f_base: list[tuple[int, int, int]] = field(default_factory=list)  # v/vt/vn counts so far
    f_material: list[int] = field(default_factory=list)
    materials: list[str] = field(default_factory=list)
    mtllibs: list[str] = field(default_factory=list)
    ignored: dict[str, int] = field(default_factory=dict)  # 'l' / 'p' records skipped
    unit: str | None = None


# ----------------------------------------------------------------------------- reading


def read_obj(path: str | os.PathLike[str], *, load_texture: bool = True) -> Mesh | PointCloud:
    """Read a Wavefront OBJ file, with its MTL material and texture image when present.

    Args:
        path: the .obj file.
        load_texture: load the ``map_Kd`` image named by the used material (default); with
            False the UVs are still read but no MTL or image is opened.

    Returns:
        Mesh: vertices (n, 3) float64 in the file's unit (``# unit ..`` comment, else None),
        faces (m, 3) int64, vertex_colors (n, 3) uint8 or None, vertex_normals (n, 3)
        float64 or None, uvs (m, 3, 2) float64 or None, texture (h, w, 3) uint8 or None.
        ``meta`` lists ``materials`` used, ``texture_file`` and any ``warnings``. A file
        without faces gives a PointCloud of its vertices (with a note).

    Raises:
        FormatError: missing file, binary data, no vertices, malformed numbers, vertex
            indices out of range, a corrupt texture image, textures too large to merge.

    Example:
        >>> import tempfile, pathlib
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "t.obj"
        >>> _ = p.write_text("v 0 0 0\\nv 1 0 0\\nv 1 1 0\\nv 0 1 0\\nf 1 2 3 4\\n")
        >>> read_obj(p).faces.tolist()
        [[0, 1, 2], [0, 2, 3]]
    """
    path = Path(path)
    data = read_bytes(path)
    if b"\x00" in data:
        raise FormatError("holds binary data (NUL bytes): not a text OBJ file", path=path)
    text = data.decode("utf-8", errors="replace")
    tail = unterminated_tail(text)
    try:
        return _read(text, path, load_texture, tail, [])
    except FormatError as exc:
        # a file cut inside its last line: read it without that line, or fail as it was
        cut = max(text.rfind("\n"), text.rfind("\r"))
        if tail is None or cut < 0:
            raise
        try:
            note = dropped_cut_note(tail, bare_message(exc))
            return _read(text[: cut + 1], path, load_texture, None, [note])
        except FormatError:
            raise exc from None


def _read(
    text: str, path: Path, load_texture: bool, tail: str | None, notes: list[str]
) -> Mesh | PointCloud:
    scan = _scan(text)
    if tail is not None:
        reason = _cut_reason(scan, tail)
        notes.append(cut_note(tail) if reason is None else dropped_cut_note(tail, reason))
    if not scan.v:
        raise FormatError("no vertices ('v' lines): not an OBJ file?", path=path)
    meta: dict[str, Any] = {}
    for key, what in (("l", "line"), ("p", "point")):
        count = scan.ignored.get(key, 0)
        if count:
            notes.append(
                f"ignored {count} {what} record{'s' if count > 1 else ''} ('{key}'): meshwright "
                "reads faces and vertices only"
            )
    vertices, colors = _parse_vertices(scan.v, notes, path)
    n = len(vertices)
    uv_table = _parse_table(scan.vt, 1, "vt", path)
    vn_table = _parse_table(scan.vn, 3, "vn", path)
    faces, polygon = np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    uvs = normals = None
    if scan.f:
        faces, polygon, v_idx, vt_idx, vn_idx, corners = _parse_faces(
            scan, n, len(uv_table), len(vn_table), notes, meta, path
        )
        uvs = _corner_uvs(uv_table, vt_idx, corners, notes)
        normals = _vertex_normals(vn_table, v_idx, vn_idx, n, notes)
        in_use = np.unique(np.asarray(scan.f_material, dtype=np.int64)[np.unique(polygon)])
        meta["materials"] = [scan.materials[i] for i in in_use.tolist() if i >= 0]
    elif len(vn_table) == n:
        normals = vn_table[:, :3]
    if len(faces) == 0:
        notes.append(f"holds no faces: read as a point cloud of its {n} vertices")
        meta.pop("materials", None)
        meta["warnings"] = notes
        try:
            return PointCloud(vertices, colors, normals, unit=scan.unit, meta=meta)
        except ValidationError as exc:
            raise FormatError(str(exc), path=path) from None
    texture = None
    if load_texture and (scan.mtllibs or meta.get("materials")):
        texture, uvs = _load_material_texture(path, scan, meta, notes, polygon, uvs)
    if uvs is None:
        texture = None
    elif texture is None:
        notes.append("mesh has UVs but no texture image was found for them")
    if notes:
        meta["warnings"] = notes
    try:
        return Mesh(vertices, faces, colors, normals, uvs, texture, unit=scan.unit, meta=meta)
    except ValidationError as exc:
        raise FormatError(str(exc), path=path) from None


def _cut_reason(scan: _Scan, tail: str) -> str | None:
    """Why the last line (``tail``, which has no line break) is provably incomplete, or None.

    The line is removed from ``scan`` when it is: a face with fewer than 3 corners or whose
    last corner has fewer ``/`` parts than its first, or a ``v`` / ``vt`` / ``vn`` line with
    fewer numbers than the line of its kind before it.
    """
    key = tail.split(None, 1)[0]
    if key == "f" and scan.f:
        corners = scan.f[-1].split() or [""]
        short = len(corners) < 3 or corners[-1].count("/") < corners[0].count("/")
        if short or (corners[-1].endswith("/") and not corners[0].endswith("/")):
            scan.f.pop()
            scan.f_base.pop()
            scan.f_material.pop()
            n = len(corners)
            return f"a face with {n} corner{'s' if n != 1 else ''}, the last one {corners[-1]!r}"
        return None
    rows = {"v": scan.v, "vt": scan.vt, "vn": scan.vn}.get(key)
    if rows and len(rows) > 1:
        have, before = len(rows[-1].split()), len(rows[-2].split())
        if have < before:
            rows.pop()
            return f"{have} numbers where the '{key}' line before it has {before}"
    return None


def _scan(text: str) -> _Scan:
    """One pass over the lines: sort them by keyword, remember the counts each face line's
    negative indices are relative to and the material in force."""
    scan = _Scan()
    material = -1
    known: dict[str, int] = {}
    text = text.replace("\\\r\n", " ").replace("\\\n", " ")
    v, vt, vn, f, f_base, f_material = (
        scan.v,
        scan.vt,
        scan.vn,
        scan.f,
        scan.f_base,
        scan.f_material,
    )
    for line in text.splitlines():
        head = line[:2]
        if head == "v ":  # the common cases first, without splitting the line
            v.append(line[2:].split("#", 1)[0] if "#" in line else line[2:])
            continue
        if head == "f ":
            f.append(line[2:].split("#", 1)[0] if "#" in line else line[2:])
            f_base.append((len(v), len(vt), len(vn)))
            f_material.append(material)
            continue
        parts = line.split(None, 1)
        if not parts:
            continue
        key = parts[0]
        rest = parts[1] if len(parts) == 2 else ""
        if key == "#":
            words = rest.split()
            if len(words) == 2 and words[0] == "unit":
                scan.unit = words[1]
            continue
        if "#" in rest:
            rest = rest.split("#", 1)[0]
        if key == "v":
            v.append(rest)
        elif key == "f":
            f.append(rest)
            f_base.append((len(v), len(vt), len(vn)))
            f_material.append(material)
        elif key == "vt":
            vt.append(rest)
        elif key == "vn":
            vn.append(rest)
        elif key == "usemtl":
            name = rest.strip()
            if name not in known:
                known[name] = len(scan.materials)
                scan.materials.append(name)
            material = known[name]
        elif key == "mtllib":
            scan.mtllibs.append(rest.strip())
        elif key in ("l", "p"):
            scan.ignored[key] = scan.ignored.get(key, 0) + 1
    return scan


def _parse_rows(rows: list[str], what: str, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Rows of numbers to a (rows, max width) float64 table padded with NaN, and the widths."""
    tokens = [r.split() for r in rows]
    widths = np.fromiter(map(len, tokens), dtype=np.int64, count=len(tokens))
    try:
        flat = np.array(list(chain.from_iterable(tokens)), dtype=np.float64)
    except ValueError as exc:
        raise FormatError(f"malformed number in '{what}' lines: {exc}", path=path) from None
    width = int(widths.max()) if widths.size else 0
    if widths.size and widths.min() == width:
        return flat.reshape(len(rows), width), widths
    table = np.full((len(rows), width), np.nan)
    mask = np.arange(width)[None, :] < widths[:, None]
    table[mask] = flat
    return table, widths


def _parse_table(rows: list[str], min_width: int, what: str, path: Path) -> np.ndarray:
    if not rows:
        return np.zeros((0, 3))
    table, widths = _parse_rows(rows, what, path)
    if widths.min() < min_width:
        line = int(np.argmin(widths))
        raise FormatError(
            f"'{what}' line {line + 1} of its kind has {widths[line]} numbers, "
            f"expected at least {min_width}",
            path=path,
        )
    if table.shape[1] < 3:
        table = np.concatenate([table, np.zeros((len(table), 3 - table.shape[1]))], axis=1)
    return np.nan_to_num(table, nan=0.0)


def _parse_vertices(
    rows: list[str], notes: list[str], path: Path
) -> tuple[np.ndarray, np.ndarray | None]:
    table, widths = _parse_rows(rows, "v", path)
    if widths.min() < 3:
        line = int(np.argmin(widths))
        raise FormatError(
            f"'v' line {line + 1} of its kind has {widths[line]} numbers, expected 3 or more",
            path=path,
        )
    vertices = np.ascontiguousarray(table[:, :3])
    with_color = widths >= 6
    if not with_color.any():
        return vertices, None
    if not with_color.all():
        notes.append(f"colours on only {int(with_color.sum())} of {len(rows)} vertices: dropped")
        return vertices, None
    rgb = np.nan_to_num(table[:, 3:6], nan=0.0, posinf=0.0, neginf=0.0)
    if rgb.size and rgb.max() <= 1.0:
        rgb = rgb * 255.0
    return vertices, np.clip(np.round(rgb), 0, 255).astype(np.uint8)


def _parse_corners(tokens: list[str], path: Path) -> np.ndarray:
    """Face corner tokens to (N, 3) int64 raw v/vt/vn indices, 0 where absent."""
    if not tokens:
        return np.zeros((0, 3), np.int64)
    slashes = np.char.count(np.array(tokens), "/")
    k = int(slashes.max())
    try:
        if k == 0:
            return np.stack(
                [np.array(tokens, dtype=np.int64), *([np.zeros(len(tokens), np.int64)] * 2)],
                axis=1,
            )
        if k <= 2 and slashes.min() == k:
            joined = " ".join(tokens).replace("//", "/0/").replace("/", " ").split()
            if len(joined) == len(tokens) * (k + 1):
                raw = np.array(joined, dtype=np.int64).reshape(len(tokens), k + 1)
                return np.pad(raw, ((0, 0), (0, 2 - k)))
        out = np.zeros((len(tokens), 3), np.int64)
        for i, token in enumerate(tokens):
            parts = token.split("/")
            if len(parts) > 3:
                raise ValueError(f"bad face corner {token!r}")
            for j, part in enumerate(parts):
                if part:
                    out[i, j] = int(part)
        return out
    except (ValueError, OverflowError) as exc:
        raise FormatError(f"malformed face index in 'f' lines: {exc}", path=path) from None


_Indices = tuple[np.ndarray, np.ndarray]  # 0-based indices, and whether each is present


def _resolve(raw: np.ndarray, base: np.ndarray, count: int, what: str, path: Path) -> _Indices:
    """1-based (or negative, relative) OBJ indices to 0-based ones; and which are present."""
    present = raw != 0
    idx = np.where(raw > 0, raw - 1, base + raw)
    bad = present & ((idx < 0) | (idx >= count))
    if bad.any():
        value = int(raw[bad][0])
        raise FormatError(
            f"face {what} index {value} is out of range (the file defines {count})", path=path
        )
    return np.where(present, idx, 0), present


def _resolve_optional(
    raw: np.ndarray, base: np.ndarray, count: int, what: str, notes: list[str]
) -> _Indices:
    """As :func:`_resolve` for the optional vt / vn indices: corners that name ones the file
    does not define (``f 1/1/1`` without ``vt`` lines) make the reader ignore them all, with a
    note, as trimesh and Open3D do."""
    present = raw != 0
    idx = np.where(raw > 0, raw - 1, base + raw)
    bad = present & ((idx < 0) | (idx >= count))
    if bad.any():
        value, short = int(raw[bad][0]), what.split()[-1].strip("()")
        notes.append(
            f"{int(bad.sum())} face corners name a {what} the file does not define (e.g. index "
            f"{value}; the file defines {count}): all {short} indices ignored"
        )
        return np.zeros_like(idx), np.zeros_like(present)
    return np.where(present, idx, 0), present


def _parse_faces(
    scan: _Scan, n: int, n_vt: int, n_vn: int, notes: list[str], meta: dict[str, Any], path: Path
) -> tuple[np.ndarray, np.ndarray, np.ndarray, _Indices, _Indices, np.ndarray]:
    """Faces (m, 3), the polygon of each, and per corner the v / vt / vn indices and
    triangle corners (m, 3) into the flat corner list."""
    tokens = [r.split() for r in scan.f]
    lengths = np.fromiter(map(len, tokens), dtype=np.int64, count=len(tokens))
    raw = _parse_corners(list(chain.from_iterable(tokens)), path)
    base = np.repeat(np.asarray(scan.f_base, dtype=np.int64), lengths, axis=0)
    v_idx, v_present = _resolve(raw[:, 0], base[:, 0], n, "vertex", path)
    if not v_present.all():
        raise FormatError("a face corner has vertex index 0 (OBJ indices start at 1)", path=path)
    vt_idx = _resolve_optional(raw[:, 1], base[:, 1], n_vt, "texture coordinate (vt)", notes)
    vn_idx = _resolve_optional(raw[:, 2], base[:, 2], n_vn, "normal (vn)", notes)
    corners, polygon = fan_triangulate(lengths)
    n_poly = int((lengths > 3).sum())
    if n_poly:
        meta["triangulated_polygons"] = n_poly
    n_small = int((lengths < 3).sum())
    if n_small:
        notes.append(f"dropped {n_small} faces with fewer than 3 vertices")
    return v_idx[corners], polygon, v_idx, vt_idx, vn_idx, corners


def _corner_uvs(
    uv_table: np.ndarray, vt: _Indices, corners: np.ndarray, notes: list[str]
) -> np.ndarray | None:
    idx, present = vt
    have = present[corners]
    if not have.any():
        return None
    if not have.all():
        notes.append("texture coordinates on only some face corners: UVs dropped")
        return None
    return uv_table[idx[corners]][..., :2]


def _vertex_normals(
    vn_table: np.ndarray,
    v_idx: np.ndarray,
    vn: _Indices,
    n: int,
    notes: list[str],
) -> np.ndarray | None:
    """Per-corner normals to per-vertex ones: exact when each vertex has one normal."""
    idx, present = vn
    if not present.any():
        return None
    if not present.all():
        notes.append("normals on only some face corners: normals dropped")
        return None
    if len(vn_table) == n and np.array_equal(idx, v_idx):
        return vn_table[:, :3]
    first = np.full(n, -1, np.int64)
    vertex, position = np.unique(v_idx, return_index=True)
    first[vertex] = idx[position]
    normals = np.zeros((n, 3))
    used = first >= 0
    normals[used] = vn_table[first[used], :3]
    several = idx != first[v_idx]
    if several.any():
        total = np.zeros((n, 3))
        np.add.at(total, v_idx, vn_table[idx, :3])
        length = np.linalg.norm(total, axis=1, keepdims=True)
        mixed = np.zeros(n, dtype=bool)
        mixed[v_idx[several]] = True
        averaged = np.divide(total, length, out=np.zeros_like(total), where=length > 0)
        normals[mixed] = averaged[mixed]
        notes.append(f"{int(mixed.sum())} vertices had several normals: averaged")
    return normals


# ----------------------------------------------------------------------------- materials


def _load_material_texture(
    path: Path,
    scan: _Scan,
    meta: dict[str, Any],
    notes: list[str],
    polygon: np.ndarray,
    uvs: np.ndarray | None,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The texture of the materials the faces use, and the uvs for it: one image as it is;
    several merged into one atlas (:func:`texture_atlas`), the uvs of each face mapped into
    its material's tile (faces of untextured materials onto a white tile)."""
    maps: dict[str, str] = {}
    found = False
    for lib in scan.mtllibs:
        mtl = _find_library(path.parent, lib)
        if mtl is None:
            notes.append(f"material library {lib!r} not found beside the OBJ")
            continue
        found = True
        maps.update({k: v for k, v in _parse_mtl(mtl).items() if k not in maps})
    used = meta.get("materials", [])
    images: list[str] = []
    for name in used:
        if name not in maps:
            if found:
                notes.append(f"material {name!r} has no map_Kd texture (or is not defined)")
            continue
        if maps[name] not in images:
            images.append(maps[name])
    missing = [name for name in images if not (path.parent / name).is_file()]
    for name in missing:
        notes.append(f"texture image {name!r} not found beside the OBJ")
    images = [name for name in images if name not in missing]
    if not images:
        return None, uvs
    if len(images) == 1 or uvs is None:
        meta["texture_file"] = str(path.parent / images[0])
        if len(images) > 1:
            meta["texture_files"] = [str(path.parent / name) for name in images]
        return read_texture(path.parent / images[0]), uvs
    meta["texture_files"] = [str(path.parent / name) for name in images]
    tile_of_material = np.array(
        [images.index(maps[m]) if maps.get(m) in images else -1 for m in scan.materials] + [-1],
        dtype=np.int64,
    )  # the last entry for faces before any usemtl (material -1)
    face_material = np.asarray(scan.f_material, dtype=np.int64)[polygon]
    tiles = [read_texture(path.parent / name) for name in images]
    atlas, merged, more = texture_atlas(tiles, tile_of_material[face_material], uvs, path=path)
    notes.append(f"faces use {len(images)} texture images: {more[0]}")
    notes.extend(more[1:])
    return atlas, merged


def _find_library(folder: Path, names: str) -> Path | None:
    candidates = [names, *names.split()]
    for name in candidates:
        p = folder / name.replace("\\", "/")
        if p.is_file():
            return p
    return None


def _parse_mtl(path: Path) -> dict[str, str]:
    """Material name -> map_Kd file name, from an MTL file (unreadable files give none)."""
    try:
        text = path.read_bytes().decode("utf-8", errors="replace")
    except OSError:
        return {}
    maps: dict[str, str] = {}
    current: str | None = None
    for line in text.splitlines():
        parts = line.split(None, 1)
        if len(parts) < 2:
            continue
        key, rest = parts[0], parts[1].strip()
        if key == "newmtl":
            current = rest
        elif key.lower() == "map_kd" and current is not None:
            name = _map_file_name(rest)
            if name:
                maps[current] = name.replace("\\", "/")
    return maps


def _map_file_name(rest: str) -> str:
    """The file name of a ``map_Kd [options] file`` statement (names may hold spaces)."""
    words = rest.split()
    i = 0
    while i < len(words) - 1 and (words[i] in _MAP_NUMERIC or words[i] in _MAP_WORD):
        option = words[i]
        i += 1
        if option in _MAP_WORD:
            i += 1
            continue
        taken = 0
        while taken < _MAP_NUMERIC[option] and i < len(words) - 1 and _is_number(words[i]):
            i += 1
            taken += 1
    return " ".join(words[i:])


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


# ----------------------------------------------------------------------------- writing


def write_obj(mesh: Mesh | PointCloud, path: str | os.PathLike[str]) -> None:
    """Write a mesh as OBJ, plus ``<stem>.mtl`` and ``<stem>.png`` beside it when textured.

    Every number is written as the shortest decimal that reads back exactly, so vertices,
    normals and UVs round trip bit for bit; colours are ``v x y z r g b`` with
    r, g, b = colour / 255 (exact after rounding on reading). Normals are written one per
    vertex (``vn`` i belongs to ``v`` i), UVs deduplicated. Existing ``<stem>.mtl`` and
    ``<stem>.png`` files are replaced.

    Args:
        mesh: the Mesh; vertices (n, 3) float64, optional colours, normals, uvs, texture
            (a PointCloud is written as vertices without faces).
        path: target .obj file.

    Raises:
        ValidationError: ``mesh`` is not a Mesh.
    """
    if isinstance(mesh, PointCloud):  # vertices only
        mesh = Mesh(
            mesh.points,
            np.zeros((0, 3), np.int64),
            vertex_colors=mesh.colors,
            vertex_normals=mesh.normals,
            unit=mesh.unit,
        )
    if not isinstance(mesh, Mesh):
        raise ValidationError(f"`mesh` must be a Mesh, got {type(mesh).__name__}")
    path = Path(path)
    header = ["# written by meshwright"]
    if mesh.unit:
        header.append(f"# unit {mesh.unit}")
    material = None
    if mesh.texture is not None:
        stem = path.stem
        write_bytes_atomic(path.with_name(f"{stem}.png"), encode_png(mesh.texture))
        write_text_atomic(
            path.with_name(f"{stem}.mtl"),
            "# written by meshwright\nnewmtl material_0\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\n"
            f"d 1\nillum 1\nmap_Kd {stem}.png\n",
        )
        header.append(f"mtllib {stem}.mtl")
        material = "material_0"
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(header) + "\n")
        _write_body(fh, mesh, material)


def _write_body(fh: Any, mesh: Mesh, material: str | None) -> None:
    m = mesh.n_faces
    if mesh.vertex_colors is not None:
        _write_floats(fh, "v", np.concatenate([mesh.vertices, mesh.vertex_colors / 255.0], axis=1))
    else:
        _write_floats(fh, "v", mesh.vertices)
    columns = [mesh.faces + 1]
    form = "{0}"
    if mesh.uvs is not None:
        unique, inverse = np.unique(mesh.uvs.reshape(-1, 2), axis=0, return_inverse=True)
        _write_floats(fh, "vt", unique)
        columns.append(inverse.reshape(m, 3) + 1)
        form = "{0}/{1}"
    if mesh.vertex_normals is not None:
        _write_floats(fh, "vn", mesh.vertex_normals)
        columns.append(mesh.faces + 1)
        form = "{0}/{1}/{2}" if mesh.uvs is not None else "{0}//{1}"
    if material:
        fh.write(f"usemtl {material}\n")
    if m:
        corner = form.format(*(["%d"] * len(columns)))
        table = np.stack(columns, axis=2).reshape(m, -1)
        np.savetxt(fh, table, fmt="f " + " ".join([corner] * 3))


def _write_floats(fh: Any, keyword: str, table: np.ndarray) -> None:
    """One line per row, each number as Python's shortest repr that reads back exactly."""
    fh.write("".join(f"{keyword} {' '.join(map(repr, row))}\n" for row in table.tolist()))
