"""XYZ / CSV / TXT / PTS point lists: one point a line, tolerant of real-world files.

Reading:

- the delimiter (space/tab, comma, semicolon) and a decimal comma (``1,5;2,5;3,0``) are
  detected from a sample of lines: the dialect under which most lines parse wins;
- an optional header line names the columns (``x,y,z,r,g,b,nx,ny,nz,intensity`` and common
  aliases; CloudCompare's ``//X,Y,Z`` comment header too); unknown columns become attributes;
- without a header the layout is guessed from the field count and the values: ``x y z``,
  ``x y z intensity``, PTS's ``x y z intensity r g b``, and triples after ``x y z`` that look
  like colours (0-255 or 0-1) or unit normals; the guess is in ``meta["columns"]``;
- a PTS point-count first line is recognised; ``#`` and ``//`` lines are comments;
- a line with the wrong number of fields, a non-number or a non-finite coordinate is skipped
  and counted: ``meta["skipped_lines"]``, ``meta["skipped_line_numbers"]`` (first 10,
  1-based) and a sentence in ``meta["warnings"]`` for the CLI to print.

Hand-written (numpy does the numeric parse in one call): no library reads these loosely
specified files tolerantly *and* reports what it skipped.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from meshwright.core.atomic import atomic_write
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.io._textlines import (
    Line,
    SkipReport,
    cut_note,
    format_float,
    modal_count,
    parse_int,
    parse_rows,
    parse_uniform,
    read_text,
    split_lines,
    tokenize,
    unterminated_tail,
)

#: Column-name aliases (lower case) -> canonical field.
ALIASES: dict[str, str] = {
    **dict.fromkeys(("x", "px", "posx", "pos_x", "position_x", "point_x", "easting"), "x"),
    **dict.fromkeys(("y", "py", "posy", "pos_y", "position_y", "point_y", "northing"), "y"),
    **dict.fromkeys(("z", "pz", "posz", "pos_z", "position_z", "point_z", "elevation"), "z"),
    **dict.fromkeys(("r", "red", "colour_r", "color_r"), "r"),
    **dict.fromkeys(("g", "green", "colour_g", "color_g"), "g"),
    **dict.fromkeys(("b", "blue", "colour_b", "color_b"), "b"),
    **dict.fromkeys(("nx", "normal_x", "normalx", "n_x"), "nx"),
    **dict.fromkeys(("ny", "normal_y", "normaly", "n_y"), "ny"),
    **dict.fromkeys(("nz", "normal_z", "normalz", "n_z"), "nz"),
    **dict.fromkeys(("i", "intensity", "inten", "scalar_intensity"), "intensity"),
}
SKIP_NAMES = frozenset({"", "_", "skip"})
DELIMITERS = {" ": None, "\t": None, ",": ",", ";": ";"}
_SAMPLE = 200
_CHUNK = 20_000


def _canonical(name: str) -> str:
    s = name.strip().strip("\"'").strip().lstrip("/#").strip().lower()
    if s in ALIASES:
        return ALIASES[s]
    s = re.sub(r"\W+", "_", s).strip("_")
    return s or "column"


def _looks_like_header(tokens: Sequence[str]) -> bool:
    """A header line: no field is a number and some field holds a letter."""
    if not tokens:
        return False
    for t in tokens:
        try:
            float(t)
            return False
        except ValueError:
            pass
    return any(c.isalpha() for t in tokens for c in t)


def _choose_dialect(lines: Sequence[Line], delimiter: str | None) -> tuple[str | None, bool]:
    """Pick (delimiter, decimal_comma) under which most sample lines parse with >= 3 fields."""
    sample = lines[:_SAMPLE]
    if delimiter is not None:
        if delimiter not in DELIMITERS:
            raise ValidationError(
                f"`delimiter` must be one of {sorted(DELIMITERS)!r} or None, got {delimiter!r}"
            )
        candidates = [(DELIMITERS[delimiter], False), (DELIMITERS[delimiter], True)]
        if DELIMITERS[delimiter] == ",":
            candidates = candidates[:1]
    else:
        candidates = [(None, False), (",", False), (";", False), (";", True), (None, True)]
    best, best_score = candidates[0], -1
    for delim, dec in candidates:
        rows = [tokenize(ln.text, delim, dec) for ln in sample]
        m = modal_count([len(r) for r in rows])
        if m < 3:
            continue
        _, ok = parse_rows(rows, m)
        score = int(ok.sum())
        if score > best_score:
            best, best_score = (delim, dec), score
    return best


def _is_colour(block: np.ndarray) -> bool:
    return bool(
        block.size
        and np.all(block >= 0)
        and (np.all(block <= 1.0) or (np.all(block <= 255) and np.all(block == np.round(block))))
        and not np.all(block == 0)
    )


def _is_normal(block: np.ndarray) -> bool:
    if not block.size:
        return False
    norms = np.linalg.norm(block, axis=1)
    return bool(np.mean(np.abs(norms - 1.0) < 1e-2) > 0.99)


def _guess_columns(values: np.ndarray) -> list[str]:
    """Names for a header-less table of m >= 3 columns (see module docstring)."""
    m = values.shape[1]
    names = ["x", "y", "z"]
    has_rgb = has_normals = False
    pos = 3
    if m == 7 and _is_colour(values[:, 4:7]):
        return [*names, "intensity", "r", "g", "b"]
    while pos < m:
        block = values[:, pos : pos + 3]
        if pos + 3 <= m and not has_rgb and _is_colour(block) and not _is_normal(block):
            names += ["r", "g", "b"]
            has_rgb, pos = True, pos + 3
        elif pos + 3 <= m and not has_normals and _is_normal(block):
            names += ["nx", "ny", "nz"]
            has_normals, pos = True, pos + 3
        elif pos == 3 and m in (4, 5):
            names.append("intensity")
            pos += 1
        else:
            names.append(f"col{pos}")
            pos += 1
    return names


def _colours(block: np.ndarray, path: Any) -> tuple[np.ndarray, str]:
    """(n, 3) colour values in 0-1, 0-255 or 0-65535 -> uint8 and the scale found."""
    if block.size == 0:
        return block.astype(np.uint8), "0-255"
    lo, hi = float(block.min()), float(block.max())
    if lo < 0 or hi > 65535:
        raise FormatError(
            f"colour columns hold values in [{lo:g}, {hi:g}]; expected 0-1, 0-255 or 0-65535",
            path=path,
        )
    integral = bool(np.all(block == np.round(block)))
    if hi <= 1.0 and not integral:
        return np.round(block * 255.0).astype(np.uint8), "0-1"
    if hi <= 255:
        return np.round(block).astype(np.uint8), "0-255"
    return np.round(block / 257.0).astype(np.uint8), "0-65535"


def _unique(names: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for name in names:
        if name == "skip":
            out.append(name)
            continue
        k = seen.get(name, 0)
        seen[name] = k + 1
        out.append(name if k == 0 else f"{name}_{k}")
    return out


def _sample(lines: Sequence[Line]) -> list[Line]:
    """The first lines plus lines spread over the whole file (for dialect and field count)."""
    if len(lines) <= 4 * _SAMPLE:
        return list(lines)
    spread = np.linspace(_SAMPLE, len(lines) - 1, 3 * _SAMPLE).astype(int)
    return [*lines[:_SAMPLE], *(lines[i] for i in spread.tolist())]


def _parse_body(
    lines: Sequence[Line], delim: str | None, dec: bool, m: int, report: SkipReport
) -> tuple[np.ndarray, np.ndarray]:
    """Parse the point lines in chunks: numpy's C parser first, line by line where it fails."""
    values = np.full((len(lines), m), np.nan)
    ok = np.zeros(len(lines), dtype=bool)
    for a in range(0, len(lines), _CHUNK):
        chunk = lines[a : a + _CHUNK]
        texts = [ln.text.replace(",", ".") if dec else ln.text for ln in chunk]
        fast = parse_uniform(texts, delim, m)
        if fast is not None:
            values[a : a + len(chunk)] = fast
            ok[a : a + len(chunk)] = True
            continue
        rows = [tokenize(t, delim) for t in texts]
        v, good = parse_rows(rows, m)
        values[a : a + len(chunk)] = v
        ok[a : a + len(chunk)] = good
        for ln, r, g in zip(chunk, rows, good, strict=True):
            if not g:
                reason = (
                    f"expected {m} fields, got {len(r)}"
                    if len(r) != m
                    else "not all fields are numbers"
                )
                report.add(ln.number, reason)
    return values, ok


