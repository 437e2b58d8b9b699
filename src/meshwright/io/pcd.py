"""PCD (Point Cloud Library) files: ascii, binary and binary_compressed, v.5 and 0.7 headers.

Fields: x y z -> points; normal_x normal_y normal_z -> normals; rgb / rgba (packed 0xAARRGGBB
in a float or a uint32) -> colours (alpha is dropped); PCL's ``_`` padding fields are skipped;
every other field (curvature, intensity, FPFH histograms, ...) -> ``attributes`` under its name
in its own dtype, (n,) when COUNT is 1 else (n, COUNT) (a ``covariance`` field of COUNT 9 is
read back as (n, 3, 3)). Organised clouds (HEIGHT > 1) keep only their finite points, with
``attributes["pixel_index"]`` (row * width + col, int64) and ``meta["grid_shape"]`` =
(height, width); writing such a cloud restores the grid with NaN where points are missing.
``meta`` also holds ``viewpoint`` (tx ty tz qw qx qy qz), ``pcd_version`` and ``pcd_data``;
a ``# unit m`` comment line carries ``unit`` (PCD has no unit of its own).

Writing uses 4-byte floats for coordinates and normals by default: Open3D (0.20) reads
8-byte binary coordinates as zeros and PCL's point types expect float; ``float_size=8`` writes
doubles (exact round trip, read by meshwright, PCL's PCLPointCloud2 and Open3D's ascii reader).
Colours are written as PCL's packed float ``rgb`` (0x00RRGGBB).

Hand-written (no maintained Python PCD library handles all three encodings and organised
clouds): header parsing with every count checked against the file size before allocation,
numpy structured arrays for binary data, and python-lzf for binary_compressed, whose payload
is field-major (all x, then all y, ...).
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from itertools import chain
from pathlib import Path
from typing import Any

import lzf
import numpy as np

from meshwright.core.atomic import atomic_write
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.io._files import read_bytes
from meshwright.io._textlines import cut_note, dropped_cut_note, unterminated_tail

__all__ = ["read_pcd", "write_pcd"]

_TYPES = {
    ("F", 4): "f4", ("F", 8): "f8",
    ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4", ("I", 8): "i8",
    ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8",
}  # fmt: skip
_KEYS = {"VERSION", "FIELDS", "COLUMNS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT",
         "VIEWPOINT", "POINTS", "DATA"}  # fmt: skip
_DATA = ("ascii", "binary", "binary_compressed")
_DEFAULT_VIEWPOINT: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
_NORMALS = ("normal_x", "normal_y", "normal_z")
_MAX_HEADER_LINES = 1000
# LZF encodes at most 264 bytes in a 3-byte back reference: no payload expands more than ~88x.
_LZF_MAX_RATIO = 100


@dataclass(frozen=True)
class _Field:
    name: str
    type: str  # "F", "I" or "U"
    size: int
    count: int

    @property
    def dtype(self) -> np.dtype:
        return np.dtype("<" + _TYPES[(self.type, self.size)])


@dataclass(frozen=True)
class _Header:
    version: str
    fields: list[_Field]
    width: int
    height: int
    points: int
    viewpoint: tuple[float, ...]
    data: str
    unit: str | None

    @property
    def point_size(self) -> int:
        return sum(f.size * f.count for f in self.fields)


# ----------------------------------------------------------------------------- reading


def read_pcd(path: str | os.PathLike[str]) -> PointCloud:
    """Read a PCD file (ascii, binary or binary_compressed; organised or not).

    Args:
        path: the .pcd file.

    Returns:
        PointCloud: points (n, 3) float64 (finite points only), colors (n, 3) uint8 from
        rgb/rgba, normals (n, 3) float64 (non-finite ones set to 0, noted in
        ``meta["warnings"]``), other fields as attributes; organised clouds add
        ``attributes["pixel_index"]`` (n,) int64 and ``meta["grid_shape"]`` (height, width).

    Raises:
        FormatError: missing file, not a PCD file, inconsistent header, truncated or corrupt
            data, or no x/y/z fields (e.g. a PCL image cloud holding only rgba).

    Example:
        >>> import tempfile, pathlib
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "c.pcd"
        >>> write_pcd(PointCloud(np.eye(3)), p, data="ascii")
        >>> read_pcd(p).points.tolist()
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    path = Path(path)
    data = read_bytes(path)
    header, start = _parse_header(data, path)
    body = memoryview(data)[start:]
    notes: list[str] = []
    # Damaged data may hold signalling NaNs or huge values: conversions must not warn (the
    # finite checks after them decide).
    with np.errstate(all="ignore"):
        if header.data == "ascii":
            columns = _read_ascii(bytes(body), header, path, notes)
        elif header.data == "binary":
            columns = _read_binary(body, header, path)
        else:
            columns = _read_compressed(body, header, path)
        return _build(columns, header, path, notes)


