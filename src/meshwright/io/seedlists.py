"""The three text list formats of seed 000 (photogrammetric point clouds, examples 1-3).

Coloured points with a colour lookup table (``.cpts``, seed 000 example 1)::

    20253            <- number of points N
    256              <- number of colours C
    4 3 4            <- C lines "R G B" (0-255): the lookup table
    ...
    1 49.1197 131.7220 267.5411 184     <- N lines "pt# X Y Z color#"

Colour numbers are **0-based** by default (colour 0 is the first LUT line): the seed's excerpt
(colour numbers up to 199 in a 256-entry table) cannot tell 0- from 1-based, so the choice
is documented here and ``color_base=1`` reads files that count from 1.

3D edges (``.edg``, example 2: ``{edg# {pt#, X, Y, Z}}``): blocks of a header line and point
lines ``pt# X Y Z``. In meshwright's layout (``header="count"``, what :func:`write_edges`
writes) the header is the block's point count n[i]. The seed's own excerpt reads better as
the edge *number* followed by its points (``208`` then 4 points numbered 4..1, then ``88``):
read such files with ``header="id"``, where a one-number line starts a new edge.

4D trajectories (``.trj``, example 3: ``{tr# {fr#, X, Y, Z}}``): lines ``fr# X Y Z [value]``,
tracks separated by a line ``-1``. The seed prints a fifth column without naming it (values
0.000-0.003, plausibly the precision of each intersected point); it is read as the float64
attribute ``value``.

Tolerance (as in :mod:`meshwright.io.xyz`): a malformed point line is skipped and counted
(``meta["skipped_lines"]``, ``meta["skipped_line_numbers"]``, ``meta["warnings"]``). Lines
that carry structure are not skipped: a count line that promises more lines than the file
holds, a malformed colour-table line or edge header raise FormatError naming the line.

Hand-written: these formats exist only in the seed; no library reads them.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from meshwright.core.atomic import atomic_write
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.io._textlines import (
    Line,
    SkipReport,
    format_float,
    modal_count,
    parse_int,
    parse_rows,
    read_text,
    split_lines,
    tokenize,
)

MAX_COUNT = 2**40


def _count_line(lines: Sequence[Line], i: int, what: str, path: Any) -> int:
    if i >= len(lines):
        raise FormatError(f"ends before the {what} line", path=path)
    tokens = lines[i].text.split()
    value = parse_int(tokens[0]) if len(tokens) == 1 else None
    if value is None or value < 0 or value > MAX_COUNT:
        raise FormatError(
            f"line {lines[i].number} must hold the {what} (one integer >= 0), "
            f"got {lines[i].text[:60]!r}",
            path=path,
        )
    return value


def _int_column(values: np.ndarray) -> np.ndarray:
    """(k,) bool: the values are finite integers within int64."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(values) & (values == np.round(values)) & (np.abs(values) < 2**62)


def _check_cloud(cloud: Any) -> PointCloud:
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    return cloud


def _ids(cloud: PointCloud, name: str, default: np.ndarray) -> np.ndarray:
    if name not in cloud.attributes:
        return default
    arr = np.asarray(cloud.attributes[name])
    if arr.ndim != 1 or not np.all(_int_column(arr.astype(np.float64))):
        raise ValidationError(f"attribute `{name}` must be (n,) integers to be written")
    return arr.astype(np.int64)