def read_xyz(
    path: str | os.PathLike[str],
    *,
    columns: Sequence[str] | None = None,
    delimiter: str | None = None,
    unit: str | None = None,
) -> PointCloud:
    """Read an XYZ / CSV / TXT / PTS point list (see the module docstring for the rules).

    Args:
        path: the file.
        columns: names of the columns in order (``["x", "y", "z", "intensity"]``); aliases
            as in :data:`ALIASES`; ``"skip"`` ignores a column. Overrides any header line.
            Columns beyond those named are ignored.
        delimiter: ``" "``, ``"\\t"``, ``","`` or ``";"``; None detects it.
        unit: length unit of the coordinates (the format has none), e.g. ``"m"``.

    Returns:
        PointCloud: points (n, 3) float64 in ``unit``; colors (n, 3) uint8 if the file has
        r, g, b columns; normals (n, 3) float64 if nx, ny, nz; other columns as (n,)
        float64 attributes (``intensity`` ...). ``meta`` holds ``columns``, ``delimiter``,
        ``skipped_lines``, ``skipped_line_numbers`` and ``warnings`` (list of str).

    Raises:
        FormatError: unreadable or binary file, no valid point line, bad colour values.
        ValidationError: bad ``columns`` or ``delimiter``.
    """
    text = read_text(path, what="point list")
    lines, total = split_lines(text, comments=("#", "//"))
    report = SkipReport(total_lines=total)
    comment_header = _comment_header(text)
    sample = _sample(lines)
    delim, dec = _choose_dialect(sample, delimiter)
    rows = [tokenize(ln.text, delim, dec) for ln in sample]
    m = modal_count([len(r) for r in rows])
    if not lines or m < 3:
        raise FormatError(
            "no point line found: expected at least 3 numbers (x y z) a line", path=path
        )

    header: list[str] | None = None
    start = 0
    if rows and _looks_like_header(rows[0]):
        header = [_canonical(t) for t in rows[0]]
        start = 1
    declared = None
    if start == 0 and rows and len(rows[0]) == 1 and parse_int(rows[0][0]) is not None:
        declared, start = parse_int(rows[0][0]), 1

    body_lines = lines[start:]
    values, ok = _parse_body(body_lines, delim, dec, m, report)
    _check_last_line(text, body_lines, report)

    names: list[str] | None = None
    if header is not None:
        if len(header) == m:
            names = header
        else:
            report.note(
                f"ignored the header on line {lines[0].number}: it names {len(header)} "
                f"columns but the rows have {m} fields"
            )
    elif comment_header is not None and len(comment_header) == m:
        names = comment_header
    if columns is not None:
        names = _named_columns(columns, m)
    elif names is None:
        names = _guess_columns(values[ok][:2000])
    names = _unique(names)
    index = {n: i for i, n in enumerate(names) if n != "skip"}
    if not {"x", "y", "z"} <= set(index):
        if columns is not None:
            raise ValidationError(f"`columns` must name x, y and z, got {list(columns)}")
        report.note(
            f"the header names no x, y, z columns ({', '.join(names)}); "
            "the first three columns were taken as x, y, z"
        )
        names = _unique(["x", "y", "z", *names[3:]])
        index = {n: i for i, n in enumerate(names) if n != "skip"}

    geometry = [index[c] for c in ("x", "y", "z")]
    rgb = [index[c] for c in ("r", "g", "b")] if {"r", "g", "b"} <= set(index) else []
    nrm = [index[c] for c in ("nx", "ny", "nz")] if {"nx", "ny", "nz"} <= set(index) else []
    finite = np.isfinite(values[:, geometry + rgb + nrm]).all(axis=1)
    for i in np.flatnonzero(ok & ~finite):
        report.add(body_lines[i].number, "non-finite coordinate, colour or normal")
    keep = ok & finite
    if declared is not None and declared != int(keep.sum()):
        report.note(f"line {lines[0].number} declares {declared} points; read {int(keep.sum())}")
    if not keep.any():
        first = report.skipped[0] if report.skipped else (lines[0].number, "no data")
        raise FormatError(
            f"no valid point line among {total} lines (line {first[0]}: {first[1]})", path=path
        )
    data = values[keep]
    meta: dict[str, Any] = {
        "columns": names,
        "delimiter": {None: " ", ",": ",", ";": ";"}[delim],
        **({"decimal_comma": True} if dec else {}),
    }
    colors = None
    if rgb:
        colors, scale = _colours(data[:, rgb], path)
        meta["color_scale"] = scale
    used = {*geometry, *rgb, *nrm}
    attributes = {n: data[:, i].copy() for n, i in index.items() if i not in used}
    meta.update(report.as_meta())
    return PointCloud(
        data[:, geometry],
        colors,
        data[:, nrm] if nrm else None,
        attributes,
        unit,
        meta,
    )


