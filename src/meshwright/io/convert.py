"""``convert_file(src, dst)``: read one format, write another, adapting the object if needed."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from meshwright.core.camera import Camera
from meshwright.core.errors import FormatError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io.registry import CAMERA_SUFFIXES, format_for, load, save

POINT_ONLY = {".xyz", ".pts", ".csv", ".txt", ".pcd", ".las", ".laz", ".cpts", ".edg", ".trj"}
MESH_ONLY = {".obj", ".glb"}
GEOMETRY = POINT_ONLY | MESH_ONLY | {".ply", ".off"}


def _is_cameras(obj: Any) -> bool:
    return isinstance(obj, list | tuple) and bool(obj) and all(isinstance(c, Camera) for c in obj)


def _what(obj: Any) -> str:
    if _is_cameras(obj):
        return f"{len(obj)} camera{'s' if len(obj) > 1 else ''}"
    kind = getattr(obj, "kind", None)
    if isinstance(kind, str):
        return f"an image ({kind})"
    if isinstance(obj, Mesh):
        return "a mesh"
    if isinstance(obj, PointCloud):
        return "a point cloud"
    return f"a {type(obj).__name__}"


def prepare_conversion(
    obj: Any, src: str | os.PathLike[str], dst: str | os.PathLike[str], *, texture: bool = True
) -> tuple[Any, list[str]]:
    """Adapt ``obj`` (read from ``src``) to the format of ``dst``; returns it and notes.

    A mesh written to a point-cloud format keeps its vertices (with colours and normals); a
    point cloud cannot become a mesh here (that needs a meshing step) and raises FormatError.
    ``texture=False`` drops a mesh's texture image (UVs are kept), as does a PLY target
    (which has no place for it; the note says so). Cameras go only to camera formats and
    geometry only to geometry formats.

    Raises:
        FormatError: a point cloud to a mesh-only format, cameras to a geometry format (or the
            reverse), an image to any format, or ``src`` and ``dst`` are one file.
    """
    notes: list[str] = []
    target = format_for(dst)
    if Path(src).resolve() == Path(dst).resolve():
        raise FormatError("input and output are the same file", path=dst)
    if _is_cameras(obj) and target not in CAMERA_SUFFIXES:
        raise FormatError(
            f"holds {_what(obj)}; write cameras to .json (meshwright), .open3d.json (Open3D) "
            f"or .yml / .xml (OpenCV), not {target}",
            path=src,
        )
    if target in GEOMETRY and not isinstance(obj, Mesh | PointCloud):
        raise FormatError(f"holds {_what(obj)}, not a point cloud or mesh for {target}", path=src)
    if target in CAMERA_SUFFIXES and not _is_cameras(obj):
        raise FormatError(f"holds {_what(obj)}, not cameras for {target}", path=src)
    if isinstance(obj, Mesh) and target in POINT_ONLY:
        notes.append(f"{target} holds points only: wrote the {obj.n_vertices} mesh vertices")
        obj = obj.to_pointcloud()
    elif isinstance(obj, PointCloud) and target in MESH_ONLY:
        raise FormatError(
            f"is a point cloud without faces; {target} needs a mesh (write .ply, .pcd, .xyz, "
            ".las instead, or mesh the cloud first)",
            path=src,
        )
    image = obj.texture if isinstance(obj, Mesh) else None
    if isinstance(obj, Mesh) and image is not None:
        if not texture:
            notes.append("texture image dropped (--no-texture); UVs kept")
            obj = obj.replace(texture=None)
        elif target == ".ply":
            h, w = image.shape[:2]
            notes.append(
                f"PLY has no place for a texture image: the {w}x{h} texture was dropped (the "
                "UVs are kept as face 'texcoord'); convert to .obj or .glb to keep it"
            )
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