def _parse_header(data: bytes, path: Path) -> tuple[_Header, int]:
    entries: dict[str, list[str]] = {}
    unit = None
    pos = 0
    for _ in range(_MAX_HEADER_LINES):
        if pos >= len(data):
            break
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end
        raw, pos = data[pos:end], end + 1
        try:
            line = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            raise FormatError("not a PCD file (its header is not ASCII text)", path=path) from None
        if not line:
            continue
        if line.startswith("#"):
            words = line[1:].split()
            if len(words) == 2 and words[0] == "unit":
                unit = words[1]
            continue
        key, *values = line.split()
        if key.upper() not in _KEYS:
            raise FormatError(f"not a PCD file: unexpected header line {line[:60]!r}", path=path)
        entries[key.upper()] = values
        if key.upper() == "DATA":
            return _check_header(entries, unit, path), pos
    raise FormatError("PCD header has no DATA line", path=path)


def _ints(entries: dict[str, list[str]], key: str, path: Path) -> list[int]:
    try:
        return [int(v) for v in entries[key]]
    except ValueError:
        raise FormatError(f"PCD {key} must be integers, got {entries[key]}", path=path) from None


def _check_header(entries: dict[str, list[str]], unit: str | None, path: Path) -> _Header:
    names = entries.get("FIELDS") or entries.get("COLUMNS")
    if not names:
        raise FormatError("PCD header has no FIELDS line", path=path)
    for key in ("SIZE", "TYPE"):
        if key not in entries:
            raise FormatError(f"PCD header has no {key} line", path=path)
    entries.setdefault("COUNT", ["1"] * len(names))
    sizes, counts = _ints(entries, "SIZE", path), _ints(entries, "COUNT", path)
    types = [t.upper() for t in entries["TYPE"]]
    if not len(sizes) == len(types) == len(counts) == len(names):
        raise FormatError(
            f"PCD FIELDS/SIZE/TYPE/COUNT lengths differ: {len(names)}, {len(sizes)}, "
            f"{len(types)}, {len(counts)}",
            path=path,
        )
    fields = []
    for name, kind, size, count in zip(names, types, sizes, counts, strict=True):
        if (kind, size) not in _TYPES or count < 1:
            raise FormatError(
                f"PCD field '{name}': unsupported TYPE {kind} SIZE {size} COUNT {count}", path=path
            )
        fields.append(_Field(name, kind, size, count))
    height = _ints(entries, "HEIGHT", path)[0] if entries.get("HEIGHT") else 1
    width = _ints(entries, "WIDTH", path)[0] if entries.get("WIDTH") else None
    points = _ints(entries, "POINTS", path)[0] if entries.get("POINTS") else None
    if width is None and points is None:
        raise FormatError("PCD header has neither WIDTH nor POINTS", path=path)
    if width is None:
        width = points // height if height else 0  # type: ignore[operator]
    if points is None:
        points = width * height
    if min(width, height, points) < 0 or width * height != points:
        raise FormatError(
            f"PCD WIDTH {width} x HEIGHT {height} does not match POINTS {points}", path=path
        )
    viewpoint = _DEFAULT_VIEWPOINT
    if entries.get("VIEWPOINT"):
        try:
            viewpoint = tuple(float(v) for v in entries["VIEWPOINT"])
        except ValueError:
            viewpoint = ()
        if len(viewpoint) != 7:
            raise FormatError("PCD VIEWPOINT must be 7 numbers (tx ty tz qw qx qy qz)", path=path)
    data = (entries["DATA"] or [""])[0].lower()
    if data not in _DATA:
        raise FormatError(f"PCD DATA must be one of {', '.join(_DATA)}, got {data!r}", path=path)
    version = (entries.get("VERSION") or ["?"])[0]
    return _Header(version, fields, width, height, points, viewpoint, data, unit)


