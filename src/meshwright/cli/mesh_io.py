"""Inputs and outputs of the mesh commands: load a cloud or a mesh, parse number lists, write
the result mesh with its ``metrics.json``. Shared by ``meshwright mesh ...``, ``quality`` and
``nurbs``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud


def load_points(path: Path, *, face_normals: bool = False) -> PointCloud:
    """The point cloud in ``path``; a mesh gives its vertices.

    Args:
        path: any file meshwright reads.
        face_normals: for a mesh with faces, attach vertex normals computed from them.

    Raises:
        FormatError: the file holds something else (a camera file, ...).
    """
    from meshwright.io import load

    obj = load(path)
    if isinstance(obj, Mesh):
        cloud = obj.to_pointcloud()
        if face_normals:
            normals = obj.computed_vertex_normals() if obj.n_faces else obj.vertex_normals
            cloud = cloud.replace(normals=normals)
        return cloud
    if not isinstance(obj, PointCloud):
        raise FormatError(f"holds a {type(obj).__name__}, not a point cloud or mesh", path=path)
    return obj


def load_mesh(path: Path) -> Mesh:
    """The triangle mesh in ``path``; FormatError for anything else."""
    from meshwright.io import load

    obj = load(path)
    if not isinstance(obj, Mesh):
        raise FormatError(f"holds a {type(obj).__name__}, not a triangle mesh", path=path)
    return obj


def parse_floats(text: str, option: str, count: int | None = None) -> list[float]:
    """``"1,2.5,3"`` -> ``[1.0, 2.5, 3.0]``; ValidationError naming ``option`` otherwise."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValidationError(f"`{option}` must be comma-separated numbers, got {text!r}") from None
    if count is not None and len(values) != count:
        raise ValidationError(
            f"`{option}` needs {count} comma-separated numbers, got {len(values)}"
        )
    return values


def write_mesh_output(mesh: Mesh, out: Path, section: str, metrics: dict[str, Any]) -> None:
    """Save ``mesh`` to ``out`` (atomic) and ``{section: metrics}`` to metrics.json beside it."""
    from meshwright.io import save
    from meshwright.report.metrics import write_metrics

    out.parent.mkdir(parents=True, exist_ok=True)
    save(mesh, out)
    path = write_metrics({section: metrics}, out.parent / "metrics.json")
    typer.echo(f"wrote {out} ({mesh.n_vertices} vertices, {mesh.n_faces} faces) and {path}")
