"""LAS / LAZ point clouds via laspy (LAZ through the lazrs backend).

Reading maps LAS fields to a :class:`PointCloud`:

- x, y, z (scaled, float64) -> ``points``;
- red, green, blue (16-bit) -> ``colors`` (uint8, ``>> 8``, which is exact both for writers
  that scale by 257 and those that scale by 256; files that store 0-255 in the 16-bit fields
  are kept as they are);
- intensity (uint16), classification (uint8), gps_time (float64) -> ``attributes`` of those
  names, each only when it is not all zero (every LAS point has the fields, most files leave
  some of them empty);
- extra-bytes dimensions -> attributes of their names; ``NormalX/Y/Z`` -> ``normals``.

The unit is ``"m"`` unless the file says otherwise: a meshwright unit VLR, a GeoTIFF
``ProjLinearUnitsGeoKey`` (9001 m, 9002 ft, 9003 US survey ft) or the linear unit of a WKT
coordinate system.

Before laspy parses a file, :mod:`meshwright.io._las_header` checks the header's counts and
the LAZ chunk layout against the file size: laspy and lazrs trust them, so one corrupt count
would make them loop or allocate gigabytes for seconds to minutes.

Writing uses LAS 1.4, point format 6 (7 with colours), an offset at the centre of the data
and a scale of 0.1 mm (in the cloud's unit, metres when the unit is unknown) or finer when
asked; the unit goes into a ``meshwright`` VLR so a round trip keeps it.
"""

from __future__ import annotations

import os
import re
import struct
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core.atomic import atomic_path
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.io._las_header import check_las_structure

#: Length of one unit in metres, for the units the scale rule knows.
UNIT_IN_METRES = {
    "m": 1.0,
    "mm": 1e-3,
    "cm": 1e-2,
    "dm": 0.1,
    "km": 1e3,
    "um": 1e-6,
    "ft": 0.3048,
    "us_ft": 1200.0 / 3937.0,
    "in": 0.0254,
}
GEOKEY_UNITS = {9001: "m", 9002: "ft", 9003: "us_ft", 9036: "km"}
STANDARD_ATTRIBUTES = {"intensity": np.uint16, "classification": np.uint8, "gps_time": np.float64}
NORMAL_DIMS = ("NormalX", "NormalY", "NormalZ")
VLR_USER = "meshwright"
VLR_UNIT_RECORD = 1
#: Default precision of written coordinates: 0.1 mm.
DEFAULT_RESOLUTION_M = 1e-4


def _laspy() -> Any:
    import laspy

    return laspy


def _backend_errors() -> tuple[type[BaseException], ...]:
    """Exceptions of the LAZ backend (lazrs raises its own on corrupt compressed data)."""
    try:
        import lazrs
    except ImportError:
        return ()
    return (lazrs.LazrsError,)


def _unit_from_wkt(wkt: str) -> str | None:
    for name, factor in re.findall(r'(?:LENGTH)?UNIT\s*\[\s*"([^"]*)"\s*,\s*([0-9.eE+-]+)', wkt):
        low = name.lower()
        if any(w in low for w in ("degree", "radian", "grad", "second", "arc")):
            continue
        try:
            f = float(factor)
        except ValueError:
            continue
        for unit, metres in UNIT_IN_METRES.items():
            if np.isclose(f, metres, rtol=1e-9):
                return unit
        return None
    return None


def _unit_of(las: Any) -> str:
    vlrs = [*las.header.vlrs, *(getattr(las, "evlrs", None) or [])]
    for vlr in vlrs:
        user = getattr(vlr, "user_id", "")
        if user == VLR_USER and getattr(vlr, "record_id", None) == VLR_UNIT_RECORD:
            text = bytes(getattr(vlr, "record_data", b"")).decode("utf-8", "replace").strip("\x00 ")
            if text:
                return text
    for vlr in vlrs:
        keys = getattr(vlr, "geo_keys", None)
        if keys:
            for key in keys:
                if key.id == 3076 and key.tiff_tag_location == 0:
                    unit = GEOKEY_UNITS.get(int(key.value_offset))
                    if unit:
                        return unit
        wkt = getattr(vlr, "string", None)
        if isinstance(wkt, str | bytes) and wkt:
            text = wkt.decode("utf-8", "replace") if isinstance(wkt, bytes) else wkt
            unit = _unit_from_wkt(text)
            if unit:
                return unit
    return "m"


