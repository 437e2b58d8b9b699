"""Inputs and outputs of the mesh commands (``meshwright mesh ...``, ``quality``): thin names
over :mod:`meshwright.cli.common`, which applies the input rules (notes, ``--strict``,
``--unit``) and writes ``OUT-stem.metrics.json`` beside the result."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from meshwright.cli import common
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud


def load_points(path: Path, *, face_normals: bool = False) -> PointCloud:
    """The point cloud in ``path``; a mesh gives its vertices (see :func:`common.load_points`)."""
    return common.load_points(path, face_normals=face_normals)


def load_mesh(path: Path) -> Mesh:
    """The triangle mesh in ``path``; FormatError for anything else or a mesh without faces."""
    return common.load_mesh(path)


def parse_floats(text: str, option: str, count: int | None = None) -> list[float]:
    """``"1,2.5,3"`` -> ``[1.0, 2.5, 3.0]``; ValidationError naming ``option`` otherwise."""
    return common.parse_floats(text, option, count)


def write_mesh_output(mesh: Mesh, out: Path, section: str, metrics: dict[str, Any]) -> Path:
    """Save ``mesh`` to ``out`` (atomic) and ``{section: metrics}`` to OUT's metrics file.

    Refuses a mesh without faces (nothing written). Returns the metrics path.
    """
    if mesh.n_faces == 0:
        from meshwright.core.errors import DegenerateGeometryError

        raise DegenerateGeometryError(
            f"the {section} result has no faces; nothing written to {out}"
        )
    common.save_output(mesh, out, what=f"{section} mesh")
    path = common.write_output_metrics(out, section, metrics, command_name=f"mesh {section}")
    typer.echo(f"wrote {out} ({mesh.n_vertices} vertices, {mesh.n_faces} faces) and {path}")
    return path
