"""PLY (Stanford polygon file format): ASCII and binary little/big endian, clouds and meshes.

What maps where (reading; writing is the inverse):

- ``vertex`` x, y, z -> points / vertices (float64); red/green/blue (or r/g/b, diffuse_*;
  uchar as is, other integers scaled from their range, floats in [0, 1] times 255) -> colours;
  nx, ny, nz (or normal_x, ...) -> normals; ``cov_xx cov_xy cov_xz cov_yy cov_yz cov_zz`` ->
  the ``covariance`` attribute (n, 3, 3); every other scalar property -> ``attributes``
  (PointCloud) / ``vertex_attributes`` (Mesh) under its own name and dtype.
- ``face`` ``vertex_indices`` / ``vertex_index`` lists -> faces, polygons fan-triangulated
  (``meta["triangulated_polygons"]`` counts them); a MeshLab-style ``texcoord`` list (2 values
  per corner) -> per-corner ``uvs``; other scalar face properties -> ``face_attributes``.
  ``tristrips`` (as in igea.ply) are decoded too. A file with faces is a Mesh, any other file
  (also one whose face element is empty) a PointCloud (range grids and other elements are
  skipped and named in ``meta["ignored_elements"]``).
- ``comment unit m`` -> ``unit``; a ``comment TextureFile name.png`` (MeshLab) loads the texture.

Textures: PLY has no standard place for an image, so :func:`write_ply` keeps the UVs (as
``texcoord``) but drops the texture image, with a note (``meshwright.core.progress.note``)
that says to save .obj or .glb. An ASCII file that ends without a line break is noted (its last
row may be cut short); a last row that does not fit the header is then dropped with a note.

plyfile parses and validates the header (its type names and rules). Hand-written:

- the size checks before anything is allocated (plyfile would ``np.empty`` whatever count a
  header claims, and loops row by row to the end of the file);
- the body readers: plyfile parses ASCII one row and one property at a time in Python (2.1 s
  for bun000.ply, 0.08 s here, where its 204,800-row range grid is skipped), and reads binary
  either memory-mapped (a file changed while mapped kills the process with SIGBUS) or row by
  row; here each element is one vectorised numpy parse or ``frombuffer``;
- the body writer: plyfile writes list properties row by row (and each ASCII row with its own
  ``savetxt`` call); here each element is one structured array.

Integer attributes wider than 32 bits are stored as ``int``/``uint`` when their values fit, else
as ``double`` (exact to 2^53); attributes with more than one value per point, other than
``covariance``, are stored as columns ``name_0``, ``name_1``, ... and read back as such.
"""

from __future__ import annotations

import io
import os
import re
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain
from pathlib import Path
from typing import Any

import numpy as np
import plyfile

from meshwright.core import progress
from meshwright.core.atomic import atomic_write
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io._files import read_bytes
from meshwright.io._images import read_texture
from meshwright.io._polygons import fan_triangulate, strips_to_triangles
from meshwright.io._textlines import cut_note, dropped_cut_note, unterminated_tail

__all__ = ["read_ply", "write_ply"]

_FORMATS = {
    "ascii": "ascii",
    "<": "binary_little_endian",
    ">": "binary_big_endian",
}
_PLY_TYPE = {
    "i1": "char",
    "u1": "uchar",
    "i2": "short",
    "u2": "ushort",
    "i4": "int",
    "u4": "uint",
    "f4": "float",
    "f8": "double",
}
_COLOR_NAMES = (
    ("red", "green", "blue"),
    ("r", "g", "b"),
    ("diffuse_red", "diffuse_green", "diffuse_blue"),
)
_NORMAL_NAMES = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))
_COV_NAMES = ("cov_xx", "cov_xy", "cov_xz", "cov_yy", "cov_yz", "cov_zz")
_COV_INDEX = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
_FACE_ELEMENTS = ("face", "tristrips")
_INDEX_NAMES = ("vertex_indices", "vertex_index")
_HEADER_END = re.compile(rb"(?:\r\n|\r|\n)end_header[ \t]*(?:\r\n|\n|\r)")


@dataclass(frozen=True)
class _List:
    """A list property: per-row lengths (r,) int64 and all rows' values back to back."""

    lengths: np.ndarray
    values: np.ndarray


_Columns = dict[str, "np.ndarray | _List"]


# ----------------------------------------------------------------------------- reading


