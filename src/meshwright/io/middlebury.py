"""Middlebury multi-view ``*_par.txt`` camera files (Seitz et al. 2006).

Layout: the first line is the number of cameras, then one line per image::

    imgname.png k11 k12 k13 k21 k22 k23 k31 k32 k33 r11 r12 r13 r21 r22 r23 r31 r32 r33 t1 t2 t3

with the projection ``P = K [R | t]`` (world to image, OpenCV-style camera frame), which is
exactly :class:`~meshwright.core.camera.Camera`'s ``K``, ``R``, ``t``. The files carry no image
size: it is read from the image beside the file (Pillow reads only the header), or given
with ``image_size=``. Pixel coordinates are taken as they are (Middlebury puts the origin at
the top-left; whether at the pixel's corner or centre is not stated, a half-pixel question
left to the data). Rotations are accepted when orthonormal within 1e-4 and re-orthonormalised.

Hand-written: a one-line-per-camera text format.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.errors import FormatError, ValidationError
from meshwright.io._textlines import parse_int, parse_rows, read_text, split_lines
from meshwright.io.cameras import CameraList
from meshwright.io.trajectory import matrix_to_pose


def _image_size(folder: Path, name: str, path: object) -> tuple[int, int]:
    from PIL import Image, UnidentifiedImageError

    image = folder / name
    if not image.is_file():
        raise FormatError(
            f"cannot find the image {name} beside the file to learn its size; pass "
            "image_size=(width, height)",
            path=path,
        )
    try:
        with Image.open(image) as im:
            return int(im.size[0]), int(im.size[1])
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise FormatError(f"cannot read the size of {name}: {exc}", path=path) from None


def _check_size(image_size: object) -> tuple[int, int]:
    """``image_size`` as (width, height) positive ints, or ValidationError."""
    values: list[int] = []
    if isinstance(image_size, tuple | list) and len(image_size) == 2:
        for v in image_size:
            try:
                if isinstance(v, bool) or not float(v).is_integer() or v <= 0:
                    break
            except (TypeError, ValueError, OverflowError):
                break
            values.append(int(v))
    if len(values) != 2:
        raise ValidationError(
            f"`image_size` must be (width, height) positive integers, got {image_size!r}"
        )
    return values[0], values[1]


def read_middlebury_par(
    path: str | os.PathLike[str], *, image_size: tuple[int, int] | None = None
) -> CameraList:
    """Read a Middlebury ``_par.txt`` file.

    Args:
        path: the ``*_par.txt`` file.
        image_size: (width, height) in pixels for every camera; None (default) reads each
            image's size from the image file beside ``path``.

    Returns:
        CameraList of Camera (one per line, in file order): ``K`` (3, 3) px, ``R`` (3, 3),
        ``t`` (3,) in the data set's world unit (metres for the Middlebury sets), no
        distortion, ``name`` = image file name.

    Raises:
        FormatError: a bad count line, fewer lines than announced, a line that is not a name
            and 21 numbers, an invalid K or a non-rotation R (naming the line), a missing
            image when ``image_size`` is None.
    """
    if image_size is not None:
        image_size = _check_size(image_size)
    lines, _ = split_lines(read_text(path, what="Middlebury _par.txt"))
    if not lines:
        raise FormatError("is empty; expected a camera count line", path=path)
    count = parse_int(lines[0].text) if len(lines[0].text.split()) == 1 else None
    if count is None or count < 0:
        raise FormatError(
            f"line {lines[0].number} must hold the number of cameras, got {lines[0].text[:60]!r}",
            path=path,
        )
    body = lines[1:]
    if len(body) < count:
        raise FormatError(
            f"line {lines[0].number} promises {count} cameras but the file holds only "
            f"{len(body)} camera lines (truncated?)",
            path=path,
        )
    folder = Path(path).parent
    cameras = []
    for k, ln in enumerate(body[:count]):
        parts = ln.text.split()
        values, ok = parse_rows([parts[1:]], 21)
        if len(parts) != 22 or not ok[0] or not np.isfinite(values).all():
            raise FormatError(
                f"line {ln.number} (camera {k}) must be 'imgname k11..k33 r11..r33 t1 t2 t3' "
                f"(a name and 21 numbers), got {len(parts)} fields",
                path=path,
            )
        v = values[0]
        pose = np.eye(4)
        pose[:3, :3] = v[9:18].reshape(3, 3)
        pose[:3, 3] = v[18:21]
        rt = matrix_to_pose(pose, what=f"camera {k} (line {ln.number})", path=path)
        w, h = image_size if image_size is not None else _image_size(folder, parts[0], path)
        try:
            cameras.append(
                Camera(int(w), int(h), v[:9].reshape(3, 3), R=rt.R, t=rt.t, name=parts[0])
            )
        except ValidationError as exc:
            raise FormatError(f"line {ln.number} (camera {k}): {exc}", path=path) from None
    return CameraList(cameras, {"unit": None, "format": "middlebury"})