def _check_last_line(text: str, body_lines: Sequence[Line], report: SkipReport) -> None:
    """A file that ends without a line break may be cut inside its last line: a last line
    that was skipped says so in its reason; one that parsed gets a note (it may be short)."""
    tail = unterminated_tail(text)
    if tail is None or not body_lines or body_lines[-1].text != tail:
        return
    number = body_lines[-1].number
    for i, (skipped, reason) in enumerate(report.skipped):
        if skipped == number:
            report.skipped[i] = (number, f"the file ends inside it (no line break; {reason})")
            return
    report.note(cut_note(tail, f" (line {number})"))


def _comment_header(text: str) -> list[str] | None:
    """CloudCompare-style ``//X,Y,Z,...`` (or ``# x y z``) first line naming x, y, z."""
    first = text[:4096].lstrip("\ufeff").split("\n", 1)[0].strip()
    if not first.startswith(("//", "#")):
        return None
    body = first.lstrip("/#").strip()
    for delim in (",", ";", "\t", None):
        tokens = tokenize(body, delim)
        names = [_canonical(t) for t in tokens]
        if {"x", "y", "z"} <= set(names) and _looks_like_header(tokens):
            return names
    return None


def _named_columns(columns: Sequence[str], m: int) -> list[str]:
    if isinstance(columns, str) or not all(isinstance(c, str) for c in columns):
        raise ValidationError("`columns` must be a sequence of column names (str)")
    if len(columns) > m:
        raise ValidationError(f"`columns` names {len(columns)} fields but the rows have {m}")
    names = ["skip" if c.strip().lower() in SKIP_NAMES else _canonical(c) for c in columns]
    return names + ["skip"] * (m - len(names))