def read_ply(path: str | os.PathLike[str]) -> PointCloud | Mesh:
    """Read a PLY file (ASCII or binary, either byte order).

    Args:
        path: the .ply file.

    Returns:
        ``Mesh`` when the file has a ``face`` (or ``tristrips``) element, else ``PointCloud``:
        points/vertices (n, 3) float64 in the file's unit (``comment unit ..``, else None),
        colours (n, 3) uint8, normals (n, 3) float64, faces (m, 3) int64, per-corner uvs
        (m, 3, 2) float64, and every other property as a named attribute (see the module
        docstring). ``meta`` holds ``ply_format``, ``comments``, ``obj_info`` and any
        ``warnings``; a point cloud drops points with non-finite coordinates
        (``meta["dropped_nonfinite"]``).

    Raises:
        FormatError: missing file, not a PLY file, corrupt or truncated header or body, no
            x/y/z, face indices out of range, non-finite mesh vertices.

    Example:
        >>> import tempfile, pathlib
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "c.ply"
        >>> write_ply(PointCloud(np.eye(3), unit="m"), p)
        >>> read_ply(p)
        PointCloud(n=3, unit='m', fields=[])
    """
    path = Path(path)
    data = read_bytes(path)
    header, fmt, elements, body_start = _parse_header(data, path)
    body = data[body_start:]
    del data
    _check_sizes(fmt, elements, body, path)
    notes: list[str] = []
    # Damaged data may hold signalling NaNs or huge values: conversions must not warn (the
    # finite checks after them decide).
    with np.errstate(all="ignore"):
        if fmt == "ascii":
            columns = _read_ascii(body, elements, path, notes)
        else:
            columns = _read_binary(body, elements, fmt, path)
        return _build(columns, elements, header, fmt, path, notes)


def _parse_header(
    data: bytes, path: Path
) -> tuple[plyfile.PlyData, str, list[tuple[plyfile.PlyElement, int]], int]:
    """plyfile parses the header text, with every element count set to 0 so that it reads no
    body; the real counts are taken from the ``element`` lines here."""
    if not re.match(rb"ply(?:\r\n|\r|\n)", data[:5]):
        raise FormatError("not a PLY file (it does not start with 'ply')", path=path)
    end = _HEADER_END.search(data)
    if end is None:
        raise FormatError("PLY header has no 'end_header' line (file truncated?)", path=path)
    text = data[: end.start()].decode("ascii", errors="replace").replace("\ufffd", "?")
    lines = text.splitlines()[1:]
    counts: list[int] = []
    zeroed = ["ply"]
    for line in lines:
        fields = line.split()
        if fields[:1] == ["element"]:
            if len(fields) != 3 or not re.fullmatch(r"\d+", fields[2]):
                raise FormatError(f"bad PLY header line {line.strip()!r}", path=path)
            counts.append(int(fields[2]))
            line = f"element {fields[1]} 0"
        zeroed.append(line)
    zeroed.append("end_header\n")
    try:
        header = plyfile.PlyData.read(io.BytesIO("\n".join(zeroed).encode("ascii")))
    except (plyfile.PlyParseError, ValueError, KeyError) as exc:
        raise FormatError(f"bad PLY header: {exc}", path=path) from None
    fmt = "ascii" if header.text else header.byte_order  # "<" or ">" for binary
    elements = list(zip(header.elements, counts, strict=True))
    return header, fmt, elements, end.end()


def _check_sizes(
    fmt: str, elements: list[tuple[plyfile.PlyElement, int]], body: bytes, path: Path
) -> None:
    """Refuse counts the body cannot hold (a row is at least one line, or its fixed bytes plus
    its list lengths), before any array of that size is made."""
    available = body.count(b"\n") + 1 if fmt == "ascii" else len(body)
    needed = 0
    for elt, count in elements:
        row = 1 if fmt == "ascii" else 0
        if fmt != "ascii":
            for p in elt.properties:
                lists = isinstance(p, plyfile.PlyListProperty)
                row += np.dtype(p.len_dtype if lists else p.val_dtype).itemsize
        needed += row * count
        if needed > available:
            unit = "lines" if fmt == "ascii" else "bytes"
            raise FormatError(
                f"truncated: {count} '{elt.name}' rows need at least {needed} {unit} of data, "
                f"the file holds {available}",
                path=path,
            )


def _wanted(elements: list[tuple[plyfile.PlyElement, int]]) -> set[str]:
    return {"vertex", *_FACE_ELEMENTS} & {elt.name for elt, _ in elements}