# -- coloured points with a lookup table ---------------------------------------------------------
def read_colored_points(path: str | os.PathLike[str], *, color_base: int = 0) -> PointCloud:
    """Read a seed 000 coloured point list with a colour lookup table (``.cpts``).

    Args:
        path: the file (layout in the module docstring).
        color_base: the number of the first LUT entry: 0 (default) or 1.

    Returns:
        PointCloud: points (n, 3) float64 (unit unknown: None); colors (n, 3) uint8 looked
        up in the table; attributes ``point_id`` (n,) int64 and ``color_index`` (n,) int64
        (the colour number as written in the file); ``meta["color_table"]`` (C, 3) uint8
        as a nested list, ``meta["color_base"]`` and the skip report.

    Raises:
        FormatError: bad count lines, a malformed colour-table line, fewer lines than the
            counts promise, or no valid point line.
    """
    if color_base not in (0, 1):
        raise ValidationError(f"`color_base` must be 0 or 1, got {color_base!r}")
    lines, total = split_lines(read_text(path, what="coloured point list"))
    report = SkipReport(total_lines=total)
    n_points = _count_line(lines, 0, "number of points", path)
    n_colors = _count_line(lines, 1, "number of colours", path)
    lut_lines = lines[2 : 2 + n_colors]
    if len(lut_lines) < n_colors:
        raise FormatError(
            f"line {lines[1].number} promises {n_colors} colour-table lines but the file "
            f"holds only {len(lut_lines)} more lines (truncated?)",
            path=path,
        )
    lut_values, ok = parse_rows([tokenize(ln.text, None) for ln in lut_lines], 3)
    valid = ok & np.all((lut_values >= 0) & (lut_values <= 255) & _int_column(lut_values), axis=1)
    if not valid.all():
        bad = lut_lines[int(np.flatnonzero(~valid)[0])]
        raise FormatError(
            f"line {bad.number}: colour-table lines must be 'R G B' with integers 0-255, "
            f"got {bad.text[:60]!r}",
            path=path,
        )
    lut = lut_values.astype(np.uint8)
    point_lines = lines[2 + n_colors :]
    if len(point_lines) < n_points:
        raise FormatError(
            f"line {lines[0].number} promises {n_points} points but the file holds only "
            f"{len(point_lines)} point lines after the colour table (truncated?)",
            path=path,
        )
    if len(point_lines) > n_points:
        report.note(
            f"ignored {len(point_lines) - n_points} lines after the {n_points} points that "
            f"line {lines[0].number} announces (from line {point_lines[n_points].number})"
        )
        point_lines = point_lines[:n_points]
    rows = [tokenize(ln.text, None) for ln in point_lines]
    values, ok = parse_rows(rows, 5)
    ints = _int_column(values[:, 0]) & _int_column(values[:, 4])
    finite = np.isfinite(values[:, 1:4]).all(axis=1)
    with np.errstate(invalid="ignore"):
        in_lut = (values[:, 4] >= color_base) & (values[:, 4] < n_colors + color_base)
    for ln, r, g, i, f, c in zip(point_lines, rows, ok, ints, finite, in_lut, strict=True):
        if not g:
            report.add(ln.number, f"expected 5 numbers 'pt# X Y Z color#', got {len(r)} fields")
        elif not i:
            report.add(ln.number, "point and colour numbers must be integers")
        elif not f:
            report.add(ln.number, "non-finite coordinate")
        elif not c:
            report.add(
                ln.number,
                f"colour number {r[4]} is outside the table "
                f"({color_base}..{n_colors - 1 + color_base}); try color_base="
                f"{1 - color_base}",
            )
    keep = ok & ints & finite & in_lut
    if not keep.any() and n_points:
        first = report.skipped[0]
        raise FormatError(f"no valid point line (line {first[0]}: {first[1]})", path=path)
    data = values[keep]
    color_index = data[:, 4].astype(np.int64)
    meta: dict[str, Any] = {
        "color_table": lut.tolist(),
        "color_base": color_base,
        **report.as_meta(),
    }
    return PointCloud(
        data[:, 1:4],
        lut[color_index - color_base] if len(data) else np.zeros((0, 3), np.uint8),
        None,
        {"point_id": data[:, 0].astype(np.int64), "color_index": color_index},
        None,
        meta,
    )