def write_xyz(
    cloud: PointCloud,
    path: str | os.PathLike[str],
    *,
    delimiter: str | None = None,
    header: bool | None = None,
) -> None:
    """Write ``cloud`` as a point list, one point a line, atomically.

    Columns: ``x y z``, then ``r g b`` (0-255 integers) if the cloud has colours,
    ``nx ny nz`` if it has normals, then each attribute (an (n, k) attribute becomes k columns
    ``name_0 .. name_{k-1}``). Floats are written with the shortest text that reads back
    exactly, so :func:`read_xyz` returns the same numbers.

    Args:
        cloud: the points; ``points`` (n, 3) float64.
        path: target file.
        delimiter: ``" "``, ``"\\t"``, ``","`` or ``";"``; None (default) uses ``","`` for a
            ``.csv`` file and ``" "`` otherwise.
        header: write a first line naming the columns; None (default) writes one when there
            are columns beyond x y z or the delimiter is ``","`` (CSV).

    Raises:
        ValidationError: not a PointCloud, unknown delimiter, an attribute name containing
            the delimiter or whitespace.
    """
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    if delimiter is None:
        delimiter = "," if str(path).lower().endswith(".csv") else " "
    if delimiter not in DELIMITERS:
        raise ValidationError(
            f"`delimiter` must be one of {sorted(DELIMITERS)!r}, got {delimiter!r}"
        )
    names = ["x", "y", "z"]
    blocks: list[tuple[np.ndarray, bool]] = [(cloud.points, False)]
    if cloud.colors is not None:
        names += ["r", "g", "b"]
        blocks.append((cloud.colors, True))
    if cloud.normals is not None:
        names += ["nx", "ny", "nz"]
        blocks.append((cloud.normals, False))
    for name, arr in cloud.attributes.items():
        if re.search(r"[\s,;]", name):
            raise ValidationError(
                f"attribute name {name!r} cannot be a column name (space, , or ;)"
            )
        a = np.asarray(arr).reshape(len(cloud), -1)
        names += [name] if a.shape[1] == 1 else [f"{name}_{k}" for k in range(a.shape[1])]
        blocks.append((a, bool(np.issubdtype(a.dtype, np.integer) or a.dtype == bool)))
    if header is None:
        header = len(names) > 3 or delimiter == ","
    cells: list[list[str]] = []
    for arr, integral in blocks:
        a = np.asarray(arr).reshape(len(cloud), -1)
        if integral:
            cols = [list(map(str, a[:, k].astype(np.int64).tolist())) for k in range(a.shape[1])]
        else:
            cols = [list(map(format_float, a[:, k].tolist())) for k in range(a.shape[1])]
        cells.extend(cols)
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        if header:
            fh.write(delimiter.join(names) + "\n")
        for row in zip(*cells, strict=True):
            fh.write(delimiter.join(row))
            fh.write("\n")
