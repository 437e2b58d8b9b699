"""Single images as measurements: disparity PFM, depth PNG/PGM/TIFF and other images.

``read_raster(path)`` reads what ``meshwright info`` summarises:

- ``.pfm`` one-channel: a **disparity** map in pixels (Middlebury's format), ``+inf`` / NaN
  = no disparity (NaN in memory); three-channel: a float **image**;
- a 16-bit single-channel PNG / PGM / TIFF: a **depth** image; the stored value is depth times
  ``depth_scale`` (default 1000 = millimetres, as Redwood, 7-Scenes and Open3D store it; TUM
  RGB-D stores 5000 per metre), 0 = no measurement. ``values`` holds metres; the note says
  which scale was assumed;
- any other image (8-bit grey or colour, float TIFF): an **image**, 0 = no value for a
  one-channel 8-bit image (Middlebury and Aloe ground-truth disparity pictures).

Decoding: :mod:`meshwright.io.pfm` and OpenCV (``imdecode`` with ``IMREAD_UNCHANGED``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core.errors import FormatError

__all__ = ["RasterImage", "read_raster"]

#: Depth values this large at 1000 per metre would be beyond 20 m: likely TUM's 5000 per metre.
_TUM_HINT = 20_000


@dataclass(frozen=True, eq=False)
class RasterImage:
    """One image read as a measurement.

    Attributes:
        values: (h, w) or (h, w, c) array: disparity in px (float32, NaN = none), depth in
            metres (float64, 0 = none), or the image's pixel values as stored.
        kind: ``"disparity"``, ``"depth"`` or ``"image"``.
        unit: unit of ``values`` (``"px"``, ``"m"``), or None for a plain image.
        scale: stored units per ``unit`` (a depth PNG's depth_scale), or None.
        stored_dtype: the pixel type in the file (``"uint16"``, ``"float32"``, ...).
        meta: ``format`` and ``warnings`` (notes for the user).
    """

    values: np.ndarray
    kind: str
    unit: str | None = None
    scale: float | None = None
    stored_dtype: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def width(self) -> int:
        return int(self.values.shape[1])

    @property
    def height(self) -> int:
        return int(self.values.shape[0])

    @property
    def channels(self) -> int:
        return 1 if self.values.ndim == 2 else int(self.values.shape[2])

    def valid_mask(self) -> np.ndarray:
        """(h, w) bool: pixels that hold a measurement (finite; > 0 for depth and for a
        one-channel 8/16-bit image, where 0 means none)."""
        v = self.values
        if v.ndim == 3:
            return np.asarray(np.isfinite(v).all(axis=2))
        ok = np.isfinite(v)
        if self.kind == "depth" or (self.kind == "image" and v.dtype.kind in "ui"):
            ok &= v > 0
        return np.asarray(ok)

    def replace(self, **changes: Any) -> RasterImage:
        from dataclasses import replace

        return replace(self, **changes)


def read_raster(path: str | os.PathLike[str], *, depth_scale: float = 1000.0) -> RasterImage:
    """Read a PFM, depth image or other image as a :class:`RasterImage` (module docstring).

    Args:
        path: the image file.
        depth_scale: stored units per metre of a 16-bit depth image (1000 = mm; TUM: 5000).

    Raises:
        FormatError: missing, unreadable or corrupt file, or not an image.
    """
    p = Path(path)
    if p.suffix.lower() == ".pfm":
        from meshwright.io.pfm import read_pfm

        data = read_pfm(p)
        if data.ndim == 2:
            disparity = data.copy()
            disparity[~np.isfinite(disparity)] = np.nan
            return RasterImage(disparity, "disparity", "px", None, "float32",
                               {"format": "pfm"})  # fmt: skip
        return RasterImage(data, "image", None, None, "float32", {"format": "pfm"})
    from meshwright.io.depth import _decode

    image = _decode(p)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    fmt = p.suffix.lower().lstrip(".")
    if image.ndim == 2 and image.dtype == np.uint16:
        notes = [
            f"read as a depth image at {depth_scale:g} stored units per metre "
            f"({'millimetres' if depth_scale == 1000 else 'as given'}); 0 = no measurement"
        ]
        top = int(image.max()) if image.size else 0
        if depth_scale == 1000 and top > _TUM_HINT:
            notes.append(
                f"values reach {top} ({top / 1000:g} m at 1000 per metre): if this is TUM "
                f"RGB-D data its scale is 5000 per metre ({top / 5000:g} m)"
            )
        depth = image.astype(np.float64) / float(depth_scale)
        return RasterImage(depth, "depth", "m", float(depth_scale), "uint16",
                           {"format": fmt, "warnings": notes})  # fmt: skip
    if image.ndim == 3 and image.shape[2] in (3, 4):
        import cv2

        code = cv2.COLOR_BGRA2RGBA if image.shape[2] == 4 else cv2.COLOR_BGR2RGB
        image = np.asarray(cv2.cvtColor(image, code))
    if image.ndim not in (2, 3):
        raise FormatError(f"has an unusable image shape {image.shape}", path=path)
    return RasterImage(image, "image", None, None, str(image.dtype), {"format": fmt})
