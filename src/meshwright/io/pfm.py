"""Portable float maps (PFM): float32 images, the Middlebury disparity format.

Layout: a header of three whitespace-separated tokens, ``Pf`` (grey) or ``PF`` (RGB), then
``width height``, then the scale (its sign is the byte order: negative = little endian; its
magnitude is not used by disparity files), each followed by one whitespace byte (usually a
newline), then ``width * height * channels`` float32 values, rows from the BOTTOM up.
Middlebury writes ``+inf`` for pixels without disparity.

In memory: rows top-down (row 0 = top), ``(h, w)`` or ``(h, w, 3)`` float32. The disparity
helpers map the file's ``+inf`` to NaN (meshwright's in-memory invalid marker) and back.

Hand-written: a three-line header and one raw array (numpy reads and writes the floats).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from meshwright.core.atomic import atomic_write
from meshwright.core.errors import FormatError, ValidationError

_HEADER = re.compile(rb"\A(P[Ff])\s+(\d+)\s+(\d+)\s([-+]?[0-9.eE+-]+)\s")
_MAX_SIDE = 1 << 20


def parse_pfm(data: bytes, *, path: str | os.PathLike[str] | None = None) -> np.ndarray:
    """Decode PFM bytes.

    Args:
        data: the file's bytes.
        path: for error messages.

    Returns:
        (h, w) float32 for ``Pf``, (h, w, 3) float32 for ``PF``; rows top-down.

    Raises:
        FormatError: bad magic, bad header, zero scale, or fewer data bytes than announced.
    """
    if not data.startswith((b"Pf", b"PF")):
        raise FormatError("not a PFM file: it must start with 'Pf' (grey) or 'PF' (RGB)", path=path)
    m = _HEADER.match(data[:256])
    if m is None:
        raise FormatError(
            "bad PFM header: expected 'Pf|PF', 'width height' and a scale, each on its line",
            path=path,
        )
    channels = 3 if m.group(1) == b"PF" else 1
    width, height = int(m.group(2)), int(m.group(3))
    try:
        scale = float(m.group(4))
    except ValueError:
        raise FormatError(f"bad PFM scale {m.group(4)!r}: expected a number", path=path) from None
    if not np.isfinite(scale) or scale == 0:
        raise FormatError(
            f"bad PFM scale {scale}: must be a non-zero number (its sign is the byte order)",
            path=path,
        )
    if not (0 < width <= _MAX_SIDE and 0 < height <= _MAX_SIDE):
        raise FormatError(f"bad PFM size {width}x{height}", path=path)
    count = width * height * channels
    start = m.end()
    if len(data) - start < 4 * count:
        raise FormatError(
            f"truncated PFM: {width}x{height}x{channels} floats need {4 * count} bytes, the "
            f"file holds {len(data) - start}",
            path=path,
        )
    dtype = np.dtype("<f4" if scale < 0 else ">f4")
    values = np.frombuffer(data, dtype=dtype, count=count, offset=start)
    shape = (height, width) if channels == 1 else (height, width, 3)
    return np.ascontiguousarray(values.reshape(shape)[::-1]).astype(np.float32)


def read_pfm(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a PFM file (see :func:`parse_pfm`): float32, rows top-down, values as stored.

    Raises:
        FormatError: the file is missing, unreadable, truncated or not a PFM.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise FormatError(f"cannot read PFM file: {exc.strerror or exc}", path=path) from None
    return parse_pfm(data, path=path)


def encode_pfm(image: np.ndarray, *, little_endian: bool = True) -> bytes:
    """Encode an (h, w) or (h, w, 3) float image (rows top-down) as PFM bytes (scale 1).

    Raises:
        ValidationError: wrong rank, channel count or dtype, or an empty image.
    """
    arr = np.asarray(image)
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3) or arr.size == 0:
        raise ValidationError(f"`image` must have shape (h, w) or (h, w, 3), got {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValidationError(f"`image` must be numeric, got {arr.dtype}")
    magic = b"PF" if arr.ndim == 3 else b"Pf"
    h, w = arr.shape[:2]
    dtype = "<f4" if little_endian else ">f4"
    scale = b"-1.0" if little_endian else b"1.0"
    body = np.ascontiguousarray(arr[::-1], dtype=dtype).tobytes()
    return magic + b"\n" + f"{w} {h}".encode() + b"\n" + scale + b"\n" + body


def write_pfm(
    path: str | os.PathLike[str], image: np.ndarray, *, little_endian: bool = True
) -> None:
    """Write an (h, w) or (h, w, 3) float image (rows top-down) as PFM, atomically.

    Args:
        path: target file.
        image: values stored as float32 exactly (inf and NaN included).
        little_endian: byte order (negative scale in the header).
    """
    data = encode_pfm(image, little_endian=little_endian)
    with atomic_write(path, "wb") as fh:
        fh.write(data)


def read_disparity_pfm(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a disparity PFM: (h, w) float32 px with the file's +inf (and NaN) as NaN.

    Raises:
        FormatError: not a one-channel PFM, or a corrupt file.
    """
    d = read_pfm(path)
    if d.ndim != 2:
        raise FormatError("a disparity PFM must be one-channel ('Pf'), got 'PF' (RGB)", path=path)
    d = d.copy()
    d[~np.isfinite(d)] = np.nan
    return d


def write_disparity_pfm(path: str | os.PathLike[str], disparity: np.ndarray) -> None:
    """Write an (h, w) float disparity (px, NaN = invalid) as PFM with +inf for invalid.

    Raises:
        ValidationError: not an (h, w) float map.
    """
    d = np.asarray(disparity)
    if d.ndim != 2 or d.size == 0 or not np.issubdtype(d.dtype, np.floating):
        raise ValidationError(f"`disparity` must be a (h, w) float map, got {d.shape} {d.dtype}")
    out = d.astype(np.float32)
    out[~np.isfinite(out)] = np.inf
    write_pfm(path, out)
