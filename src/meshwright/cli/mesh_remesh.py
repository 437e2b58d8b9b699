"""``meshwright mesh remesh IN --out OUT``: isotropic remeshing to raise triangle quality.

Parses options, calls :func:`meshwright.surface.remesh.isotropic_remesh`, saves with
:func:`meshwright.io.save` (atomic), prints a summary and writes ``OUT-stem.metrics.json``
beside OUT.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from meshwright.cli import common
from meshwright.core import progress
from meshwright.core.errors import DegenerateGeometryError, ValidationError


def remesh_command(
    src: Annotated[Path, typer.Argument(help="Input triangle mesh file.")],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help="Output mesh file (suffix picks the format); OUT-stem.metrics.json beside it.",
        ),
    ],
    target_edge: Annotated[
        float | None,
        typer.Option(
            "--target-edge",
            help="Target edge length in the mesh's unit (default: the input's mean edge).",
        ),
    ] = None,
    iterations: Annotated[int, typer.Option("--iterations", min=1, help="Remeshing passes.")] = 10,
    feature_angle: Annotated[
        float,
        typer.Option(
            "--feature-angle",
            min=0.0,
            max=180.0,
            help="Edges with a dihedral angle above this (degrees) are kept as creases.",
        ),
    ] = 30.0,
    max_surface_distance: Annotated[
        float | None,
        typer.Option(
            "--max-surface-distance",
            help="Largest allowed distance from the input surface, mesh unit "
            "(default 1 % of the bounding-box diagonal).",
        ),
    ] = None,
    max_faces: Annotated[
        int,
        typer.Option(
            "--max-faces",
            min=1,
            help="Refuse, before any work, a target edge whose output would have more faces "
            "than this (estimated as surface area / (sqrt(3)/4 edge²); ~45 us and ~700 B per "
            "face); the memory budget (--memory) limits too.",
        ),
    ] = 5_000_000,
) -> None:
    """Isotropic remeshing (pymeshlab): near-equilateral triangles, before/after reliability."""
    from meshwright.surface.remesh import check_remesh_size, isotropic_remesh, mean_edge_length
    from meshwright.surface.topology import require_edit_mesh

    mesh = common.load_mesh(src)
    unit = common.unit_of(mesh)
    try:
        require_edit_mesh(mesh.faces, operation="isotropic remeshing")
    except DegenerateGeometryError as exc:
        raise DegenerateGeometryError(
            f"{exc}; `meshwright mesh repair {src} --out FIXED.ply` does that"
        ) from None
    if target_edge is not None and not (target_edge > 0 and math.isfinite(target_edge)):
        raise ValidationError(f"`--target-edge` must be a finite length > 0, got {target_edge!r}")
    check_remesh_size(
        mesh,
        mean_edge_length(mesh) if target_edge is None else target_edge,
        max_faces=max_faces,
        option="--target-edge",
        limit_option="--max-faces",
    )
    with progress.status("isotropic remeshing"):
        result = isotropic_remesh(
            mesh,
            target_edge=target_edge,
            iterations=iterations,
            feature_angle_deg=feature_angle,
            max_surface_distance=max_surface_distance,
            max_faces=max_faces,
        )
    common.save_output(result.mesh, out, what="remeshed mesh")
    path = common.write_output_metrics(
        out, "remesh", result.to_metrics(), command_name="mesh remesh"
    )
    typer.echo(
        f"remesh: {result.n_faces_before} -> {result.n_faces_after} faces, reliability "
        f"{result.reliability_before:.4f} -> {result.reliability_after:.4f}"
    )
    typer.echo("  deviation " + result.deviation.summary(unit, mesh="new mesh", reference="input"))
    typer.echo(f"wrote {out} and {path}")


def register(app: typer.Typer) -> None:
    """Add ``remesh`` to ``app`` (the ``mesh`` sub-app)."""
    common.command(app, "remesh")(remesh_command)