def _read_ascii(
    body: bytes, elements: list[tuple[plyfile.PlyElement, int]], path: Path, notes: list[str]
) -> dict[str, _Columns]:
    """Every wanted element's rows; a file that ends without a line break is checked: its last
    row is dropped with a note when it does not parse (the file was cut inside it), and noted
    as possibly cut short when it does."""
    try:
        text = body.decode("ascii")
    except UnicodeDecodeError:
        raise FormatError("ASCII PLY body holds non-ASCII bytes", path=path) from None
    lines = [ln for ln in text.splitlines() if ln and not ln.isspace()]
    declared = sum(count for _, count in elements)
    tail = unterminated_tail(text)
    last = max((i for i, (_, count) in enumerate(elements) if count), default=-1)
    cut_in = last if tail is not None and len(lines) == declared else -1
    wanted = _wanted(elements)
    out: dict[str, _Columns] = {}
    pos = 0
    for i, (elt, count) in enumerate(elements):
        rows = lines[pos : pos + count]
        pos += count
        if len(rows) < count:
            raise FormatError(
                f"truncated: element '{elt.name}' declares {count} rows, the file holds "
                f"{len(rows)}",
                path=path,
            )
        if i == cut_in:
            where = f" ('{elt.name}' row {count - 1})"
            if elt.name not in wanted or elt.name in out:
                notes.append(cut_note(rows[-1].strip(), where))
                continue
            try:
                out[elt.name] = _parse_ascii_element(rows, elt, path)
            except FormatError as exc:
                try:
                    out[elt.name] = _parse_ascii_element(rows[:-1], elt, path)
                except FormatError:
                    raise exc from None
                notes.append(
                    dropped_cut_note(
                        rows[-1].strip(),
                        f"'{elt.name}' row {count - 1} of {count} does not fit the header",
                    )
                )
            else:
                notes.append(cut_note(rows[-1].strip(), where))
        elif elt.name in wanted and elt.name not in out:
            out[elt.name] = _parse_ascii_element(rows, elt, path)
    if len(lines) > declared:
        extra = len(lines) - declared
        notes.append(
            f"ignored {extra} line{'s' if extra > 1 else ''} after the {declared} rows the "
            "header declares"
        )
    return out


def _parse_ascii_element(rows: list[str], elt: plyfile.PlyElement, path: Path) -> _Columns:
    """Parse an element's rows at once: tokens as one float64 array, then each property in
    turn by a per-row cursor (lists advance it by their own length)."""
    n = len(rows)
    if n == 0:
        return _empty_columns(elt)
    try:
        table = np.loadtxt(rows, dtype=np.float64, comments=None, ndmin=2)
        width = table.shape[1]
        flat = table.ravel()
        starts = np.arange(n, dtype=np.int64) * width
        ends = starts + width
    except ValueError:
        try:
            tokens = [r.split() for r in rows]
            widths = np.fromiter(map(len, tokens), dtype=np.int64, count=n)
            flat = np.array(list(chain.from_iterable(tokens)), dtype=np.float64)
        except ValueError as exc:
            raise FormatError(
                f"malformed value in element '{elt.name}': {exc}", path=path
            ) from None
        ends = np.cumsum(widths)
        starts = ends - widths
    cur = starts.copy()
    columns: _Columns = {}
    for prop in elt.properties:
        if np.any(cur >= ends):
            raise FormatError(f"element '{elt.name}': a row ends before '{prop.name}'", path=path)
        if isinstance(prop, plyfile.PlyListProperty):
            lengths = _cast(flat[cur], np.dtype(prop.len_dtype), elt, prop, path).astype(np.int64)
            if np.any(cur + 1 + lengths > ends):
                raise FormatError(
                    f"element '{elt.name}': a '{prop.name}' list is longer than its row",
                    path=path,
                )
            total = int(lengths.sum())
            first = np.cumsum(lengths) - lengths
            idx = np.repeat(cur + 1, lengths) + (
                np.arange(total, dtype=np.int64) - np.repeat(first, lengths)
            )
            values = _cast(flat[idx], np.dtype(prop.val_dtype), elt, prop, path)
            columns[prop.name] = _List(lengths, values)
            cur = cur + 1 + lengths
        else:
            columns[prop.name] = _cast(flat[cur], np.dtype(prop.val_dtype), elt, prop, path)
            cur = cur + 1
    if np.any(cur != ends):
        row = int(np.flatnonzero(cur != ends)[0])
        raise FormatError(
            f"element '{elt.name}' row {row}: {int(ends[row] - starts[row])} values, expected "
            f"{int(cur[row] - starts[row])}",
            path=path,
        )
    return columns


def _cast(values: np.ndarray, dtype: np.dtype, elt: Any, prop: Any, path: Path) -> np.ndarray:
    """float64 tokens to a property's declared type; integers must be integral and in range."""
    dtype = dtype.newbyteorder("=")
    if dtype.kind == "f":
        return values.astype(dtype)
    info = np.iinfo(dtype)
    ok = np.isfinite(values) & (values == np.round(values))
    ok &= (values >= info.min) & (values <= info.max)
    if not np.all(ok):
        bad = float(values[~ok][0])
        raise FormatError(
            f"element '{elt.name}' property '{prop.name}': {bad!r} is not a valid {dtype.name}",
            path=path,
        )
    return values.astype(dtype)