def _read_ascii(
    body: bytes, header: _Header, path: Path, notes: list[str]
) -> dict[str, np.ndarray]:
    """The data rows as columns: POINTS rows, or one fewer when the file ends without a line
    break inside its last row, which is then dropped with a note (an unorganised cloud only);
    rows after POINTS are ignored with a note."""
    n = header.points
    n_lines = body.count(b"\n") + 1
    if n_lines < n:
        raise FormatError(f"truncated: POINTS {n} but only {n_lines} lines of data", path=path)
    try:
        text = body.decode("ascii")
    except UnicodeDecodeError:
        raise FormatError("ascii PCD data holds non-ASCII bytes", path=path) from None
    all_rows = [ln for ln in text.splitlines() if ln and not ln.isspace()]
    rows = all_rows[:n]
    if len(rows) < n:
        raise FormatError(f"truncated: POINTS {n} but only {len(rows)} rows of data", path=path)
    if len(all_rows) > n:
        extra = len(all_rows) - n
        notes.append(f"ignored {extra} data line{'s' if extra > 1 else ''} after POINTS {n}")
    width = sum(f.count for f in header.fields)
    tokens = [r.split() for r in rows]
    tail = unterminated_tail(text) if len(all_rows) == n else None
    if tail is not None and n:
        fits = len(tokens[-1]) == width and all(_is_number(t) for t in tokens[-1])
        if fits:
            notes.append(cut_note(tail, f" (point {n - 1})"))
        elif header.height == 1:
            notes.append(
                dropped_cut_note(
                    tail, f"{len(tokens[-1])} of the {width} values the FIELDS/COUNT declare"
                )
            )
            n -= 1
            rows, tokens = rows[:n], tokens[:n]
    bad = next((i for i, t in enumerate(tokens) if len(t) != width), None)
    if bad is not None:
        raise FormatError(
            f"data row {bad + 1} has {len(tokens[bad])} values, the fields need {width}", path=path
        )
    try:
        table = np.array(list(chain.from_iterable(tokens)), dtype=np.float64).reshape(n, width)
    except ValueError as exc:
        raise FormatError(f"malformed number in the data: {exc}", path=path) from None
    columns: dict[str, np.ndarray] = {}
    col = 0
    for f in header.fields:
        values = table[:, col : col + f.count]
        if f.name in ("rgb", "rgba") and f.type == "F" and f.count == 1:
            values = _ascii_packed_color([t[col] for t in tokens])
        else:
            values = _cast(values, f, path)
        columns.setdefault(f.name, values)
        col += f.count
    return columns


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _ascii_packed_color(tokens: list[str]) -> np.ndarray:
    """An ascii float rgb column: PCL >= 1.8 prints it as the uint32 (digits only), older
    writers as the float whose bits hold the colour."""
    out = np.empty((len(tokens), 1), dtype="<f4")
    bits = out.view("<u4")
    for i, token in enumerate(tokens):
        if token.isdigit():
            bits[i, 0] = int(token) & 0xFFFFFFFF
        else:
            out[i, 0] = np.float32(float(token))
    return out


def _cast(values: np.ndarray, f: _Field, path: Path) -> np.ndarray:
    dtype = f.dtype.newbyteorder("=")
    if dtype.kind == "f":
        return values.astype(dtype)
    info = np.iinfo(dtype)
    ok = np.isfinite(values) & (values == np.round(values))
    ok &= (values >= info.min) & (values <= info.max)
    if not ok.all():
        raise FormatError(
            f"field '{f.name}': {float(values[~ok][0])!r} is not a valid {dtype.name}", path=path
        )
    return values.astype(dtype)


