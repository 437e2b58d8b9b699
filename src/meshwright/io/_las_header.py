"""Pre-flight check of a LAS/LAZ file's structure against its size, before laspy reads it.

laspy and the lazrs backend trust the counts a file declares: a corrupt number of VLRs makes
laspy loop millions of times, a corrupt extended-VLR length or LAZ layer size makes them
allocate gigabytes (seconds to minutes, or MemoryError) before failing. This module reads the
few fixed-layout fields involved and refuses a file whose counts cannot fit in it:

- the public header (LAS 1.0-1.4): header size, offset to point data, number of VLRs and
  extended VLRs, point count and record length; uncompressed point data must fit the file;
- each extended VLR's record length;
- for LAZ: the LASzip VLR (compressor, chunk size, items) and, for the layered compressor of
  point formats 6-10, every chunk's layer sizes (the chunk is: the raw first point, a u32
  point count, one u32 byte count per layer, the layers); pointwise-compressed data holds no
  sizes to check, so a corrupt LAZ may only promise up to :data:`MAX_LAZ_RATIO` times its
  compressed size in raw points.

Hand-written from the LAS 1.4 (R15) specification and the LASzip format (as laz-rs reads it);
no library offers a bounded validation.
"""

from __future__ import annotations

import os
import struct
from typing import BinaryIO

from meshwright.core.errors import FormatError

#: Largest accepted ratio of raw point bytes to compressed bytes (LASzip reaches 5-15x).
MAX_LAZ_RATIO = 200
VLR_HEADER_BYTES = 54
EVLR_HEADER_BYTES = 60
LASZIP_USER_ID = b"laszip encoded"
LASZIP_RECORD_ID = 22204
LAYERED_COMPRESSOR = 3
#: LASzip item type -> number of layers in the layered (v3/v4) compressor; BYTE14 has one
#: layer per byte.
LAYERS = {10: 9, 11: 1, 12: 2, 13: 1}
BYTE14 = 14


def check_las_structure(path: str | os.PathLike[str]) -> None:
    """Raise FormatError if the file's declared counts cannot fit in the file.

    Args:
        path: a ``.las`` or ``.laz`` file.

    Raises:
        FormatError: no LASF signature, unknown version, or a count, offset or length that
            points past the end of the file.
    """
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            _check(fh, size, path)
    except OSError as exc:
        raise FormatError(f"cannot read the file: {exc.strerror or exc}", path=path) from None


def _check(fh: BinaryIO, size: int, path: object) -> None:
    head = fh.read(375)
    if len(head) < 227 or head[:4] != b"LASF":
        raise FormatError("is not a LAS/LAZ file (no 'LASF' header)", path=path)
    major, minor = head[24], head[25]
    if major != 1 or minor > 4:
        raise FormatError(f"has LAS version {major}.{minor}; expected 1.0 to 1.4", path=path)
    header_size, offset, n_vlrs = struct.unpack_from("<HII", head, 94)
    fmt, record_len, n_points = struct.unpack_from("<BHI", head, 104)
    if not 227 <= header_size <= min(offset, size):
        raise FormatError(
            f"corrupt header: header size {header_size}, point data at byte {offset}, "
            f"file size {size}",
            path=path,
        )
    if n_vlrs * VLR_HEADER_BYTES > offset - header_size:
        raise FormatError(
            f"corrupt header: {n_vlrs} VLRs cannot fit in the {offset - header_size} bytes "
            "before the point data",
            path=path,
        )
    if minor >= 4 and len(head) >= 255:
        start_evlr, n_evlrs, n_points_64 = struct.unpack_from("<QIQ", head, 235)
        if n_evlrs:
            _check_evlrs(fh, start_evlr, n_evlrs, size, path)
        if n_points == 0:
            n_points = n_points_64
    if record_len == 0 and n_points:
        raise FormatError("corrupt header: point record length 0", path=path)
    need = n_points * record_len
    available = size - offset
    if not fmt & 0xC0:
        if need > available:
            raise FormatError(
                f"header promises {n_points} points of {record_len} bytes but the file holds "
                f"only {available} bytes of point data (truncated?)",
                path=path,
            )
        return
    if need > MAX_LAZ_RATIO * max(available, 1) + 2**20:
        raise FormatError(
            f"header promises {n_points} points ({need} bytes) but only {available} "
            "compressed bytes follow: corrupt or truncated LAZ",
            path=path,
        )
    laszip = _laszip_vlr(fh, header_size, n_vlrs, offset, path)
    if laszip is not None and n_points:
        _check_layered_chunks(fh, laszip, offset, n_points, size, path)


