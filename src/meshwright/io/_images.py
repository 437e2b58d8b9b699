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