def read_las(path: str | os.PathLike[str]) -> PointCloud:
    """Read a LAS or LAZ file.

    Returns:
        PointCloud: points (n, 3) float64 in the file's unit (``"m"`` unless the file says
        otherwise); colors (n, 3) uint8 if the point format has RGB; attributes
        ``intensity`` (n,) uint16, ``classification`` (n,) uint8, ``gps_time`` (n,) float64
        (each only when not all zero) and extra-bytes dimensions; ``meta`` holds
        ``las_version``, ``point_format``, ``scales`` and ``offsets``.

    Raises:
        FormatError: not a LAS/LAZ file, truncated, or compressed without a LAZ backend.
    """
    laspy = _laspy()
    corrupt: tuple[type[BaseException], ...] = (
        ValueError,
        EOFError,
        struct.error,
        IndexError,
        KeyError,
        TypeError,
        *_backend_errors(),
    )
    check_las_structure(path)
    try:
        las = laspy.read(Path(path))
        xyz = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])
        dims = set(las.point_format.dimension_names)
        colors = None
        if {"red", "green", "blue"} <= dims:
            rgb = np.column_stack([np.asarray(las[c]) for c in ("red", "green", "blue")])
            rgb = rgb.astype(np.uint16)
            colors = (rgb if rgb.size and rgb.max() <= 255 else rgb >> 8).astype(np.uint8)
        attributes: dict[str, np.ndarray] = {}
        for name, dtype in STANDARD_ATTRIBUTES.items():
            if name in dims:
                values = np.asarray(las[name]).astype(dtype)
                if np.any(values != 0):
                    attributes[name] = values
        extra = list(las.point_format.extra_dimension_names)
        normals = None
        if all(n in extra for n in NORMAL_DIMS):
            normals = np.column_stack([np.asarray(las[n], dtype=np.float64) for n in NORMAL_DIMS])
        for name in extra:
            if name not in NORMAL_DIMS:
                attributes[name] = np.array(las[name])
        meta = {
            "las_version": str(las.header.version),
            "point_format": int(las.header.point_format.id),
            "scales": [float(s) for s in las.header.scales],
            "offsets": [float(o) for o in las.header.offsets],
        }
        unit = _unit_of(las)
    except laspy.errors.LaspyException as exc:
        raise FormatError(f"not a readable LAS/LAZ file: {exc}", path=path) from None
    except corrupt as exc:
        raise FormatError(f"corrupt or truncated LAS/LAZ file: {exc}", path=path) from None
    except OSError as exc:
        raise FormatError(f"cannot read the file: {exc}", path=path) from None
    except BaseException as exc:
        # lazrs is Rust: a panic on corrupt compressed data surfaces as pyo3's
        # PanicException (a BaseException); everything else propagates unchanged.
        if type(exc).__name__ != "PanicException":
            raise
        raise FormatError(f"corrupt LAZ data (decoder panic: {exc})", path=path) from None
    if not np.isfinite(xyz).all():
        raise FormatError("holds non-finite coordinates (bad scale or offset)", path=path)
    try:
        return PointCloud(xyz, colors, normals, attributes, unit, meta)
    except ValidationError as exc:
        raise FormatError(f"holds invalid point data: {exc}", path=path) from None


def _choose_scale(points: np.ndarray, unit: str | None, scale: float | None) -> float:
    if scale is None:
        factor = UNIT_IN_METRES.get(unit or "m")
        if factor is None:
            raise ValidationError(
                f"unit {unit!r} is unknown to the LAS writer (knows {sorted(UNIT_IN_METRES)}); "
                "pass `scale=` (coordinate resolution in the cloud's unit)"
            )
        scale = DEFAULT_RESOLUTION_M / factor
    if not np.isfinite(scale) or scale <= 0:
        raise ValidationError(f"`scale` must be a finite number > 0, got {scale!r}")
    return float(scale)


