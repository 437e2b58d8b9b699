"""Cyberware / Stanford range-grid PLY files: the scanner's organised grid of samples.

The original Stanford scans (``bun000.ply`` ...) hold a ``vertex`` element and an
``element range_grid`` of ``num_cols * num_rows`` cells (``obj_info num_cols`` /
``obj_info num_rows``); each cell lists 0 or 1 vertex index (``property list uchar int
vertex_indices``). The file stores the grid bottom row first: in the data, a step along a file
row moves +x and a step to the next file row moves +y (up). :func:`read_range_grid` returns the
grid image-like, row 0 at the top (largest y) and column 0 at the left, so that
``grid[r, c]`` looks like the scanner's view (not mirrored) and the organised mesh of
:mod:`meshwright.surface.grid_mesh` has its normals towards the scanner.

The header is parsed by :mod:`meshwright.io.ply` (plyfile underneath) and the element bodies by
its vectorised row readers; only the grid assembly and its checks are written here.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import plyfile

from meshwright.core.errors import FormatError
from meshwright.io._files import read_bytes
from meshwright.io.ply import (
    _check_sizes,
    _Columns,
    _fixed_rows,
    _List,
    _parse_ascii_element,
    _parse_header,
    _variable_rows,
)

__all__ = ["range_grid_shape", "read_range_grid"]

_Elements = list[tuple[plyfile.PlyElement, int]]


def range_grid_shape(obj_info: list[str], path: Path | None = None) -> tuple[int, int]:
    """``(num_rows, num_cols)`` from a PLY header's ``obj_info`` lines.

    Raises:
        FormatError: ``num_cols`` or ``num_rows`` missing or not a positive integer.
    """
    values: dict[str, str] = {}
    for line in obj_info:
        fields = line.split()
        if len(fields) == 2:
            values[fields[0]] = fields[1]
    shape = []
    for key in ("num_rows", "num_cols"):
        text = values.get(key)
        if text is None:
            raise FormatError(f"range grid without 'obj_info {key}' in the header", path=path)
        if not text.isdigit() or int(text) == 0:
            raise FormatError(f"'obj_info {key} {text}' is not a positive integer", path=path)
        shape.append(int(text))
    return shape[0], shape[1]


def read_range_grid(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a Cyberware range-grid PLY (ASCII or binary) as an organised grid of points.

    Args:
        path: a PLY file with ``vertex`` x/y/z and an ``element range_grid``.

    Returns:
        (rows, cols, 3) float64 points in the file's unit (metres for the Stanford scans), NaN
        where the scanner saw nothing; row 0 is the top of the scan (largest y), column 0 the
        left (smallest x). Every vertex of the file appears once.

    Raises:
        FormatError: missing or corrupt file, no ``range_grid`` element or no
            ``vertex_indices`` list in it, ``num_cols * num_rows`` not equal to the cell count,
            a cell with more than one vertex, vertex indices out of range or used twice,
            non-finite coordinates.

    Example:
        >>> grid = read_range_grid("bun000.ply")  # doctest: +SKIP
        >>> grid.shape
        (400, 512, 3)
    """
    path = Path(path)
    data = read_bytes(path)
    header, fmt, elements, body_start = _parse_header(data, path)
    body = data[body_start:]
    del data
    names = [elt.name for elt, _ in elements]
    if "range_grid" not in names:
        raise FormatError("PLY file has no 'range_grid' element (not an organised scan)", path=path)
    if "vertex" not in names:
        raise FormatError("PLY file has no 'vertex' element", path=path)
    rows, cols = range_grid_shape(list(header.obj_info), path)
    _check_sizes(fmt, elements, body, path)
    with np.errstate(all="ignore"):
        columns = (
            _ascii_columns(body, elements, path)
            if fmt == "ascii"
            else _binary_columns(body, elements, fmt, path)
        )
    counts = {elt.name: count for elt, count in elements}
    return _assemble(columns, counts, rows, cols, path)


def _ascii_columns(body: bytes, elements: _Elements, path: Path) -> dict[str, _Columns]:
    try:
        text = body.decode("ascii")
    except UnicodeDecodeError:
        raise FormatError("ASCII PLY body holds non-ASCII bytes", path=path) from None
    lines = [ln for ln in text.splitlines() if ln and not ln.isspace()]
    out: dict[str, _Columns] = {}
    pos = 0
    for elt, count in elements:
        chunk = lines[pos : pos + count]
        pos += count
        if len(chunk) < count:
            raise FormatError(
                f"truncated: element '{elt.name}' declares {count} rows, the file holds "
                f"{len(chunk)}",
                path=path,
            )
        if elt.name == "range_grid" and "range_grid" not in out:
            out[elt.name] = _ascii_grid_cells(chunk, elt, path)
        elif elt.name == "vertex" and "vertex" not in out:
            out[elt.name] = _parse_ascii_element(chunk, elt, path)
        if len(out) == 2:
            break
    return out


