"""``meshwright mesh delaunay|grid``: 2.5D Delaunay (with breaklines) and organised-grid meshing.

The commands parse options, call :func:`meshwright.surface.delaunay.delaunay_25d`,
:func:`meshwright.surface.breaklines.constrained_delaunay_25d` or
:func:`meshwright.surface.grid_mesh.organised_grid_mesh`, save the mesh with
:func:`meshwright.io.save` (atomic), print a short summary and write
``OUT-stem.metrics.json`` beside OUT. They hold no algorithm of their own.

``mesh grid`` reads organised inputs: a Cyberware/Stanford PLY with an ``element range_grid``
(:func:`meshwright.io.range_grid.read_range_grid`) or an organised PCD (HEIGHT > 1: its
``grid_shape`` and ``pixel_index``). Depth images are not read here: they need intrinsics and
a pose, which the RGB-D pipeline's depth-frame mesher has.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from meshwright.cli import common
from meshwright.cli.mesh_io import load_points, write_mesh_output
from meshwright.core import progress
from meshwright.core.errors import FormatError, ValidationError

_OUT_HELP = "Output mesh file (.ply, .obj, .glb); OUT-stem.metrics.json is written beside it."


def _vector(text: str | None, option: str) -> np.ndarray | None:
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValidationError(
            f"`{option}` must be 3 comma-separated numbers, got {text!r}"
        ) from None
    if len(values) != 3:
        raise ValidationError(f"`{option}` needs 3 comma-separated numbers, got {len(values)}")
    return np.array(values)


def _load_breaklines(path: Path) -> list[np.ndarray]:
    from meshwright.surface.breaklines import polylines_from_cloud

    cloud = load_points(path)
    if "track_id" not in cloud.attributes:
        raise FormatError("breaklines file has no polylines: give a 3D edge list (.edg)", path=path)
    return polylines_from_cloud(cloud)


def delaunay_command(
    src: Annotated[Path, typer.Argument(help="Input point cloud (or mesh: its vertices).")],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    plane: Annotated[
        str,
        typer.Option("--plane", help="Projection plane: 'fit' (PCA of the points) or 'xy'."),
    ] = "fit",
    max_edge: Annotated[
        float | None,
        typer.Option("--max-edge", help="Drop triangles with an edge longer than L (cloud unit)."),
    ] = None,
    max_normal_angle: Annotated[
        float | None,
        typer.Option(
            "--max-normal-angle",
            help="Drop triangles whose normal is more than DEG degrees from the plane normal.",
        ),
    ] = None,
    viewpoint: Annotated[
        str | None,
        typer.Option("--viewpoint", help="Sensor position 'x,y,z' (cloud unit)."),
    ] = None,
    max_view_angle: Annotated[
        float | None,
        typer.Option(
            "--max-view-angle",
            help="Drop triangles seen from --viewpoint more than DEG degrees off their normal.",
        ),
    ] = None,
    breaklines: Annotated[
        Path | None,
        typer.Option("--breaklines", help="3D edge list (.edg): polylines forced in as edges."),
    ] = None,
    clearance: Annotated[
        float,
        typer.Option(
            "--clearance", help="With --breaklines: drop points closer than this (cloud unit)."
        ),
    ] = 0.0,
) -> None:
    """2.5D Delaunay mesh of a cloud over a plane, with triangle filters and breaklines."""
    from meshwright.surface.breaklines import constrained_delaunay_25d
    from meshwright.surface.delaunay import delaunay_25d

    if plane not in ("fit", "xy"):
        raise ValidationError(f"`--plane` must be 'fit' or 'xy', got {plane!r}")
    eye = _vector(viewpoint, "--viewpoint")
    cloud = load_points(src)
    common.check_length(max_edge, "--max-edge", cloud.points, common.unit_of(cloud))
    common.check_length(clearance or None, "--clearance", cloud.points, common.unit_of(cloud))
    options: dict[str, Any] = {
        "plane": plane,
        "max_edge": max_edge,
        "max_normal_angle": max_normal_angle,
        "viewpoint": eye,
        "max_view_angle": max_view_angle,
    }
    if breaklines is not None:
        lines = _load_breaklines(breaklines)
        with progress.status("constrained Delaunay triangulation"):
            mesh = constrained_delaunay_25d(cloud, lines, clearance=clearance, **options)
    else:
        with progress.status("Delaunay triangulation"):
            mesh = delaunay_25d(cloud, **options)
    keys = (
        "n_points",
        "n_duplicate_points",
        "n_delaunay_triangles",
        "removed_degenerate",
        "removed_max_edge",
        "removed_normal_angle",
        "removed_view_angle",
        "n_breaklines",
        "n_segments",
        "removed_near_breakline",
        "plane_normal",
    )
    metrics: dict[str, Any] = {k: mesh.meta[k] for k in keys if k in mesh.meta}
    metrics.update(n_vertices=mesh.n_vertices, n_faces=mesh.n_faces, unit=cloud.unit)
    write_mesh_output(mesh, out, "delaunay", metrics)


def _read_grid(path: Path) -> tuple[np.ndarray, np.ndarray | None, str | None]:
    from meshwright.io._files import read_bytes
    from meshwright.io.range_grid import read_range_grid
    from meshwright.surface.grid_mesh import cloud_to_grid

    if path.suffix.lower() == ".ply":
        head = read_bytes(path)[:65536]
        end = head.find(b"end_header")
        if b"element range_grid" in (head if end < 0 else head[:end]):
            return read_range_grid(path), None, common.STATE.unit
    cloud = load_points(path)
    if "grid_shape" not in cloud.meta or "pixel_index" not in cloud.attributes:
        raise FormatError(
            "not an organised input: give a Cyberware PLY with a range_grid or an organised PCD "
            "(HEIGHT > 1); for unorganised clouds use `mesh delaunay`",
            path=path,
        )
    grid, colors = cloud_to_grid(cloud)
    return grid, colors, cloud.unit


def grid_command(
    src: Annotated[Path, typer.Argument(help="Organised input: range-grid PLY or organised PCD.")],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    max_edge: Annotated[
        float | None,
        typer.Option("--max-edge", help="Drop triangles with an edge longer than L (input unit)."),
    ] = None,
) -> None:
    """O(n) mesh of an organised grid: two triangles per 2 x 2 block of valid cells."""
    from meshwright.surface.grid_mesh import organised_grid_mesh

    grid, colors, unit = _read_grid(src)
    with progress.status("grid meshing"):
        mesh = organised_grid_mesh(grid, max_edge=max_edge, colors=colors, unit=unit)
    metrics: dict[str, Any] = {
        "grid_shape": list(mesh.meta["grid_shape"]),
        "n_valid_cells": mesh.meta["n_valid_cells"],
        "removed_long_edge": mesh.meta["removed_long_edge"],
        "n_vertices": mesh.n_vertices,
        "n_faces": mesh.n_faces,
        "unit": unit,
    }
    write_mesh_output(mesh, out, "grid_mesh", metrics)


def register(app: typer.Typer) -> None:
    """Add ``delaunay`` and ``grid`` to ``app`` (the ``mesh`` sub-app)."""
    common.command(app, "delaunay")(delaunay_command)
    common.command(app, "grid")(grid_command)