def write_las(
    cloud: PointCloud, path: str | os.PathLike[str], *, scale: float | None = None
) -> None:
    """Write ``cloud`` as LAS (or LAZ if ``path`` ends in ``.laz``), atomically.

    Args:
        cloud: points (n, 3) float64; colours go to 16-bit RGB (``c * 257``); normals to
            extra bytes ``NormalX/Y/Z``; attributes ``intensity`` (0-65535),
            ``classification`` (0-255) and ``gps_time`` to the LAS fields; other numeric
            attributes (n,) or (n, k) to extra bytes of their dtype.
        path: target ``.las`` or ``.laz``.
        scale: coordinate resolution in the cloud's unit; default 0.1 mm expressed in that
            unit (metres assumed when ``cloud.unit`` is None).

    Raises:
        ValidationError: attribute values that do not fit their LAS field, coordinates that
            do not fit 32-bit integers at this scale (pass a coarser ``scale``), names that
            extra bytes cannot hold.
    """
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    laspy = _laspy()
    s = _choose_scale(cloud.points, cloud.unit, scale)
    pts = cloud.points
    if len(cloud):
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        offset = np.round((lo + hi) / 2.0 / s) * s
        span = np.max(np.abs(np.concatenate([lo - offset, hi - offset]))) / s
        if span > 2**31 - 2:
            raise ValidationError(
                f"coordinates span {float(np.max(hi - lo)):g} {cloud.unit or 'units'}, too much "
                f"for 32-bit LAS integers at scale {s:g}; pass a coarser `scale=`"
            )
    else:
        offset = np.zeros(3)
    header = laspy.LasHeader(point_format=7 if cloud.colors is not None else 6, version="1.4")
    header.scales = np.array([s, s, s])
    header.offsets = offset
    extra: list[tuple[str, np.ndarray]] = []
    standard = set(header.point_format.dimension_names)
    if cloud.normals is not None:
        extra += [(NORMAL_DIMS[k], cloud.normals[:, k]) for k in range(3)]
    for name, values in cloud.attributes.items():
        if name in STANDARD_ATTRIBUTES:
            continue
        arr = np.asarray(values)
        if name in standard or name in NORMAL_DIMS or len(name) > 32 or not name.isascii():
            raise ValidationError(f"attribute name {name!r} cannot be a LAS extra-bytes name")
        if arr.dtype == bool:
            arr = arr.astype(np.uint8)
        if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
            raise ValidationError(f"attribute `{name}` has dtype {arr.dtype}; LAS holds numbers")
        if arr.ndim > 2 or (arr.ndim == 2 and arr.shape[1] > 3):
            raise ValidationError(
                f"attribute `{name}` has shape {arr.shape}; LAS extra bytes hold (n,) to (n, 3)"
            )
        extra.append((name, arr))
    header.add_extra_dims(
        [
            laspy.ExtraBytesParams(
                name=name,
                type=arr.dtype if arr.ndim == 1 else np.dtype(f"{arr.shape[1]}{arr.dtype.str}"),
            )
            for name, arr in extra
        ]
    )
    if cloud.unit:
        header.vlrs.append(
            laspy.VLR(VLR_USER, VLR_UNIT_RECORD, "length unit", cloud.unit.encode("utf-8"))
        )
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
    if cloud.colors is not None:
        rgb = cloud.colors.astype(np.uint16) * 257
        las.red, las.green, las.blue = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    for name, dtype in STANDARD_ATTRIBUTES.items():
        if name in cloud.attributes:
            las[name] = _fit(np.asarray(cloud.attributes[name]), name, dtype)
    for name, arr in extra:
        las[name] = arr
    with atomic_path(path) as tmp:
        las.write(tmp, do_compress=Path(path).suffix.lower() == ".laz")


def _fit(values: np.ndarray, name: str, dtype: Any) -> np.ndarray:
    if values.ndim != 1:
        raise ValidationError(f"attribute `{name}` must have shape (n,), got {values.shape}")
    if np.issubdtype(np.dtype(dtype), np.integer):
        info = np.iinfo(dtype)
        if values.size and (
            not np.all(np.isfinite(values))
            or values.min() < info.min
            or values.max() > info.max
            or not np.all(values == np.round(values))
        ):
            raise ValidationError(
                f"attribute `{name}` must hold integers in [{info.min}, {info.max}] for LAS"
            )
    return values.astype(dtype)