def _empty_columns(elt: plyfile.PlyElement) -> _Columns:
    columns: _Columns = {}
    for prop in elt.properties:
        if isinstance(prop, plyfile.PlyListProperty):
            columns[prop.name] = _List(
                np.zeros(0, np.int64), np.zeros(0, np.dtype(prop.val_dtype).newbyteorder("="))
            )
        else:
            columns[prop.name] = np.zeros(0, np.dtype(prop.val_dtype).newbyteorder("="))
    return columns


def _read_binary(
    body: bytes, elements: list[tuple[plyfile.PlyElement, int]], bo: str, path: Path
) -> dict[str, _Columns]:
    """Binary bodies from the file's bytes (no memory map: a mapped file that changes while
    mapped kills the process with SIGBUS). Each element is one ``frombuffer`` when its rows
    have a fixed size: lists are assumed as long as in the first row, which is then checked
    for every row; other elements are walked row by row for their list lengths only."""
    wanted = _wanted(elements)
    out: dict[str, _Columns] = {}
    offset = 0
    last = max(i for i, (elt, _) in enumerate(elements) if elt.name in wanted) if wanted else -1
    for elt, count in elements[: last + 1]:  # elements after the last wanted one are not read
        lists = [p for p in elt.properties if isinstance(p, plyfile.PlyListProperty)]
        if not lists and elt.name not in wanted:
            offset += count * sum(np.dtype(p.val_dtype).itemsize for p in elt.properties)
            continue
        columns, offset = _fixed_rows(body, offset, elt, count, bo)
        if columns is None:
            columns, offset = _variable_rows(body, offset, elt, count, bo, path)
        if elt.name in wanted and elt.name not in out:
            out[elt.name] = columns
    return out


def _fixed_rows(
    body: bytes, offset: int, elt: plyfile.PlyElement, count: int, bo: str
) -> tuple[_Columns | None, int]:
    fields: list[Any] = []
    pos = offset
    for prop in elt.properties:
        val = np.dtype(prop.val_dtype).newbyteorder(bo)
        if isinstance(prop, plyfile.PlyListProperty):
            len_t = np.dtype(prop.len_dtype).newbyteorder(bo)
            if count == 0 or pos + len_t.itemsize > len(body):
                return None, offset
            first = int(np.frombuffer(body, len_t, 1, pos)[0])
            if first < 0:
                return None, offset
            fields += [(prop.name + " length", len_t), (prop.name, val, (first,))]
            pos += len_t.itemsize + first * val.itemsize
        else:
            fields.append((prop.name, val))
            pos += val.itemsize
    dtype = np.dtype(fields)
    if offset + count * dtype.itemsize > len(body):
        return None, offset
    rows = np.frombuffer(body, dtype, count, offset)
    columns: _Columns = {}
    for prop in elt.properties:
        values = rows[prop.name].astype(rows[prop.name].dtype.newbyteorder("="))
        if isinstance(prop, plyfile.PlyListProperty):
            k = dtype[prop.name].shape[0]
            if np.any(rows[prop.name + " length"] != k):
                return None, offset
            values = _List(np.full(count, k, np.int64), values.reshape(-1))
        columns[prop.name] = values
    return columns, offset + count * dtype.itemsize