def write_colored_points(
    cloud: PointCloud, path: str | os.PathLike[str], *, color_base: int = 0
) -> None:
    """Write a seed 000 coloured point list (``.cpts``), atomically.

    The lookup table holds the unique colours of ``cloud.colors`` (sorted); point numbers
    come from ``attributes["point_id"]`` if present, else 1..n.

    Args:
        cloud: points (n, 3) float64 and colors (n, 3) uint8 (required).
        path: target file.
        color_base: number of the first table entry (0 or 1).

    Raises:
        ValidationError: the cloud has no colours, or ``point_id`` is not integral.
    """
    cloud = _check_cloud(cloud)
    if color_base not in (0, 1):
        raise ValidationError(f"`color_base` must be 0 or 1, got {color_base!r}")
    if cloud.colors is None:
        raise ValidationError("a coloured point list needs `colors`; the cloud has none")
    lut, inverse = np.unique(cloud.colors, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    ids = _ids(cloud, "point_id", np.arange(1, len(cloud) + 1))
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(f"{len(cloud)}\n{len(lut)}\n")
        fh.writelines(f"{r} {g} {b}\n" for r, g, b in lut.tolist())
        for pid, (x, y, z), c in zip(
            ids.tolist(), cloud.points.tolist(), inverse.tolist(), strict=True
        ):
            fh.write(
                f"{pid} {format_float(x)} {format_float(y)} {format_float(z)} {c + color_base}\n"
            )


# -- 3D edges ----------------------------------------------------------------------------------
def read_edges(
    path: str | os.PathLike[str], *, header: Literal["count", "id"] = "count"
) -> PointCloud:
    """Read seed 000 3D edges (``.edg``): blocks of a header line and ``pt# X Y Z`` lines.

    Args:
        path: the file.
        header: ``"count"`` (default, meshwright's layout): the header line is the number of
            points of the edge, and the edge's ``track_id`` is its position in the file
            (0, 1, ...). ``"id"``: the header line is the edge number (the seed's excerpt),
            used as ``track_id``; an edge runs to the next one-number line.

    Returns:
        PointCloud: points (n, 3) float64 (unit None); attributes ``track_id`` (n,) int64
        and ``point_id`` (n,) int64; ``meta["n_edges"]`` and the skip report.

    Raises:
        FormatError: a header that is not one integer >= 0, a count that promises more
            lines than the file holds, or no valid point.
    """
    if header not in ("count", "id"):
        raise ValidationError(f"`header` must be 'count' or 'id', got {header!r}")
    lines, total = split_lines(read_text(path, what="edge list"))
    report = SkipReport(total_lines=total)
    rows = [tokenize(ln.text, None) for ln in lines]
    values, ok = parse_rows(rows, 4)
    point_ok = ok & _int_column(values[:, 0]) & np.isfinite(values[:, 1:]).all(axis=1)
    track = np.full(len(lines), -1, dtype=np.int64)
    n_edges = 0
    header_rows = np.zeros(len(lines), dtype=bool)
    if header == "count":
        i = 0
        while i < len(lines):
            n = _count_line(lines, i, f"point count of edge {n_edges}", path)
            block = range(i + 1, i + 1 + n)
            if block.stop > len(lines):
                hint = (
                    "; if one-number lines are edge numbers (a numbered-edge layout), read with "
                    "header='id'"
                    if any(len(rows[j]) == 1 for j in range(i + 1, len(lines)))
                    else " (truncated?)"
                )
                raise FormatError(
                    f"line {lines[i].number} promises {n} points for edge {n_edges} but the "
                    f"file holds only {len(lines) - i - 1} more lines{hint}",
                    path=path,
                )
            header_rows[i] = True
            track[i + 1 : block.stop] = n_edges
            n_edges += 1
            i = block.stop
    else:
        header_rows = np.array([len(r) == 1 for r in rows], dtype=bool)
        current = None
        for j, (ln, r) in enumerate(zip(lines, rows, strict=True)):
            if header_rows[j]:
                current = parse_int(r[0])
                if current is None:
                    raise FormatError(
                        f"line {ln.number} must hold an edge number (one integer), got "
                        f"{ln.text[:60]!r}",
                        path=path,
                    )
                n_edges += 1
            elif current is not None:
                track[j] = current
    for j, ln in enumerate(lines):
        if header_rows[j] or (track[j] != -1 and point_ok[j]):
            continue
        if track[j] == -1 and header == "id":
            report.add(ln.number, "point line before the first edge number")
        else:
            report.add(ln.number, f"expected 'pt# X Y Z' (4 numbers), got {ln.text[:40]!r}")
    keep = point_ok & ~header_rows & ((track != -1) if header == "id" else True)
    if not keep.any() and n_edges == 0:
        raise FormatError("no edge found", path=path)
    data = values[keep]
    meta = {"n_edges": n_edges, "edge_header": header, **report.as_meta()}
    return PointCloud(
        data[:, 1:4],
        attributes={"track_id": track[keep], "point_id": data[:, 0].astype(np.int64)},
        meta=meta,
    )


def _groups(cloud: PointCloud, what: str) -> list[np.ndarray]:
    """Indices of each track (``attributes["track_id"]``) in order of first appearance."""
    if "track_id" not in cloud.attributes:
        raise ValidationError(f"{what} need the attribute `track_id`; the cloud has none")
    track = _ids(cloud, "track_id", np.zeros(len(cloud), dtype=np.int64))
    _, first, inverse = np.unique(track, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    key = rank[inverse.reshape(-1)]
    idx = np.argsort(key, kind="stable")
    bounds = np.flatnonzero(np.diff(key[idx])) + 1
    return np.split(idx, bounds) if len(idx) else []


def edges_as_polylines(cloud: PointCloud) -> list[np.ndarray]:
    """Split an edge cloud into its polylines.

    Args:
        cloud: a cloud with ``attributes["track_id"]`` (n,) int (e.g. from :func:`read_edges`).

    Returns:
        list of (k, 3) float64 arrays, one per edge in order of first appearance, points in
        file order.
    """
    cloud = _check_cloud(cloud)
    return [cloud.points[g].copy() for g in _groups(cloud, "edges")]


def write_edges(
    cloud: PointCloud,
    path: str | os.PathLike[str],
    *,
    header: Literal["count", "id"] = "count",
) -> None:
    """Write seed 000 3D edges (``.edg``), atomically.

    Edges are the groups of ``attributes["track_id"]`` (in order of first appearance);
    point numbers come from ``attributes["point_id"]``, else 1..n.

    Args:
        cloud: points (n, 3) float64 with ``track_id`` (n,) int.
        path: target file.
        header: ``"count"`` writes each edge's point count (read back with track ids
            0, 1, ...); ``"id"`` writes the ``track_id`` itself (the seed's layout).
    """
    cloud = _check_cloud(cloud)
    if header not in ("count", "id"):
        raise ValidationError(f"`header` must be 'count' or 'id', got {header!r}")
    groups = _groups(cloud, "edges")
    ids = _ids(cloud, "point_id", np.arange(1, len(cloud) + 1))
    track = _ids(cloud, "track_id", np.zeros(len(cloud), dtype=np.int64))
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        for g in groups:
            fh.write(f"{len(g) if header == 'count' else int(track[g[0]])}\n")
            for pid, (x, y, z) in zip(ids[g].tolist(), cloud.points[g].tolist(), strict=True):
                fh.write(f"{pid} {format_float(x)} {format_float(y)} {format_float(z)}\n")


# -- 4D trajectories ---------------------------------------------------------------------------
def read_trajectories(path: str | os.PathLike[str]) -> PointCloud:
    """Read seed 000 4D trajectories (``.trj``): ``fr# X Y Z [value]`` lines, ``-1`` between tracks.

    Returns:
        PointCloud: points (n, 3) float64 (unit None); attributes ``track_id`` (n,) int64
        (0, 1, ... in file order), ``frame`` (n,) int64 and, when the lines have a fifth
        column, ``value`` (n,) float64 (unnamed in the seed); ``meta["n_tracks"]`` and the
        skip report. Lines with a field count other than the file's usual one (4 or 5) are
        skipped and counted.

    Raises:
        FormatError: no valid trajectory line.
    """
    lines, total = split_lines(read_text(path, what="trajectory list"))
    report = SkipReport(total_lines=total)
    rows = [tokenize(ln.text, None) for ln in lines]
    separator = np.array([len(r) == 1 and parse_int(r[0]) == -1 for r in rows], dtype=bool)
    counts = [len(r) for r, s in zip(rows, separator, strict=True) if not s and len(r) in (4, 5)]
    m = modal_count(counts) or 4
    values, ok = parse_rows(rows, m)
    ok &= ~separator & _int_column(values[:, 0]) & np.isfinite(values[:, 1:4]).all(axis=1)
    track = np.cumsum(separator) - separator.astype(np.int64)
    for ln, r, good, sep in zip(lines, rows, ok, separator, strict=True):
        if not good and not sep:
            report.add(
                ln.number, f"expected 'fr# X Y Z{' value' if m == 5 else ''}', got {len(r)} fields"
            )
    if not ok.any():
        first = report.skipped[0] if report.skipped else (0, "no data")
        raise FormatError(f"no valid trajectory line (line {first[0]}: {first[1]})", path=path)
    # renumber tracks 0.. over the tracks that kept points
    _, track_id = np.unique(track[ok], return_inverse=True)
    data = values[ok]
    attributes: dict[str, np.ndarray] = {
        "track_id": track_id.reshape(-1).astype(np.int64),
        "frame": data[:, 0].astype(np.int64),
    }
    if m == 5:
        attributes["value"] = data[:, 4].copy()
    meta = {"n_tracks": int(track_id.max()) + 1, **report.as_meta()}
    return PointCloud(data[:, 1:4], attributes=attributes, meta=meta)


def write_trajectories(cloud: PointCloud, path: str | os.PathLike[str]) -> None:
    """Write seed 000 4D trajectories (``.trj``), atomically.

    Tracks are the groups of ``attributes["track_id"]`` (order of first appearance),
    separated by ``-1`` lines; frame numbers from ``attributes["frame"]`` (else 1..k per
    track); a ``value`` attribute (n,) becomes the fifth column.

    Args:
        cloud: points (n, 3) float64 with ``track_id`` (n,) int.
        path: target file.
    """
    cloud = _check_cloud(cloud)
    groups = _groups(cloud, "trajectories")
    frames = _ids(cloud, "frame", np.zeros(len(cloud), dtype=np.int64))
    has_frames = "frame" in cloud.attributes
    value = cloud.attributes.get("value")
    if value is not None and np.asarray(value).ndim != 1:
        raise ValidationError(f"attribute `value` must have shape (n,), got {np.shape(value)}")
    values = None if value is None else np.asarray(value, dtype=np.float64)
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        for k, g in enumerate(groups):
            if k:
                fh.write("-1\n")
            fr = frames[g] if has_frames else np.arange(1, len(g) + 1)
            extra = [""] * len(g) if values is None else [f" {format_float(v)}" for v in values[g]]
            for f, (x, y, z), v in zip(fr.tolist(), cloud.points[g].tolist(), extra, strict=True):
                fh.write(f"{f} {format_float(x)} {format_float(y)} {format_float(z)}{v}\n")
