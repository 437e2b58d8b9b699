"""``meshwright mesh remesh IN --out OUT``: isotropic remeshing to raise triangle quality.

Parses options, calls :func:`meshwright.surface.remesh.isotropic_remesh`, saves with
:func:`meshwright.io.save` (atomic), prints a summary and writes ``metrics.json`` beside OUT.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from meshwright.core.errors import FormatError
from meshwright.core.mesh import Mesh


def remesh_command(
    src: Annotated[Path, typer.Argument(help="Input triangle mesh file.")],
    out: Annotated[
        Path,
        typer.Option(
            "--out", help="Output mesh file (suffix picks the format); metrics.json beside it."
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
) -> None:
    """Isotropic remeshing (pymeshlab): near-equilateral triangles, before/after reliability."""
    from meshwright.io import load, save
    from meshwright.report.metrics import write_metrics
    from meshwright.surface.remesh import isotropic_remesh

    mesh = load(src)
    if not isinstance(mesh, Mesh):
        raise FormatError(f"holds a {type(mesh).__name__}, not a triangle mesh", path=src)
    result = isotropic_remesh(
        mesh,
        target_edge=target_edge,
        iterations=iterations,
        feature_angle_deg=feature_angle,
        max_surface_distance=max_surface_distance,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    save(result.mesh, out)
    path = write_metrics({"remesh": result.to_metrics()}, out.parent / "metrics.json")
    unit = mesh.unit or "unit"
    typer.echo(
        f"remesh: {result.n_faces_before} -> {result.n_faces_after} faces, reliability "
        f"{result.reliability_before:.4f} -> {result.reliability_after:.4f}, deviation RMS "
        f"{result.deviation.rms:.4g} {unit}, max {result.deviation.hausdorff:.4g} {unit}"
    )
    typer.echo(f"wrote {out} and {path}")


def register(app: typer.Typer) -> None:
    """Add ``remesh`` to ``app`` (the ``mesh`` sub-app)."""
    app.command("remesh")(remesh_command)