def _read_binary(body: memoryview, header: _Header, path: Path) -> dict[str, np.ndarray]:
    n, size = header.points, header.point_size
    if n * size > len(body):
        raise FormatError(
            f"truncated: {n} points of {size} bytes need {n * size} bytes, the file holds "
            f"{len(body)}",
            path=path,
        )
    dtype = np.dtype([(f"{i}", f.dtype, (f.count,)) for i, f in enumerate(header.fields)])
    records = np.frombuffer(body, dtype=dtype, count=n)
    columns: dict[str, np.ndarray] = {}
    for i, f in enumerate(header.fields):
        columns.setdefault(f.name, records[f"{i}"].astype(f.dtype.newbyteorder("=")))
    return columns


def _read_compressed(body: memoryview, header: _Header, path: Path) -> dict[str, np.ndarray]:
    if len(body) < 8:
        raise FormatError("truncated: binary_compressed data has no size header", path=path)
    compressed, raw_size = struct.unpack_from("<II", body, 0)
    n, size = header.points, header.point_size
    if raw_size != n * size:
        raise FormatError(
            f"corrupt: {n} points of {size} bytes are {n * size} bytes, the compressed block "
            f"says {raw_size}",
            path=path,
        )
    if 8 + compressed > len(body):
        raise FormatError(
            f"truncated: the compressed block needs {compressed} bytes, the file holds "
            f"{len(body) - 8}",
            path=path,
        )
    if raw_size > _LZF_MAX_RATIO * compressed + 64:
        raise FormatError(
            f"corrupt: {compressed} compressed bytes cannot expand to {raw_size}", path=path
        )
    raw = b""
    if raw_size:
        try:
            out = lzf.decompress(bytes(body[8 : 8 + compressed]), raw_size)
        except ValueError as exc:
            raise FormatError(f"corrupt compressed data: {exc}", path=path) from None
        if out is None or len(out) != raw_size:
            raise FormatError("corrupt compressed data (wrong decompressed size)", path=path)
        raw = out
    columns: dict[str, np.ndarray] = {}
    offset = 0
    for f in header.fields:
        values = np.frombuffer(raw, dtype=f.dtype, count=n * f.count, offset=offset)
        offset += n * f.size * f.count
        columns.setdefault(f.name, values.reshape(n, f.count).astype(f.dtype.newbyteorder("=")))
    return columns


def _build(
    columns: dict[str, np.ndarray], header: _Header, path: Path, notes: list[str]
) -> PointCloud:
    names = [f.name for f in header.fields]
    missing = [k for k in "xyz" if k not in columns]
    if missing:
        raise FormatError(
            f"holds no x/y/z fields (it has: {' '.join(names)}), so it is not a point cloud "
            "(an image-only PCD?)",
            path=path,
        )
    if any(columns[k].shape[1] != 1 for k in "xyz"):
        raise FormatError("PCD x/y/z fields must have COUNT 1", path=path)
    points = np.concatenate([columns[k].astype(np.float64) for k in "xyz"], axis=1)
    finite = np.isfinite(points).all(axis=1)
    normals = colors = None
    if all(k in columns and columns[k].shape[1] == 1 for k in _NORMALS):
        normals = np.concatenate([columns[k].astype(np.float64) for k in _NORMALS], axis=1)
        normals = normals[finite]
        bad = ~np.isfinite(normals).all(axis=1)
        if bad.any():
            normals[bad] = 0.0
            notes.append(f"{int(bad.sum())} non-finite normals set to zero")
    color_field = next((k for k in ("rgb", "rgba") if k in columns), None)
    if color_field and columns[color_field].shape[1] == 1 and columns[color_field].itemsize == 4:
        colors = _unpack_rgb(columns[color_field][finite, 0])
    used = {"x", "y", "z", "_"}
    if normals is not None:
        used.update(_NORMALS)
    if colors is not None and color_field:
        used.add(color_field)
    attributes: dict[str, np.ndarray] = {}
    for name, values in columns.items():
        if name in used:
            continue
        values = values[finite]
        if name == "covariance" and values.shape[1] == 9:
            attributes[name] = values.reshape(-1, 3, 3)
        else:
            attributes[name] = values[:, 0] if values.shape[1] == 1 else values
    meta: dict[str, Any] = {
        "viewpoint": header.viewpoint,
        "pcd_version": header.version,
        "pcd_data": header.data,
    }
    if header.height > 1:
        attributes["pixel_index"] = np.flatnonzero(finite).astype(np.int64)
        meta["grid_shape"] = (header.height, header.width)
    elif not finite.all():
        meta["dropped_nonfinite"] = int((~finite).sum())
        notes.append(f"dropped {meta['dropped_nonfinite']} points with non-finite x/y/z")
    if notes:
        meta["warnings"] = notes
    try:
        return PointCloud(points[finite], colors, normals, attributes, header.unit, meta)
    except ValidationError as exc:
        raise FormatError(str(exc), path=path) from None