def _variable_rows(
    body: bytes, offset: int, elt: plyfile.PlyElement, count: int, bo: str, path: Path
) -> tuple[_Columns, int]:
    """Walk the rows once for the list lengths, then gather every property's bytes at once."""
    props = elt.properties
    steps = []  # per property: (struct length format or None, length size, value size)
    for prop in props:
        val = np.dtype(prop.val_dtype).itemsize
        if isinstance(prop, plyfile.PlyListProperty):
            len_t = np.dtype(prop.len_dtype)
            steps.append((bo + len_t.char, len_t.itemsize, val))
        else:
            steps.append((None, 0, val))
    starts = np.empty((count, len(props)), np.int64)
    lengths = np.ones((count, len(props)), np.int64)
    pos, end = offset, len(body)
    try:
        for row in range(count):
            for j, (fmt, len_size, val) in enumerate(steps):
                if fmt is None:
                    starts[row, j] = pos
                    pos += val
                else:
                    n = struct.unpack_from(fmt, body, pos)[0]
                    if n < 0:
                        raise ValueError(f"negative list length {n}")
                    starts[row, j], lengths[row, j] = pos + len_size, n
                    pos += len_size + n * val
            if pos > end:
                raise ValueError("early end of file")
    except (struct.error, ValueError) as exc:
        raise FormatError(
            f"truncated or corrupt element '{elt.name}' (row {row}): {exc}", path=path
        ) from None
    raw = np.frombuffer(body, np.uint8)
    columns: _Columns = {}
    for j, prop in enumerate(props):
        dtype = np.dtype(prop.val_dtype).newbyteorder(bo)
        size = dtype.itemsize
        n = lengths[:, j]
        first = np.cumsum(n) - n
        item = np.repeat(starts[:, j], n) + size * (np.arange(int(n.sum())) - np.repeat(first, n))
        values = raw[item[:, None] + np.arange(size)].view(dtype).reshape(-1)
        values = values.astype(dtype.newbyteorder("="))
        is_list = isinstance(prop, plyfile.PlyListProperty)
        columns[prop.name] = _List(n.copy(), values) if is_list else values
    return columns, pos


def _build(
    columns: dict[str, _Columns],
    elements: list[tuple[plyfile.PlyElement, int]],
    header: plyfile.PlyData,
    fmt: str,
    path: Path,
    notes: list[str],
) -> PointCloud | Mesh:
    vertex = columns.get("vertex")
    if vertex is None:
        raise FormatError("PLY file has no 'vertex' element", path=path)
    missing = [k for k in ("x", "y", "z") if not isinstance(vertex.get(k), np.ndarray)]
    if missing:
        raise FormatError(f"'vertex' element has no {'/'.join(missing)} property", path=path)
    points = np.stack([vertex[k].astype(np.float64) for k in ("x", "y", "z")], axis=1)  # type: ignore[union-attr]
    used = {"x", "y", "z"}
    colors = _pick_colors(vertex, used)
    normals = _pick_normals(vertex, used, notes)
    attributes = _pick_attributes(vertex, used, notes, "vertex")
    comments = list(header.comments)
    unit = _comment_value(comments, "unit")
    meta: dict[str, Any] = {
        "ply_format": _FORMATS.get(fmt, fmt),
        "comments": comments,
        "obj_info": list(header.obj_info),
    }
    grid_shape = _parse_grid_shape(comments)
    if grid_shape is not None:
        meta["grid_shape"] = grid_shape
    ignored = [elt.name for elt, _ in elements if elt.name not in columns]
    if ignored:
        meta["ignored_elements"] = ignored
    is_mesh = any(name in columns for name in _FACE_ELEMENTS)
    try:
        if is_mesh:
            face_meta: dict[str, Any] = {}
            face_notes: list[str] = []
            faces, uvs, face_attrs = _pick_faces(columns, len(points), face_meta, face_notes, path)
            if len(faces) == 0 and len(points):
                # a mesh format without faces is a point cloud, as in every other reader
                notes.extend(face_notes)
                notes.append(
                    f"the file declares faces but holds none: read as a point cloud of its "
                    f"{len(points)} vertices"
                )
                is_mesh = False
            else:
                meta.update(face_meta)
                notes.extend(face_notes)
        if not is_mesh:
            finite = np.isfinite(points).all(axis=1)
            if not finite.all():
                meta["dropped_nonfinite"] = int((~finite).sum())
                notes.append(f"dropped {meta['dropped_nonfinite']} points with non-finite x/y/z")
                points = points[finite]
                colors = None if colors is None else colors[finite]
                normals = None if normals is None else normals[finite]
                attributes = {k: v[finite] for k, v in attributes.items()}
            if notes:
                meta["warnings"] = notes
            return PointCloud(points, colors, normals, attributes, unit, meta)
        if not np.isfinite(points).all():
            bad = int((~np.isfinite(points).all(axis=1)).sum())
            raise FormatError(f"{bad} mesh vertices have non-finite coordinates", path=path)
        texture = None
        texture_file = _comment_value(comments, "TextureFile")
        if uvs is not None and texture_file:
            try:
                texture = read_texture(path.parent / texture_file)
            except FormatError as exc:
                notes.append(f"texture not loaded: {exc}")
        if notes:
            meta["warnings"] = notes
        return Mesh(
            points, faces, colors, normals, uvs, texture, attributes, face_attrs, unit, meta
        )
    except ValidationError as exc:
        raise FormatError(str(exc), path=path) from None


def _grid_shape_of(meta: Any) -> tuple[int, int] | None:
    """``meta["grid_shape"]`` as (rows, cols) when it is two positive integers, else None."""
    shape = (meta or {}).get("grid_shape")
    if shape is None:
        return None
    try:
        h, w = (int(v) for v in shape)
    except (TypeError, ValueError):
        return None
    return (h, w) if h > 0 and w > 0 else None


