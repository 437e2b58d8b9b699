"""CSV files of image observations and 3D control points.

Observations (``obs.csv``), one measurement per row, a header naming the columns::

    camera,point,u,v[,sigma]
    left01.jpg,p17,312.25,240.5

``u, v`` are pixels in the OpenCV convention (pixel (0, 0) = centre of the top-left pixel);
``camera`` matches ``Camera.name`` in a cameras file; ``sigma`` (optional) is the a-priori
standard deviation in pixels.

Control points (``points3d.csv``)::

    name,X,Y,Z[,sX,sY,sZ]
    p17,0.125,0.030,0.0

in the unit of the project (optional ``# unit: mm`` comment line first). ``#`` lines are
comments. A malformed row is a FormatError naming the line (these files are small and every
row matters, unlike a point-cloud XYZ file).
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from meshwright.core.atomic import write_text_atomic
from meshwright.core.errors import FormatError, MeshwrightError
from meshwright.core.observations import ControlPoints, Observations

MAX_BYTES = 2**30


def _rows(
    path: str | os.PathLike[str], required: Sequence[str]
) -> tuple[list[str], list[tuple[int, list[str]]], str | None]:
    p = Path(path)
    try:
        if p.stat().st_size > MAX_BYTES:
            raise FormatError("file larger than 1 GiB; not an observation list", path=path)
        text = p.read_bytes().decode("utf-8-sig")
    except FileNotFoundError:
        raise FormatError("no such file", path=path) from None
    except UnicodeDecodeError:
        raise FormatError("not a UTF-8 text file", path=path) from None
    except OSError as exc:
        raise FormatError(f"cannot read file: {exc.strerror or exc}", path=path) from None
    unit = None
    body: list[tuple[int, str]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            key, _, value = stripped.lstrip("#").partition(":")
            if key.strip().lower() == "unit" and value.strip():
                unit = value.strip()
            continue
        body.append((number, stripped))
    if not body:
        raise FormatError("holds no header and no rows", path=path)
    try:
        dialect = csv.Sniffer().sniff(body[0][1], delimiters=",;\t ")
        delimiter = dialect.delimiter
    except csv.Error:
        delimiter = ","
    parsed = [
        (n, [c.strip() for c in next(csv.reader(io.StringIO(t), delimiter=delimiter))])
        for n, t in body
    ]
    header = [h.lower() for h in parsed[0][1]]
    missing = [c for c in required if c.lower() not in header]
    if missing:
        raise FormatError(
            f"header must name the columns {', '.join(required)}; missing {missing} "
            f"(got {parsed[0][1]})",
            path=path,
        )
    return header, parsed[1:], unit


def _float(value: str, line: int, column: str, path: object) -> float:
    try:
        v = float(value)
    except ValueError:
        raise FormatError(
            f"line {line}: column {column!r} is not a number: {value!r}", path=path
        ) from None
    if not math.isfinite(v):
        raise FormatError(f"line {line}: column {column!r} is not finite: {value!r}", path=path)
    return v


def read_observations(path: str | os.PathLike[str]) -> Observations:
    """Read an observations CSV (see the module docstring) into :class:`Observations`.

    Camera and point names are numbered in order of first appearance.
    """
    header, rows, _ = _rows(path, ("camera", "point", "u", "v"))
    col = {h: i for i, h in enumerate(header)}
    has_sigma = "sigma" in col
    cams: dict[str, int] = {}
    pts: dict[str, int] = {}
    ci, pi, uv, sig = [], [], [], []
    for number, cells in rows:
        if len(cells) < len(header):
            raise FormatError(
                f"line {number}: expected {len(header)} fields, got {len(cells)}", path=path
            )
        cam, pt = cells[col["camera"]], cells[col["point"]]
        if not cam or not pt:
            raise FormatError(f"line {number}: empty camera or point name", path=path)
        ci.append(cams.setdefault(cam, len(cams)))
        pi.append(pts.setdefault(pt, len(pts)))
        uv.append(
            (_float(cells[col["u"]], number, "u", path), _float(cells[col["v"]], number, "v", path))
        )
        if has_sigma:
            sig.append(_float(cells[col["sigma"]], number, "sigma", path))
    if not uv:
        raise FormatError("holds a header but no observation rows", path=path)
    try:
        return Observations(
            np.array(ci),
            np.array(pi),
            np.array(uv),
            tuple(cams),
            tuple(pts),
            np.array(sig) if has_sigma else None,
        )
    except MeshwrightError as exc:
        raise FormatError(str(exc), path=path) from None


def write_observations(obs: Observations, path: str | os.PathLike[str]) -> None:
    """Write :class:`Observations` as CSV (full float precision), atomically."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["camera", "point", "u", "v"] + (["sigma"] if obs.sigma is not None else []))
    for k in range(len(obs)):
        row = [
            obs.camera_names[obs.camera_index[k]],
            obs.point_names[obs.point_index[k]],
            repr(float(obs.uv[k, 0])),
            repr(float(obs.uv[k, 1])),
        ]
        if obs.sigma is not None:
            row.append(repr(float(obs.sigma[k])))
        w.writerow(row)
    write_text_atomic(path, out.getvalue())


def read_control_points(path: str | os.PathLike[str]) -> ControlPoints:
    """Read a control points CSV (``name,X,Y,Z[,sX,sY,sZ]``) into :class:`ControlPoints`."""
    header, rows, unit = _rows(path, ("name", "x", "y", "z"))
    col = {h: i for i, h in enumerate(header)}
    has_sigma = all(c in col for c in ("sx", "sy", "sz"))
    names, xyz, sig = [], [], []
    for number, cells in rows:
        if len(cells) < len(header):
            raise FormatError(
                f"line {number}: expected {len(header)} fields, got {len(cells)}", path=path
            )
        names.append(cells[col["name"]])
        xyz.append([_float(cells[col[c]], number, c.upper(), path) for c in ("x", "y", "z")])
        if has_sigma:
            sig.append([_float(cells[col[c]], number, c, path) for c in ("sx", "sy", "sz")])
    if not names:
        raise FormatError("holds a header but no control point rows", path=path)
    try:
        return ControlPoints(
            tuple(names), np.array(xyz), np.array(sig) if has_sigma else None, unit
        )
    except MeshwrightError as exc:
        raise FormatError(str(exc), path=path) from None


def write_control_points(points: ControlPoints, path: str | os.PathLike[str]) -> None:
    """Write :class:`ControlPoints` as CSV (``# unit:`` line if known), atomically."""
    out = io.StringIO()
    if points.unit:
        out.write(f"# unit: {points.unit}\n")
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["name", "X", "Y", "Z"] + (["sX", "sY", "sZ"] if points.sigma is not None else []))
    for k, name in enumerate(points.names):
        row = [name] + [repr(float(v)) for v in points.xyz[k]]
        if points.sigma is not None:
            row += [repr(float(v)) for v in points.sigma[k]]
        w.writerow(row)
    write_text_atomic(path, out.getvalue())
