"""OFF (Geomview Object File Format) meshes: ``OFF``, ``COFF``, ``NOFF``, ``CNOFF``, ``STOFF``.

Layout: a keyword line (``OFF`` with the optional prefixes ST, C, N for texture coordinates,
colours and normals per vertex), a counts line ``vertices faces edges`` (it may share the
keyword's line), one vertex a line (``x y z [nx ny nz] [r g b [a]] [s t]``), then one face a
line (``k i0 .. i(k-1) [colour]``, 0-based indices). ``#`` starts a comment.

Reading gives a Mesh (polygons fan-triangulated, ``meta["triangulated_polygons"]``), or a
PointCloud of the vertices when the file holds no faces (with a note). Per-face colours are
ignored with a note (a Mesh keeps colours per vertex); vertex colours in 0-1 or 0-255 become
uint8. The counts line is checked against the rows: fewer rows than declared is an error; a
file that ends without a line break is noted, and its last face dropped with a note when it
holds fewer indices than its count says (the file was cut inside it). A ``# unit m`` comment
carries the unit.

Writing: ``OFF`` / ``COFF`` / ``NOFF`` / ``CNOFF`` by the mesh's fields, every number as the
shortest text that reads back exactly, colours as ``r g b 255`` integers.

Hand-written: a line-per-record text format; numpy parses the numbers in one call per block.
"""

from __future__ import annotations

import os
import re
from itertools import chain
from typing import Any

import numpy as np

from meshwright.core.atomic import atomic_write
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io._polygons import fan_triangulate
from meshwright.io._textlines import (
    cut_note,
    dropped_cut_note,
    format_float,
    read_text,
    unterminated_tail,
)

__all__ = ["read_off", "write_off"]

_KEYWORD = re.compile(r"(ST)?(C)?(N)?(4)?(n)?OFF")


def _lines(text: str) -> list[tuple[int, str]]:
    out = []
    for number, raw in enumerate(text.split("\n"), 1):
        line = raw.split("#", 1)[0].strip()
        if line:
            out.append((number, line))
    return out


def _unit(text: str) -> str | None:
    for line in text[:4096].split("\n"):
        words = line.strip().lstrip("#").split()
        if line.strip().startswith("#") and len(words) == 2 and words[0] == "unit":
            return words[1]
    return None


def read_off(path: str | os.PathLike[str]) -> Mesh | PointCloud:
    """Read an OFF file (see the module docstring).

    Returns:
        Mesh: vertices (n, 3) float64, faces (m, 3) int64, vertex_colors (n, 3) uint8 and
        vertex_normals (n, 3) float64 where the file has them; a PointCloud when it holds no
        faces. ``meta["warnings"]`` says what was dropped or guessed.

    Raises:
        FormatError: not an OFF file, a bad counts line, fewer rows than declared, malformed
            numbers, face indices out of range, 4-D or n-D OFF.
    """
    text = read_text(path, what="OFF")
    lines = _lines(text)
    if not lines:
        raise FormatError("is empty; expected an 'OFF' keyword line", path=path)
    words = lines[0][1].split()
    m = _KEYWORD.fullmatch(words[0])
    if m is None:
        raise FormatError(
            f"not an OFF file: the first line is {lines[0][1][:40]!r}, expected OFF", path=path
        )
    has_st, has_c, has_n = (bool(m.group(i)) for i in (1, 2, 3))
    if m.group(4) or m.group(5):
        raise FormatError(f"{words[0]} (4-D or n-D OFF) is not read by meshwright", path=path)
    rest, pos = words[1:], 1
    if not rest:
        if len(lines) < 2:
            raise FormatError("has no counts line (vertices faces edges)", path=path)
        rest, pos = lines[1][1].split(), 2
    try:
        counts = [int(v) for v in rest[:3]]
    except ValueError:
        counts = []
    if len(counts) < 2 or min(counts) < 0:
        raise FormatError(
            f"bad counts line {' '.join(rest)[:40]!r}: expected 'vertices faces edges'", path=path
        )
    nv, nf = counts[0], counts[1]
    body = lines[pos:]
    if len(body) < nv + nf:
        raise FormatError(
            f"truncated: the counts line declares {nv} vertices and {nf} faces "
            f"({nv + nf} rows), the file holds {len(body)}",
            path=path,
        )
    notes: list[str] = []
    tail = unterminated_tail(text)
    if len(body) > nv + nf:
        extra = len(body) - nv - nf
        notes.append(f"ignored {extra} line{'s' if extra > 1 else ''} after the declared rows")
        tail = None
    vertices, colors, normals = _vertices(body[:nv], has_st, has_c, has_n, notes, path,
                                          tail if nf == 0 else None)  # fmt: skip
    faces, meta = _faces(body[nv : nv + nf], len(vertices), notes, path, tail if nf else None)
    unit = _unit(text)
    try:
        if len(faces) == 0:
            notes.append(f"holds no faces: read as a point cloud of its {len(vertices)} vertices")
            meta["warnings"] = notes
            return PointCloud(vertices, colors, normals, unit=unit, meta=meta)
        if notes:
            meta["warnings"] = notes
        return Mesh(vertices, faces, colors, normals, unit=unit, meta=meta)
    except ValidationError as exc:
        raise FormatError(str(exc), path=path) from None


