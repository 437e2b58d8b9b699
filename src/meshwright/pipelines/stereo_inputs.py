"""Inputs of the stereo pipeline: the capture's folders, found and checked.

Layout (k = camera index, left to right): ``IMAGES/cam<k>.<ext>`` one image of the object per
camera; ``BOARDS/cam<k>_<id>.<ext>`` chessboard images, one board pose per ``<id>`` seen by
several cameras; an optional ``ground_truth.json`` (synthetic captures) in ``IMAGES`` or its
parent.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from meshwright.core.errors import FormatError, ValidationError
from meshwright.io._images import read_texture

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
_IMAGE_NAME = re.compile(r"^cam(\d+)$", re.IGNORECASE)
_BOARD_NAME = re.compile(r"^cam(\d+)_(.+)$", re.IGNORECASE)


@dataclass(frozen=True)
class StereoInputs:
    """Where the pipeline reads from (see the module docstring for the layout).

    Attributes:
        images: folder with ``cam<k>.<ext>``, one image per camera.
        boards: folder with ``cam<k>_<id>.<ext>`` chessboard images, or None with ``rig``.
        rig: a meshwright cameras file (cameras left to right), or None to calibrate.
        ground_truth: a synthetic capture's ``ground_truth.json``, or None.
    """

    images: Path
    boards: Path | None = None
    rig: Path | None = None
    ground_truth: Path | None = None

    @classmethod
    def discover(
        cls,
        images: str | Path,
        *,
        boards: str | Path | None = None,
        rig: str | Path | None = None,
    ) -> StereoInputs:
        """The inputs, with ``ground_truth.json`` picked up from ``images`` or its parent."""
        img = Path(images)
        gt = next(
            (
                p
                for p in (img / "ground_truth.json", img.parent / "ground_truth.json")
                if p.is_file()
            ),
            None,
        )
        return cls(
            img, None if boards is None else Path(boards), None if rig is None else Path(rig), gt
        )


def _image_files(folder: Path, what: str) -> list[Path]:
    if not folder.is_dir():
        raise FormatError(f"the {what} folder does not exist", path=folder)
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def find_camera_images(folder: str | Path) -> list[Path]:
    """The ``cam<k>.<ext>`` images of ``folder`` in camera order (k = 0, 1, ...).

    Raises:
        FormatError: missing folder, fewer than two cameras, a gap or a duplicate index.
    """
    root = Path(folder)
    found: dict[int, Path] = {}
    for p in _image_files(root, "images"):
        m = _IMAGE_NAME.match(p.stem)
        if m is None:
            continue
        k = int(m.group(1))
        if k in found:
            raise FormatError(f"two images for camera {k}: {found[k].name}, {p.name}", path=root)
        found[k] = p
    if len(found) < 2:
        raise FormatError(
            f"needs one image per camera named cam0.png, cam1.png, ... (at least 2), found "
            f"{len(found)}",
            path=root,
        )
    if sorted(found) != list(range(len(found))):
        raise FormatError(f"camera images must be numbered 0..n-1, got {sorted(found)}", path=root)
    return [found[k] for k in range(len(found))]


def find_board_pairs(folder: str | Path, left: int, right: int) -> tuple[list[Path], list[Path]]:
    """The board images ``cam<left>_<id>`` and ``cam<right>_<id>`` with the same ids, sorted.

    Raises:
        FormatError: missing folder, or fewer than 3 common board poses.
    """
    root = Path(folder)
    per_cam: dict[int, dict[str, Path]] = {}
    for p in _image_files(root, "boards"):
        m = _BOARD_NAME.match(p.stem)
        if m is not None:
            per_cam.setdefault(int(m.group(1)), {})[m.group(2)] = p
    a, b = per_cam.get(left, {}), per_cam.get(right, {})
    ids = sorted(set(a) & set(b))
    if len(ids) < 3:
        raise FormatError(
            f"needs at least 3 board poses seen by both cam{left} and cam{right} (files "
            f"cam{left}_<id>.png and cam{right}_<id>.png), found {len(ids)}",
            path=root,
        )
    return [a[i] for i in ids], [b[i] for i in ids]


def read_images(paths: list[Path]) -> list[np.ndarray]:
    """Read the camera images as (h, w, 3) uint8 RGB; all must have one size.

    Raises:
        FormatError: unreadable image. ValidationError: images of different sizes.
    """
    images = [read_texture(p) for p in paths]
    sizes = {img.shape[:2] for img in images}
    if len(sizes) > 1:
        listing = ", ".join(
            f"{p.name} {i.shape[1]}x{i.shape[0]}" for p, i in zip(paths, images, strict=True)
        )
        raise ValidationError(
            f"the camera images differ in size ({listing}); every camera of the rig must "
            "deliver images of one size"
        )
    return images