def _ascii_grid_cells(chunk: list[str], elt: plyfile.PlyElement, path: Path) -> _Columns:
    """The usual one-list range grid parsed in one go: all tokens at once, then a walk over
    the list lengths (4x faster than the general row parser on 204,800 cells)."""
    props = elt.properties
    if len(props) != 1 or not isinstance(props[0], plyfile.PlyListProperty):
        return _parse_ascii_element(chunk, elt, path)
    try:
        tokens = np.array(" ".join(chunk).split(), dtype=np.float64)
    except ValueError as exc:
        raise FormatError(f"malformed value in element 'range_grid': {exc}", path=path) from None
    if not np.isfinite(tokens).all() or (tokens != np.round(tokens)).any():
        raise FormatError("element 'range_grid' holds non-integer values", path=path)
    values = tokens.astype(np.int64).tolist()
    lengths = np.empty(len(chunk), dtype=np.int64)
    cursor = 0
    for row in range(len(chunk)):
        if cursor >= len(values):
            break
        lengths[row] = values[cursor]
        cursor += 1 + max(values[cursor], 0)
    else:
        row = len(chunk)
    if row != len(chunk) or cursor != len(values) or (lengths < 0).any():
        raise FormatError(
            "element 'range_grid': the list lengths do not match the values in the rows",
            path=path,
        )
    starts = np.cumsum(lengths + 1) - lengths
    index = np.repeat(starts, lengths) + (
        np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    )
    return {props[0].name: _List(lengths, tokens[index].astype(np.int64))}


def _binary_columns(body: bytes, elements: _Elements, bo: str, path: Path) -> dict[str, _Columns]:
    out: dict[str, _Columns] = {}
    offset = 0
    for elt, count in elements:
        columns, offset = _fixed_rows(body, offset, elt, count, bo)
        if columns is None:
            columns, offset = _variable_rows(body, offset, elt, count, bo, path)
        if elt.name in ("vertex", "range_grid") and elt.name not in out:
            out[elt.name] = columns
        if len(out) == 2:
            break
    return out


def _assemble(
    columns: dict[str, _Columns], counts: dict[str, int], rows: int, cols: int, path: Path
) -> np.ndarray:
    vertex = columns["vertex"]
    xyz = [vertex.get(k) for k in ("x", "y", "z")]
    if not all(isinstance(c, np.ndarray) for c in xyz):
        raise FormatError("'vertex' element needs x, y and z properties", path=path)
    points = np.stack([np.asarray(c, dtype=np.float64) for c in xyz], axis=1)
    if not np.isfinite(points).all():
        bad = int((~np.isfinite(points).all(axis=1)).sum())
        raise FormatError(f"{bad} vertices have non-finite coordinates", path=path)
    cells = counts["range_grid"]
    if cells != rows * cols:
        raise FormatError(
            f"range_grid has {cells} cells, but num_rows x num_cols = {rows} x {cols} = "
            f"{rows * cols}",
            path=path,
        )
    lists = [c for c in columns["range_grid"].values() if isinstance(c, _List)]
    if not lists:
        raise FormatError("'range_grid' element has no vertex index list", path=path)
    grid_list = lists[0]
    lengths = grid_list.lengths
    if lengths.size and lengths.max() > 1:
        cell = int(np.flatnonzero(lengths > 1)[0])
        raise FormatError(
            f"range_grid cell {cell} lists {int(lengths[cell])} vertices; a Cyberware grid "
            "cell holds 0 or 1",
            path=path,
        )
    index = grid_list.values.astype(np.int64)
    n = len(points)
    if index.size and (index.min() < 0 or index.max() >= n):
        raise FormatError(
            f"range_grid indexes vertices 0..{n - 1}, got indices in "
            f"[{int(index.min())}, {int(index.max())}]",
            path=path,
        )
    if len(np.unique(index)) != len(index):
        raise FormatError("range_grid lists a vertex in more than one cell", path=path)
    flat = np.full((cells, 3), np.nan)
    flat[lengths == 1] = points[index]
    # file rows run bottom to top: flip so that row 0 is the top of the scan
    return flat.reshape(rows, cols, 3)[::-1].copy()
