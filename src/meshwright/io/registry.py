"""``load(path)`` / ``save(obj, path)``: dispatch on the file name to the format modules.

Each entry maps a file-name suffix (matched case-insensitively, longest first, so
``_par.txt`` wins over ``.txt`` and ``.open3d.json`` over ``.json``) to ``(module, reader,
writer)``; modules are imported lazily so ``import meshwright.io`` stays cheap. Where one
suffix covers several layouts the reader tells them apart by content: a ``.json`` camera file
may be meshwright's, Open3D's or OpenCV's; a ``.png`` a 16-bit depth image or another image.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from meshwright.core.errors import FormatError, UnsupportedFormatError

# suffix -> (module, reader function or None, writer function or None)
FORMATS: dict[str, tuple[str, str | None, str | None]] = {
    ".ply": ("meshwright.io.ply", "read_ply", "write_ply"),
    ".obj": ("meshwright.io.obj", "read_obj", "write_obj"),
    ".glb": ("meshwright.io.gltf", "read_glb", "write_glb"),
    ".off": ("meshwright.io.off", "read_off", "write_off"),
    ".gltf": ("meshwright.io.gltf", "read_glb", None),
    ".pcd": ("meshwright.io.pcd", "read_pcd", "write_pcd"),
    ".xyz": ("meshwright.io.xyz", "read_xyz", "write_xyz"),
    ".pts": ("meshwright.io.xyz", "read_xyz", "write_xyz"),
    ".csv": ("meshwright.io.xyz", "read_xyz", "write_xyz"),
    ".txt": ("meshwright.io.xyz", "read_xyz", "write_xyz"),
    ".las": ("meshwright.io.las", "read_las", "write_las"),
    ".laz": ("meshwright.io.las", "read_las", "write_las"),
    ".cpts": ("meshwright.io.seedlists", "read_colored_points", "write_colored_points"),
    ".edg": ("meshwright.io.seedlists", "read_edges", "write_edges"),
    ".trj": ("meshwright.io.seedlists", "read_trajectories", "write_trajectories"),
    ".log": ("meshwright.io.trajectory", "read_redwood_log", "write_redwood_log"),
    ".tum": ("meshwright.io.trajectory", "read_tum", "write_tum"),
    "_par.txt": ("meshwright.io.middlebury", "read_middlebury_par", None),
    # camera files: JSON layouts are told apart by content (meshwright, Open3D, OpenCV)
    ".json": ("meshwright.io.camera_files", "read_camera_json", "write_cameras"),
    ".open3d.json": ("meshwright.io.camera_files", "read_camera_json", "write_open3d_cameras"),
    ".yml": ("meshwright.io.camera_files", "read_opencv_cameras", "write_opencv_cameras"),
    ".yaml": ("meshwright.io.camera_files", "read_opencv_cameras", "write_opencv_cameras"),
    ".xml": ("meshwright.io.camera_files", "read_opencv_cameras", "write_opencv_cameras"),
    # images as measurements: disparity PFM, 16-bit depth images, other images (read only)
    ".pfm": ("meshwright.io.raster", "read_raster", None),
    ".png": ("meshwright.io.raster", "read_raster", None),
    ".pgm": ("meshwright.io.raster", "read_raster", None),
    ".tif": ("meshwright.io.raster", "read_raster", None),
    ".tiff": ("meshwright.io.raster", "read_raster", None),
    ".jpg": ("meshwright.io.raster", "read_raster", None),
    ".jpeg": ("meshwright.io.raster", "read_raster", None),
}

#: Suffixes whose files hold cameras (``list[Camera]``), not geometry.
CAMERA_SUFFIXES = frozenset({".json", ".open3d.json", ".yml", ".yaml", ".xml", "_par.txt"})


def _entry(path: str | os.PathLike[str]) -> tuple[str, tuple[str, str | None, str | None]]:
    name = Path(path).name.lower()
    for suffix in sorted(FORMATS, key=len, reverse=True):
        if name.endswith(suffix):
            return suffix, FORMATS[suffix]
    known = ", ".join(sorted(FORMATS))
    raise UnsupportedFormatError(f"unknown file type; meshwright reads {known}", path=path)


def _function(module: str, name: str) -> Callable[..., Any]:
    return getattr(importlib.import_module(module), name)


def load(path: str | os.PathLike[str], **options: Any) -> Any:
    """Read any supported file; the type returned depends on the format.

    Returns ``PointCloud`` or ``Mesh`` for geometry, ``list[Camera]`` (a ``CameraList``) for
    camera files (meshwright / Open3D JSON, OpenCV YAML / XML, Middlebury ``_par.txt``), a
    ``Trajectory`` for ``.log`` / ``.tum`` files, a ``RasterImage`` for ``.pfm`` and images.

    Raises:
        UnsupportedFormatError: unknown suffix. FormatError: missing, corrupt or truncated file.
    """
    suffix, (module, reader, _) = _entry(path)
    if reader is None:
        raise UnsupportedFormatError(f"meshwright cannot read {suffix} files", path=path)
    p = Path(path)
    if not p.exists():
        raise FormatError("no such file", path=path)
    if p.is_dir():
        raise FormatError("is a folder, not a file", path=path)
    return _function(module, reader)(p, **options)


def save(obj: Any, path: str | os.PathLike[str], **options: Any) -> None:
    """Write ``obj`` to ``path`` atomically, in the format its suffix names."""
    suffix, (module, _, writer) = _entry(path)
    if writer is None:
        raise UnsupportedFormatError(f"meshwright cannot write {suffix} files", path=path)
    _function(module, writer)(obj, Path(path), **options)


def format_for(path: str | os.PathLike[str]) -> str:
    """The suffix under which ``path`` is dispatched (e.g. ``".ply"``)."""
    return _entry(path)[0]