def _unpack_rgb(packed: np.ndarray) -> np.ndarray:
    bits = np.ascontiguousarray(packed).view(np.uint32)
    return np.stack([(bits >> 16) & 255, (bits >> 8) & 255, bits & 255], axis=1).astype(np.uint8)


# ----------------------------------------------------------------------------- writing


def write_pcd(
    cloud: PointCloud,
    path: str | os.PathLike[str],
    *,
    data: str = "binary",
    float_size: int = 4,
) -> None:
    """Write a point cloud as PCD v0.7, atomically.

    A cloud with ``meta["grid_shape"]`` (height, width) and ``attributes["pixel_index"]``
    is written organised: WIDTH x HEIGHT points, NaN coordinates where no point is.

    Args:
        cloud: the PointCloud; points (n, 3) float64, optional colours, normals, attributes
            (numeric, (n,) or (n, k...), stored as COUNT k).
        path: target .pcd file.
        data: ``"binary"`` (default), ``"ascii"`` or ``"binary_compressed"`` (LZF).
        float_size: bytes per coordinate / normal component: 4 (default, what PCL point types
            and Open3D read) or 8 (exact float64).

    Raises:
        ValidationError: not a PointCloud, bad ``data`` / ``float_size``, an attribute name
            that is not one ASCII word or clashes with a standard field, an attribute dtype
            PCD cannot hold, or a ``pixel_index`` that does not fit ``grid_shape``.
    """
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    if data not in _DATA:
        raise ValidationError(f"`data` must be one of {', '.join(_DATA)}, got {data!r}")
    if float_size not in (4, 8):
        raise ValidationError(f"`float_size` must be 4 or 8, got {float_size!r}")
    ftype = f"<f{float_size}"
    cols: list[tuple[_Field, np.ndarray]] = [
        (_Field(k, "F", float_size, 1), cloud.points[:, i : i + 1].astype(ftype))
        for i, k in enumerate("xyz")
    ]
    if cloud.normals is not None:
        cols += [
            (_Field(k, "F", float_size, 1), cloud.normals[:, i : i + 1].astype(ftype))
            for i, k in enumerate(_NORMALS)
        ]
    if cloud.colors is not None:
        c = cloud.colors.astype(np.uint32)
        packed = ((c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]).astype("<u4").view("<f4")
        cols.append((_Field("rgb", "F", 4, 1), packed[:, None]))
    organised = "grid_shape" in cloud.meta and "pixel_index" in cloud.attributes
    taken = {f.name for f, _ in cols}
    for name, value in cloud.attributes.items():
        if organised and name == "pixel_index":
            continue
        cols.append(_attribute_field(name, np.asarray(value), taken))
    width, height = len(cloud), 1
    if organised:
        height, width = _grid_shape(cloud.meta["grid_shape"])
        cols = _scatter(cols, np.asarray(cloud.attributes["pixel_index"]), height * width)
    viewpoint = _viewpoint(cloud.meta.get("viewpoint"))
    lines = ["# .PCD v0.7 - Point Cloud Data file format"]
    if cloud.unit:
        lines.append(f"# unit {cloud.unit}")
    lines += [
        "VERSION 0.7",
        "FIELDS " + " ".join(f.name for f, _ in cols),
        "SIZE " + " ".join(str(f.size) for f, _ in cols),
        "TYPE " + " ".join(f.type for f, _ in cols),
        "COUNT " + " ".join(str(f.count) for f, _ in cols),
        f"WIDTH {width}",
        f"HEIGHT {height}",
        "VIEWPOINT " + " ".join(f"{v:.17g}" for v in viewpoint),
        f"POINTS {width * height}",
        f"DATA {data}",
    ]
    with atomic_write(path, "wb") as fh:
        fh.write(("\n".join(lines) + "\n").encode("ascii"))
        if data == "ascii":
            _write_ascii(fh, cols, width * height)
        elif data == "binary":
            records = np.empty(
                width * height,
                dtype=[(str(i), a.dtype, (f.count,)) for i, (f, a) in enumerate(cols)],
            )
            for i, (_, a) in enumerate(cols):
                records[str(i)] = a
            fh.write(records.tobytes())
        else:
            fh.write(_compress(b"".join(np.ascontiguousarray(a).tobytes() for _, a in cols)))