def _check_evlrs(fh: BinaryIO, start: int, count: int, size: int, path: object) -> None:
    if start > size or count * EVLR_HEADER_BYTES > size - start:
        raise FormatError(
            f"corrupt header: {count} extended VLRs at byte {start} of a {size}-byte file",
            path=path,
        )
    pos = start
    for k in range(count):
        fh.seek(pos)
        head = fh.read(EVLR_HEADER_BYTES)
        if len(head) < EVLR_HEADER_BYTES:
            raise FormatError(f"extended VLR {k} at byte {pos} is truncated", path=path)
        (length,) = struct.unpack_from("<Q", head, 20)
        pos += EVLR_HEADER_BYTES + length
        if pos > size:
            raise FormatError(
                f"extended VLR {k} claims {length} bytes, past the end of the file", path=path
            )


def _laszip_vlr(fh: BinaryIO, start: int, count: int, end: int, path: object) -> bytes | None:
    """The LASzip VLR's record data, or None (laspy then reports the missing VLR)."""
    pos = start
    for _ in range(count):
        fh.seek(pos)
        head = fh.read(VLR_HEADER_BYTES)
        if len(head) < VLR_HEADER_BYTES:
            raise FormatError(f"VLR at byte {pos} is truncated", path=path)
        user = head[2:18].split(b"\0")[0]
        record_id, length = struct.unpack_from("<HH", head, 18)
        if pos + VLR_HEADER_BYTES + length > end:
            raise FormatError(f"VLR at byte {pos} runs into the point data", path=path)
        if user == LASZIP_USER_ID and record_id == LASZIP_RECORD_ID:
            return fh.read(length)
        pos += VLR_HEADER_BYTES + length
    return None


def _check_layered_chunks(
    fh: BinaryIO, vlr: bytes, offset: int, n_points: int, size: int, path: object
) -> None:
    if len(vlr) < 34:
        raise FormatError("corrupt LASzip VLR (shorter than 34 bytes)", path=path)
    compressor = struct.unpack_from("<H", vlr, 0)[0]
    (chunk_size,) = struct.unpack_from("<I", vlr, 12)
    (n_items,) = struct.unpack_from("<H", vlr, 32)
    if len(vlr) < 34 + 6 * n_items:
        raise FormatError(f"corrupt LASzip VLR: {n_items} items do not fit", path=path)
    if compressor != LAYERED_COMPRESSOR:
        return
    first_point = 0
    n_layers = 0
    for k in range(n_items):
        item_type, item_size, _ = struct.unpack_from("<HHH", vlr, 34 + 6 * k)
        first_point += item_size
        n_layers += item_size if item_type == BYTE14 else LAYERS.get(item_type, 0)
    fh.seek(offset)
    raw = fh.read(8)
    if len(raw) < 8:
        raise FormatError("LAZ point data is truncated (no chunk table offset)", path=path)
    (table,) = struct.unpack_from("<q", raw)
    end = table if offset < table <= size else size
    pos, seen = offset + 8, 0
    fixed = chunk_size not in (0, 0xFFFFFFFF)
    while seen < n_points and pos < end:
        fh.seek(pos + first_point)
        head = fh.read(4 + 4 * n_layers)
        if len(head) < 4 + 4 * n_layers:
            raise FormatError(f"LAZ chunk at byte {pos} is truncated", path=path)
        count = struct.unpack_from("<I", head)[0]
        layers = sum(struct.unpack_from(f"<{n_layers}I", head, 4))
        pos += first_point + len(head) + layers
        if pos > end:
            raise FormatError(
                f"LAZ chunk ends at byte {pos}, past the end of its data ({end}): corrupt "
                "layer sizes",
                path=path,
            )
        seen += chunk_size if fixed else max(count, 1)