def _parse_grid_shape(comments: Sequence[str]) -> tuple[int, int] | None:
    text = _comment_value(comments, "grid_shape")
    if text is None:
        return None
    try:
        h, w = (int(v) for v in text.split())
    except ValueError:
        return None
    return (h, w) if h > 0 and w > 0 else None


def _comment_value(comments: Sequence[str], key: str) -> str | None:
    for comment in comments:
        fields = comment.split(None, 1)
        if len(fields) == 2 and fields[0] == key:
            return fields[1].strip()
    return None


def _scalar(columns: _Columns, name: str) -> np.ndarray | None:
    col = columns.get(name)
    return col if isinstance(col, np.ndarray) else None


def _pick_colors(vertex: _Columns, used: set[str]) -> np.ndarray | None:
    for names in _COLOR_NAMES:
        cols = [_scalar(vertex, k) for k in names]
        if all(c is not None for c in cols):
            used.update(names)
            return _to_uint8(np.stack(cols, axis=1))  # type: ignore[arg-type]
    return None


def _to_uint8(rgb: np.ndarray) -> np.ndarray:
    """Colour values to uint8: uchar as is, floats in [0, 1] (or already 0-255) scaled,
    wider integers scaled from their full range unless they already lie in 0-255."""
    if rgb.dtype == np.uint8:
        return rgb
    values = np.nan_to_num(rgb.astype(np.float64), nan=0.0, posinf=255.0, neginf=0.0)
    if rgb.dtype.kind == "f":
        if values.size and values.max() <= 1.0:
            values = values * 255.0
    elif values.size and values.max() > 255:
        values = values * (255.0 / np.iinfo(rgb.dtype).max)
    return np.clip(np.round(values), 0, 255).astype(np.uint8)


def _pick_normals(vertex: _Columns, used: set[str], notes: list[str]) -> np.ndarray | None:
    for names in _NORMAL_NAMES:
        cols = [_scalar(vertex, k) for k in names]
        if all(c is not None for c in cols):
            used.update(names)
            normals = np.stack(cols, axis=1).astype(np.float64)  # type: ignore[arg-type]
            bad = ~np.isfinite(normals)
            if bad.any():
                notes.append(f"{int(bad.any(axis=1).sum())} non-finite normals set to zero")
                normals[bad] = 0.0
            return normals
    return None


def _pick_attributes(
    columns: _Columns, used: set[str], notes: list[str], owner: str
) -> dict[str, np.ndarray]:
    attrs: dict[str, np.ndarray] = {}
    if all(_scalar(columns, k) is not None for k in _COV_NAMES):
        n = len(columns[_COV_NAMES[0]])  # type: ignore[arg-type]
        cov = np.empty((n, 3, 3), dtype=np.float64)
        for name, (i, j) in zip(_COV_NAMES, _COV_INDEX, strict=True):
            cov[:, i, j] = cov[:, j, i] = columns[name]  # type: ignore[assignment]
        attrs["covariance"] = cov
        used.update(_COV_NAMES)
    for name, col in columns.items():
        if name in used:
            continue
        if isinstance(col, _List):
            notes.append(f"{owner} list property '{name}' ignored")
        else:
            attrs[name] = col
    return attrs


def _pick_faces(
    columns: dict[str, _Columns], n: int, meta: dict[str, Any], notes: list[str], path: Path
) -> tuple[np.ndarray, np.ndarray | None, dict[str, np.ndarray]]:
    faces = [np.zeros((0, 3), np.int64)]
    uvs: np.ndarray | None = None
    face_attrs: dict[str, np.ndarray] = {}
    face = columns.get("face")
    if face is not None:
        index_name = next((k for k in _INDEX_NAMES if isinstance(face.get(k), _List)), None)
        if index_name is None:
            raise FormatError("'face' element has no vertex_indices list", path=path)
        lists: _List = face[index_name]  # type: ignore[assignment]
        corners, polygon = fan_triangulate(lists.lengths)
        n_poly = int((lists.lengths > 3).sum())
        if n_poly:
            meta["triangulated_polygons"] = n_poly
        n_small = int((lists.lengths < 3).sum())
        if n_small:
            notes.append(f"dropped {n_small} faces with fewer than 3 vertices")
        faces.append(lists.values.astype(np.int64)[corners])
        used = {index_name}
        tex = face.get("texcoord")
        if isinstance(tex, _List):
            used.add("texcoord")
            if np.array_equal(tex.lengths, 2 * lists.lengths):
                uvs = tex.values.astype(np.float64).reshape(-1, 2)[corners]
            else:
                notes.append("face texcoord lists do not hold 2 values per corner: ignored")
        face_attrs = {k: v[polygon] for k, v in _pick_attributes(face, used, notes, "face").items()}
    strips = columns.get("tristrips")
    if strips is not None:
        lists_ = next((c for c in strips.values() if isinstance(c, _List)), None)
        if lists_ is None:
            raise FormatError("'tristrips' element has no index list", path=path)
        faces.append(strips_to_triangles(lists_.values, lists_.lengths))
        if face is not None:  # per-face data would no longer line up with the faces
            uvs, face_attrs = None, {}
    all_faces = np.concatenate(faces)
    if all_faces.size and (all_faces.min() < 0 or all_faces.max() >= n):
        raise FormatError(
            f"face indices must lie in 0..{n - 1}, got [{all_faces.min()}, {all_faces.max()}]",
            path=path,
        )
    return all_faces, uvs, face_attrs


