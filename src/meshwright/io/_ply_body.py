"""PLY element decoding: the body bytes of each element to columns of numpy arrays.

:func:`meshwright.io.ply.read_ply` parses the header (plyfile) and maps the decoded columns to a
PointCloud or Mesh; :mod:`meshwright.io.range_grid` reuses these row readers for the range-grid
element. Hand-written (see :mod:`meshwright.io.ply`): the size checks before anything is
allocated, and vectorised readers, one numpy parse (ASCII) or ``frombuffer`` (binary) per
element where plyfile loops row by row.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from itertools import chain
from pathlib import Path
from typing import Any

import numpy as np
import plyfile

from meshwright.core.errors import FormatError
from meshwright.io._textlines import cut_note, dropped_cut_note, unterminated_tail

# The elements that hold faces (``tristrips`` as in igea.ply): with ``vertex``, the ones read.
_FACE_ELEMENTS = ("face", "tristrips")


@dataclass(frozen=True)
class _List:
    """A list property: per-row lengths (r,) int64 and all rows' values back to back."""

    lengths: np.ndarray
    values: np.ndarray


_Columns = dict[str, "np.ndarray | _List"]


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
