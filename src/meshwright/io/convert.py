"""``convert_file(src, dst)``: read one format, write another, adapting the object if needed."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from meshwright.core.errors import FormatError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io.registry import format_for, load, save

POINT_ONLY = {".xyz", ".pts", ".csv", ".txt", ".pcd", ".las", ".laz", ".cpts", ".edg", ".trj"}
MESH_ONLY = {".obj", ".glb"}


def prepare_conversion(
    obj: Any, src: str | os.PathLike[str], dst: str | os.PathLike[str], *, texture: bool = True
) -> tuple[Any, list[str]]:
    """Adapt ``obj`` (read from ``src``) to the format of ``dst``; returns it and notes.

    A mesh written to a point-cloud format keeps its vertices (with colours and normals); a
    point cloud cannot become a mesh here (that needs a meshing step) and raises FormatError.
    ``texture=False`` drops a mesh's texture image (UVs are kept).

    Raises:
        FormatError: a point cloud to a mesh-only format, or ``src`` and ``dst`` are one file.
    """
    notes: list[str] = []
    target = format_for(dst)
    if Path(src).resolve() == Path(dst).resolve():
        raise FormatError("input and output are the same file", path=dst)
    if isinstance(obj, Mesh) and target in POINT_ONLY:
        notes.append(f"{target} holds points only: wrote the {obj.n_vertices} mesh vertices")
        obj = obj.to_pointcloud()
    elif isinstance(obj, PointCloud) and target in MESH_ONLY:
        raise FormatError(
            f"is a point cloud without faces; {target} needs a mesh (write .ply, .pcd, .xyz, "
            ".las instead, or mesh the cloud first)",
            path=src,
        )
    if isinstance(obj, Mesh) and not texture and obj.texture is not None:
        notes.append("texture image dropped (--no-texture); UVs kept")
        obj = obj.replace(texture=None)
    return obj, notes


def convert_file(
    src: str | os.PathLike[str], dst: str | os.PathLike[str], **options: Any
) -> list[str]:
    """Convert ``src`` to ``dst`` (formats from the suffixes); returns notes for the user.

    See :func:`prepare_conversion` for how objects are adapted; ``options`` go to the writer.
    """
    obj = load(src)
    notes = [str(w) for w in getattr(obj, "meta", {}).get("warnings", [])]
    obj, more = prepare_conversion(obj, src, dst)
    save(obj, dst, **options)
    return notes + more
