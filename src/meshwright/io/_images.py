"""Texture images for the mesh formats (OBJ map_Kd, glTF images, PLY TextureFile), via Pillow.

Decoding turns any image Pillow reads into the ``(h, w, 3) uint8`` RGB array that
``Mesh.texture`` holds (row 0 at the top; alpha is dropped, grey is repeated into RGB); every
Pillow failure on a damaged image becomes a :class:`FormatError` naming the image file.
"""

from __future__ import annotations

import io
import os
import struct
import warnings
import zlib
from pathlib import Path

import numpy as np
from PIL import Image

from meshwright.core.errors import FormatError

# Pillow's own limit (~179 Mpx) warns below and raises above; a texture is never that large.
_MAX_PIXELS = 2**28


def decode_texture(data: bytes, *, path: str | os.PathLike[str] | None) -> np.ndarray:
    """Decode encoded image bytes (PNG, JPEG, ...) into a texture.

    Args:
        data: the encoded image file's bytes.
        path: the image's file name (or the container's), for error messages.

    Returns:
        (h, w, 3) uint8 RGB, row 0 at the top.

    Raises:
        FormatError: the bytes are not an image Pillow can decode, or it is damaged.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as img:
                if img.width * img.height > _MAX_PIXELS:
                    raise FormatError(
                        f"texture image is {img.width}x{img.height} pixels, too large",
                        path=path,
                    )
                img.load()
                rgb = img.convert("RGB")
    except FormatError:
        raise
    except (
        OSError,
        ValueError,
        SyntaxError,
        EOFError,
        struct.error,
        zlib.error,
        Image.DecompressionBombError,
        Image.DecompressionBombWarning,
    ) as exc:
        raise FormatError(f"cannot decode texture image: {exc}", path=path) from None
    arr = np.asarray(rgb, dtype=np.uint8)
    if arr.ndim != 3 or arr.shape[2] != 3 or min(arr.shape[:2]) == 0:
        raise FormatError(f"texture image has unusable shape {arr.shape}", path=path)
    return np.ascontiguousarray(arr)


def read_texture(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a texture image file into ``(h, w, 3) uint8`` RGB (see :func:`decode_texture`).

    Raises:
        FormatError: the file is missing, unreadable or not a decodable image.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise FormatError(f"cannot read texture image: {exc.strerror or exc}", path=path) from None
    return decode_texture(data, path=path)


def encode_png(texture: np.ndarray) -> bytes:
    """Encode a ``(h, w, 3) uint8`` texture as PNG bytes (lossless)."""
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(texture, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


#: Pixels of repeated edge around each texture in a merged atlas (so filtering does not bleed).
ATLAS_PAD = 2
#: Largest merged atlas, in pixels.
MAX_ATLAS_PIXELS = 2**28


def _pack(sizes: list[tuple[int, int]]) -> tuple[list[tuple[int, int]], int, int]:
    """Shelf packing of (width, height) boxes, tallest first, in rows about as wide as the
    square root of their total area; returns each box's (x, y) and the atlas size."""
    row_width = max(max(w for w, _ in sizes), int(np.ceil(np.sqrt(sum(w * h for w, h in sizes)))))
    order = sorted(range(len(sizes)), key=lambda i: -sizes[i][1])
    boxes: list[tuple[int, int]] = [(0, 0)] * len(sizes)
    x = y = shelf = width = 0
    for i in order:
        w, h = sizes[i]
        if x and x + w > row_width:
            x, y, shelf = 0, y + shelf, 0
        boxes[i] = (x, y)
        x += w
        shelf = max(shelf, h)
        width = max(width, x)
    return boxes, width, y + shelf


def texture_atlas(
    tiles: list[np.ndarray], face_tile: np.ndarray, uvs: np.ndarray, *, path: object = None
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Merge several textures into one atlas and map per-corner UVs into it.

    Hand-written (no maintained library packs given images and remaps UVs): shelf packing,
    each image padded by repeating its edge pixels; a triangle whose UVs lie in another repeat
    of its texture (beyond 0..1) moves back by whole periods, one spanning a texture edge is
    clamped (counted in the notes). Faces with ``face_tile`` -1 (no texture) map to a white
    tile.

    Args:
        tiles: (h, w, 3) uint8 images.
        face_tile: (m,) int, the image of each face, -1 for none.
        uvs: (m, 3, 2) per-corner uvs (v up) in each face's own image.
        path: for error messages.

    Returns:
        the atlas (H, W, 3) uint8, the uvs (m, 3, 2) in it, and notes for the user (the
        first one, "merged them into one WxH atlas ...", follows what the caller says was
        merged).

    Raises:
        FormatError: the atlas would exceed :data:`MAX_ATLAS_PIXELS`.
    """
    tiles = list(tiles)
    face_tile = np.asarray(face_tile, dtype=np.int64).copy()
    is_white = face_tile < 0
    if is_white.any():
        tiles.append(np.full((4, 4, 3), 255, np.uint8))
        face_tile[is_white] = len(tiles) - 1
    pad = ATLAS_PAD
    boxes, width, height = _pack([(t.shape[1] + 2 * pad, t.shape[0] + 2 * pad) for t in tiles])
    if width * height > MAX_ATLAS_PIXELS:
        raise FormatError(
            f"uses {len(tiles)} textures, too large to merge into one atlas ({width}x{height} "
            "pixels); read with load_texture=False",
            path=path,
        )
    atlas = np.zeros((height, width, 3), np.uint8)
    for tile, (x, y) in zip(tiles, boxes, strict=True):
        padded = np.pad(tile, ((pad, pad), (pad, pad), (0, 0)), mode="edge")
        atlas[y : y + padded.shape[0], x : x + padded.shape[1]] = padded
    corner = np.nan_to_num(np.asarray(uvs, dtype=np.float64), nan=0.5, posinf=1.0, neginf=0.0)
    corner[is_white] = 0.5  # the white tile's centre
    shift = np.floor(corner.min(axis=1, keepdims=True))
    corner = corner - shift
    outside = ~((corner >= -1e-6) & (corner <= 1 + 1e-6)).all(axis=(1, 2))
    corner = np.clip(corner, 0.0, 1.0)
    sizes = np.array([(t.shape[1], t.shape[0]) for t in tiles], dtype=np.float64)
    origin = np.array(boxes, dtype=np.float64) + pad
    w, h = sizes[face_tile][:, None, 0], sizes[face_tile][:, None, 1]
    x0, y0 = origin[face_tile][:, None, 0], origin[face_tile][:, None, 1]
    u = (x0 + corner[..., 0] * w) / width  # uv (v up) -> pixel in the tile -> uv in the atlas
    v = 1.0 - (y0 + (1.0 - corner[..., 1]) * h) / height
    out = np.stack([u, v], axis=-1)
    outside &= ~is_white
    notes = [f"merged them into one {width}x{height} atlas (UVs remapped into it)"]
    clamped = int(outside.sum())
    if clamped:
        notes.append(
            f"{clamped} triangles repeat their texture across its edge; their UVs were clamped "
            "into their atlas tile"
        )
    return atlas, out, notes