class _Rows:
    """Rows of numbers back to back (no padded table: one long row must not make every row
    that long): the flat values, each row's start and width."""

    def __init__(self, rows: list[tuple[int, str]], what: str, path: Any) -> None:
        tokens = [r.split() for _, r in rows]
        self.widths = np.fromiter(map(len, tokens), dtype=np.int64, count=len(tokens))
        try:
            self.flat = np.array(list(chain.from_iterable(tokens)), dtype=np.float64)
        except ValueError as exc:
            raise FormatError(f"malformed number in the {what}: {exc}", path=path) from None
        self.starts = np.cumsum(self.widths) - self.widths

    def drop_last(self) -> None:
        self.widths, self.starts = self.widths[:-1], self.starts[:-1]

    def column(self, j: int) -> np.ndarray:
        """Value ``j`` of every row (NaN where a row is shorter)."""
        has = self.widths > j
        out = np.full(len(self.widths), np.nan)
        out[has] = self.flat[self.starts[has] + j]
        return out


def _vertices(
    rows: list[tuple[int, str]], st: bool, c: bool, n: bool, notes: list[str], path: Any,
    tail: str | None,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:  # fmt: skip
    if not rows:
        return np.zeros((0, 3)), None, None
    table = _Rows(rows, "vertices", path)
    widths = table.widths
    need = 3 + 3 * n
    if tail is not None:
        if len(rows) > 1 and widths[-1] < widths[-2]:
            notes.append(dropped_cut_note(tail, f"{widths[-1]} of {widths[-2]} numbers"))
            table.drop_last()
            widths = table.widths
        else:
            notes.append(cut_note(tail))
    short = np.flatnonzero(widths < need)
    if short.size:
        line = rows[int(short[0])][0]
        raise FormatError(
            f"line {line}: a vertex needs at least {need} numbers, got {widths[short[0]]}",
            path=path,
        )
    vertices = np.stack([table.column(j) for j in range(3)], axis=1)
    if not np.isfinite(vertices).all():
        raise FormatError("vertices with non-finite coordinates", path=path)
    normals = np.nan_to_num(np.stack([table.column(j) for j in range(3, 6)], axis=1)) if n else None
    colors = None
    if c:
        rgb = np.stack([table.column(j) for j in range(need, need + 3)], axis=1)
        if np.isnan(rgb).any():
            notes.append("colours on only some vertices: dropped")
        else:
            scale = 255.0 if rgb.max() <= 1.0 else 1.0  # 0-1 floats, else 0-255 as in OBJ
            colors = np.clip(np.round(rgb * scale), 0, 255).astype(np.uint8)
    return vertices, colors, normals


def _faces(
    rows: list[tuple[int, str]], n: int, notes: list[str], path: Any, tail: str | None
) -> tuple[np.ndarray, dict[str, Any]]:
    meta: dict[str, Any] = {}
    if not rows:
        return np.zeros((0, 3), np.int64), meta
    table = _Rows(rows, "faces", path)
    k = table.column(0)
    if not np.all((k == np.round(k)) & (k >= 0) & (k < 2**31)):
        raise FormatError("a face's corner count is not a whole number of corners", path=path)
    k = k.astype(np.int64)
    if tail is not None:
        if table.widths[-1] < 1 + k[-1]:
            got = table.widths[-1] - 1
            notes.append(dropped_cut_note(tail, f"{got} of the {k[-1]} indices it announces"))
            table.drop_last()
            k = k[:-1]
        else:
            notes.append(cut_note(tail))
    widths = table.widths
    short = np.flatnonzero(widths < 1 + k)
    if short.size:
        line = rows[int(short[0])][0]
        raise FormatError(
            f"line {line}: the face announces {k[short[0]]} corners but lists "
            f"{widths[short[0]] - 1}",
            path=path,
        )
    if np.any(widths > 1 + k):
        notes.append(f"per-face colours on {int((widths > 1 + k).sum())} faces ignored")
    first = np.cumsum(k) - k
    idx = np.repeat(table.starts + 1, k) + (np.arange(int(k.sum())) - np.repeat(first, k))
    corners_flat = table.flat[idx]
    if corners_flat.size and not np.all(corners_flat == np.round(corners_flat)):
        raise FormatError("a face index is not a whole number", path=path)
    values = corners_flat.astype(np.int64)
    if values.size and (values.min() < 0 or values.max() >= n):
        raise FormatError(
            f"face indices must lie in 0..{n - 1}, got [{values.min()}, {values.max()}]",
            path=path,
        )
    corners, _ = fan_triangulate(k)
    n_poly = int((k > 3).sum())
    if n_poly:
        meta["triangulated_polygons"] = n_poly
    n_small = int((k < 3).sum())
    if n_small:
        notes.append(f"dropped {n_small} faces with fewer than 3 vertices")
    return values[corners], meta


def write_off(obj: Mesh | PointCloud, path: str | os.PathLike[str]) -> None:
    """Write a mesh (or a point cloud, as vertices without faces) as OFF, atomically.

    Raises:
        ValidationError: not a Mesh or PointCloud.
    """
    if not isinstance(obj, Mesh | PointCloud):
        raise ValidationError(f"`obj` must be a Mesh or PointCloud, got {type(obj).__name__}")
    cloud = obj.to_pointcloud() if isinstance(obj, Mesh) else obj  # the vertex fields
    vertices, colors, normals = cloud.points, cloud.colors, cloud.normals
    faces = obj.faces if isinstance(obj, Mesh) else np.zeros((0, 3), np.int64)
    keyword = ("C" if colors is not None else "") + ("N" if normals is not None else "") + "OFF"
    columns = [[format_float(v) for v in col] for col in vertices.T.tolist()]
    if normals is not None:
        columns += [[format_float(v) for v in col] for col in normals.T.tolist()]
    if colors is not None:
        columns += [list(map(str, col)) for col in colors.T.tolist()]
        columns.append(["255"] * len(vertices))
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(f"{keyword}\n# written by meshwright\n")
        if obj.unit:
            fh.write(f"# unit {obj.unit}\n")
        fh.write(f"{len(vertices)} {len(faces)} 0\n")
        fh.write("".join(" ".join(row) + "\n" for row in zip(*columns, strict=True)))
        if len(faces):
            np.savetxt(fh, faces, fmt="3 %d %d %d")
