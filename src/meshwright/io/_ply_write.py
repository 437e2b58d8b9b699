"""PLY writing: a point cloud or mesh as one structured array per element, written atomically.

The layout (which property holds what) is the inverse of :func:`meshwright.io.ply.read_ply`; see
:mod:`meshwright.io.ply`. Hand-written because plyfile writes list properties row by row (and
each ASCII row with its own ``savetxt`` call); here each element is one structured array.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core import progress
from meshwright.core.atomic import atomic_write
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud

__all__ = ["write_ply"]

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
_COV_NAMES = ("cov_xx", "cov_xy", "cov_xz", "cov_yy", "cov_yz", "cov_zz")
_COV_INDEX = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def write_ply(
    obj: PointCloud | Mesh,
    path: str | os.PathLike[str],
    *,
    binary: bool = True,
    byte_order: str = "<",
) -> None:
    """Write a point cloud or mesh to PLY, atomically.

    Coordinates, normals and covariances are written as ``double`` (exact round trip),
    colours as ``uchar`` red/green/blue, attributes in their own type (see
    :mod:`meshwright.io.ply`), mesh faces as ``vertex_indices`` (uchar, int) and per-corner uvs as a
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
    cloud = obj.to_pointcloud() if isinstance(obj, Mesh) else obj  # the vertex fields
    pts, colors, normals, attrs = cloud.points, cloud.colors, cloud.normals, cloud.attributes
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