# ----------------------------------------------------------------------------- writing


def write_ply(
    obj: PointCloud | Mesh,
    path: str | os.PathLike[str],
    *,
    binary: bool = True,
    byte_order: str = "<",
) -> None:
    """Write a point cloud or mesh to PLY, atomically.

    Coordinates, normals and covariances are written as ``double`` (exact round trip),
    colours as ``uchar`` red/green/blue, attributes in their own type (see the module
    docstring), mesh faces as ``vertex_indices`` (uchar, int) and per-corner uvs as a
    MeshLab-style ``texcoord`` list; ``unit`` as ``comment unit ..``.

    Args:
        obj: PointCloud, or Mesh (its texture image is dropped with a ``note:`` line via
            :func:`meshwright.core.progress.note`: PLY has no standard place for it; use .obj
            or .glb to keep it).
        path: target .ply file.
        binary: binary (default) or ASCII (floats printed with 17 significant digits).
        byte_order: ``"<"`` little endian (default) or ``">"`` big endian, for binary files.

    Raises:
        ValidationError: not a PointCloud/Mesh, bad ``byte_order``, an attribute name that is
            not a single word or clashes with a standard property, or an attribute type PLY
            cannot hold.
    """
    if not isinstance(obj, PointCloud | Mesh):
        raise ValidationError(f"`obj` must be a PointCloud or Mesh, got {type(obj).__name__}")
    if byte_order not in ("<", ">"):
        raise ValidationError(f"`byte_order` must be '<' or '>', got {byte_order!r}")
    bo = byte_order if binary else "<"
    if isinstance(obj, Mesh):
        pts, colors, normals, attrs = (
            obj.vertices,
            obj.vertex_colors,
            obj.vertex_normals,
            obj.vertex_attributes,
        )
    else:
        pts, colors, normals, attrs = obj.points, obj.colors, obj.normals, obj.attributes
    vertex = [_Col(k, "f8", pts[:, i]) for i, k in enumerate("xyz")]
    if colors is not None:
        vertex += [_Col(k, "u1", colors[:, i]) for i, k in enumerate(("red", "green", "blue"))]
    if normals is not None:
        vertex += [_Col(k, "f8", normals[:, i]) for i, k in enumerate(("nx", "ny", "nz"))]
    vertex += _attribute_columns(attrs, {c.name for c in vertex})
    elements = [("vertex", len(pts), vertex)]
    if isinstance(obj, Mesh):
        m = obj.n_faces
        face = [_Col("vertex_indices", "i4", _int32(obj.faces, "faces"), "u1")]
        if obj.uvs is not None:
            face.append(_Col("texcoord", "f8", obj.uvs.reshape(m, 6), "u1"))
        face += _attribute_columns(obj.face_attributes, {"vertex_indices", "texcoord"})
        elements.append(("face", m, face))
        if obj.texture is not None:
            progress.note(
                f"{Path(path).name}: PLY has no place for a texture image: the "
                f"{obj.texture.shape[1]}x{obj.texture.shape[0]} texture was dropped (the UVs "
                "are kept as face 'texcoord'); save as .obj or .glb to keep it"
            )
    header = _header(
        elements, _FORMATS[bo] if binary else "ascii", obj.unit, _grid_shape_of(obj.meta)
    )
    with atomic_write(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        for _, count, cols in elements:
            if binary:
                fh.write(_binary_rows(cols, count, bo))
            elif count:
                _write_ascii_rows(fh, cols, count)


@dataclass(frozen=True)
class _Col:
    """One property to write: name, PLY type code, values (rows, ...) and, for a fixed-length
    list property, the type code of its length."""

    name: str
    code: str
    values: np.ndarray
    len_code: str | None = None


def _int32(values: np.ndarray, name: str) -> np.ndarray:
    if values.size and values.max() > np.iinfo(np.int32).max:
        raise ValidationError(f"`{name}` indices exceed the int32 range PLY stores")
    return values.astype(np.int32)


def _attribute_columns(attrs: Any, taken: set[str]) -> list[_Col]:
    cols: list[_Col] = []
    for name, value in attrs.items():
        arr = np.asarray(value)
        if name == "covariance" and arr.shape[1:] == (3, 3):
            pieces = [(k, arr[:, i, j]) for k, (i, j) in zip(_COV_NAMES, _COV_INDEX, strict=True)]
        elif arr.ndim == 1:
            pieces = [(name, arr)]
        else:
            flat = arr.reshape(arr.shape[0], -1)
            pieces = [(f"{name}_{i}", flat[:, i]) for i in range(flat.shape[1])]
        for key, col in pieces:
            if not key or any(c.isspace() for c in key) or not key.isascii():
                raise ValidationError(
                    f"attribute name {key!r} cannot be a PLY property name (one ASCII word)"
                )
            if key in taken:
                raise ValidationError(f"attribute `{name}` clashes with PLY property '{key}'")
            taken.add(key)
            cols.append(_Col(key, *_ply_column(name, col)))
    return cols


def _ply_column(name: str, col: np.ndarray) -> tuple[str, np.ndarray]:
    """The PLY type code for an attribute column, and the column in that type."""
    kind, size = col.dtype.kind, col.dtype.itemsize
    if kind == "b":
        return "u1", col.astype(np.uint8)
    if kind == "f":
        return ("f4", col.astype(np.float32)) if size <= 4 else ("f8", col.astype(np.float64))
    if kind in "iu":
        if size <= 4:
            return f"{kind}{size}", col
        lo, hi = (int(col.min()), int(col.max())) if col.size else (0, 0)
        for code in (f"{kind}4",):
            info = np.iinfo(code)
            if info.min <= lo and hi <= info.max:
                return code, col.astype(code)
        if max(abs(lo), abs(hi)) <= 2**53:
            return "f8", col.astype(np.float64)
        raise ValidationError(
            f"attribute `{name}` holds integers beyond what PLY can store exactly"
        )
    raise ValidationError(f"attribute `{name}` has dtype {col.dtype}, which PLY cannot store")


def _header(
    elements: list[tuple[str, int, list[_Col]]],
    fmt: str,
    unit: str | None,
    grid_shape: Sequence[int] | None = None,
) -> str:
    lines = ["ply", f"format {fmt} 1.0", "comment written by meshwright"]
    if unit:
        lines.append(f"comment unit {unit}")
    if grid_shape is not None:  # organised data: rows x columns of the scan grid
        lines.append(f"comment grid_shape {int(grid_shape[0])} {int(grid_shape[1])}")
    for name, count, cols in elements:
        lines.append(f"element {name} {count}")
        for col in cols:
            if col.len_code:
                lines.append(
                    f"property list {_PLY_TYPE[col.len_code]} {_PLY_TYPE[col.code]} {col.name}"
                )
            else:
                lines.append(f"property {_PLY_TYPE[col.code]} {col.name}")
    lines.append("end_header")
    return "\n".join(lines) + "\n"


def _binary_rows(cols: list[_Col], count: int, bo: str) -> bytes:
    fields: list[Any] = []
    for col in cols:
        if col.len_code:
            fields.append((f"{col.name} length", col.len_code))
            fields.append((col.name, bo + col.code, col.values.shape[1:]))
        else:
            fields.append((col.name, bo + col.code))
    rows = np.empty(count, dtype=np.dtype(fields))
    for col in cols:
        if col.len_code:
            rows[f"{col.name} length"] = col.values.shape[1]
        rows[col.name] = col.values
    return rows.tobytes()


def _write_ascii_rows(fh: Any, cols: list[_Col], count: int) -> None:
    blocks: list[np.ndarray] = []
    fmts: list[str] = []
    for col in cols:
        values = np.asarray(col.values, dtype=np.float64).reshape(count, -1)
        if col.len_code:
            blocks.append(np.full((count, 1), values.shape[1], dtype=np.float64))
            fmts.append("%d")
        blocks.append(values)
        fmts += [
            "%.17g" if col.code == "f8" else "%.9g" if col.code == "f4" else "%d"
        ] * values.shape[1]
    np.savetxt(fh, np.concatenate(blocks, axis=1), fmt=fmts, delimiter=" ")
