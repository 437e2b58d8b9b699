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

This module parses the header and maps the columns to a PointCloud or Mesh; the element body
readers are in :mod:`meshwright.io._ply_body`, the writer in :mod:`meshwright.io._ply_write`
(:func:`write_ply` is re-exported here).

Integer attributes wider than 32 bits are stored as ``int``/``uint`` when their values fit, else
as ``double`` (exact to 2^53); attributes with more than one value per point, other than
``covariance``, are stored as columns ``name_0``, ``name_1``, ... and read back as such.
"""

from __future__ import annotations

import io
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import plyfile

from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io._files import read_bytes
from meshwright.io._images import read_texture
from meshwright.io._ply_body import (
    _FACE_ELEMENTS,
    _check_sizes,
    _Columns,
    _List,
    _read_ascii,
    _read_binary,
)
from meshwright.io._ply_body import _fixed_rows as _fixed_rows  # re-exported (range_grid)
from meshwright.io._ply_body import _parse_ascii_element as _parse_ascii_element
from meshwright.io._ply_body import _variable_rows as _variable_rows
from meshwright.io._ply_write import _COV_INDEX, _COV_NAMES, _FORMATS, write_ply
from meshwright.io._polygons import fan_triangulate, strips_to_triangles

__all__ = ["read_ply", "write_ply"]

_COLOR_NAMES = (
    ("red", "green", "blue"),
    ("r", "g", "b"),
    ("diffuse_red", "diffuse_green", "diffuse_blue"),
)
_NORMAL_NAMES = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))
_INDEX_NAMES = ("vertex_indices", "vertex_index")
_HEADER_END = re.compile(rb"(?:\r\n|\r|\n)end_header[ \t]*(?:\r\n|\n|\r)")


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