def _attribute_field(name: str, value: np.ndarray, taken: set[str]) -> tuple[_Field, np.ndarray]:
    if not name or not name.isascii() or any(ch.isspace() for ch in name):
        raise ValidationError(f"attribute name {name!r} cannot be a PCD field (one ASCII word)")
    if name in taken:
        raise ValidationError(f"attribute `{name}` clashes with the PCD field '{name}'")
    taken.add(name)
    flat = value.reshape(value.shape[0], -1)
    kind = flat.dtype.kind
    if kind == "b":
        flat = flat.astype(np.uint8)
    elif kind == "f" and flat.dtype.itemsize < 4:
        flat = flat.astype(np.float32)
    elif kind not in "fiu" or flat.dtype.itemsize > 8:
        raise ValidationError(f"attribute `{name}` has dtype {value.dtype}, which PCD cannot hold")
    flat = flat.astype(flat.dtype.newbyteorder("<"))
    pcd_type = {"f": "F", "i": "I", "u": "U", "b": "U"}[flat.dtype.kind]
    return _Field(name, pcd_type, flat.dtype.itemsize, flat.shape[1]), flat


def _grid_shape(value: Any) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in value)
    except (TypeError, ValueError):
        raise ValidationError(f"meta `grid_shape` must be (height, width), got {value!r}") from None
    if h < 1 or w < 1:
        raise ValidationError(f"meta `grid_shape` must be positive, got {value!r}")
    return h, w


def _scatter(
    cols: list[tuple[_Field, np.ndarray]], pixel: np.ndarray, size: int
) -> list[tuple[_Field, np.ndarray]]:
    """Place each point's values at its pixel of the organised grid (NaN / 0 elsewhere)."""
    if not np.issubdtype(pixel.dtype, np.integer):
        raise ValidationError("attribute `pixel_index` must hold integers")
    if pixel.size and (pixel.min() < 0 or pixel.max() >= size):
        raise ValidationError(f"attribute `pixel_index` must lie in 0..{size - 1}")
    if np.unique(pixel).size != pixel.size:
        raise ValidationError("attribute `pixel_index` holds the same pixel twice")
    out = []
    for f, values in cols:
        fill = np.nan if f.type == "F" and f.name not in ("rgb", "rgba") else 0
        grid = np.full((size, f.count), fill, dtype=values.dtype)
        grid[pixel] = values
        out.append((f, grid))
    return out


def _viewpoint(value: Any) -> tuple[float, ...]:
    try:
        vp = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        return _DEFAULT_VIEWPOINT
    return vp if len(vp) == 7 and all(np.isfinite(vp)) else _DEFAULT_VIEWPOINT


def _write_ascii(fh: Any, cols: list[tuple[_Field, np.ndarray]], n: int) -> None:
    if n == 0:
        return
    blocks, fmts = [], []
    for f, values in cols:
        blocks.append(values.astype(np.float64))
        fmt = "%d" if f.type != "F" else "%.17g" if f.size == 8 else "%.9g"
        fmts += [fmt] * f.count
    np.savetxt(fh, np.concatenate(blocks, axis=1), fmt=fmts, delimiter=" ")


def _compress(raw: bytes) -> bytes:
    if not raw:
        return struct.pack("<II", 0, 0)
    packed = lzf.compress(raw) or lzf.compress(raw, len(raw) + len(raw) // 16 + 64)
    return struct.pack("<II", len(packed), len(raw)) + packed
