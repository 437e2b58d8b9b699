"""``meshwright mesh resample|adaptive|nodal``: regular, adaptive and nodal grid meshes.

The commands parse options, call :func:`meshwright.surface.resample.resample_mesh`,
:func:`meshwright.surface.adaptive.adaptive_mesh` and
:func:`meshwright.surface.nodal.nodal_grid_mesh`, save the mesh with :func:`meshwright.io.save`
(atomic), print a short summary and write ``OUT-stem.metrics.json`` beside OUT. No algorithm here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from meshwright.cli import common
from meshwright.cli.mesh_io import load_points, write_mesh_output
from meshwright.core import progress
from meshwright.core.errors import ValidationError

_IN_HELP = "Input point cloud (or mesh: its vertices are used); any format meshwright reads."
_OUT_HELP = "Output mesh file (.ply, .obj, .glb); OUT-stem.metrics.json is written beside it."
_PLANE_HELP = "Projection plane: 'fit' (least-squares plane), 'xy', or a normal 'nx,ny,nz'."


def _plane(text: str) -> str | list[float]:
    if text in ("fit", "xy"):
        return text
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValidationError(
            f"`--plane` must be 'fit', 'xy' or a normal 'nx,ny,nz', got {text!r}"
        ) from None
    if len(values) != 3:
        raise ValidationError(f"`--plane` normal needs 3 comma-separated numbers, got {text!r}")
    return values


def resample_command(
    src: Annotated[Path, typer.Argument(help=_IN_HELP)],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    spacing: Annotated[
        float, typer.Option("--spacing", help="Grid spacing in the plane, cloud unit.")
    ],
    deviation: Annotated[
        float | None,
        typer.Option(
            "--deviation",
            help="Noise threshold, cloud unit: points farther than this from the mesh are "
            "rejected and the mesh rebuilt.",
        ),
    ] = None,
    radius: Annotated[
        float | None,
        typer.Option(
            "--radius",
            help="Neighbourhood radius of a node's fit, cloud unit (default: the spacing).",
        ),
    ] = None,
    plane: Annotated[str, typer.Option("--plane", help=_PLANE_HELP)] = "fit",
) -> None:
    """Regular resampling mesh with noise reduction (local quadric fit, outliers rejected)."""
    from meshwright.surface.resample import resample_mesh

    cloud = load_points(src)
    unit = common.unit_of(cloud)
    common.check_grid_spacing(spacing, "--spacing", cloud.points, unit)
    common.check_length(deviation, "--deviation", cloud.points, unit)
    common.check_length(radius, "--radius", cloud.points, unit)
    with progress.status("resampling mesh"):
        mesh, stats = resample_mesh(
            cloud, spacing=spacing, deviation=deviation, radius=radius, plane=_plane(plane)
        )
    typer.echo(
        f"resample: {stats.n_nodes} nodes, {stats.n_faces} faces, "
        f"{stats.n_rejected} of {stats.n_points} points rejected, "
        f"deviation RMS {common.length_text(stats.deviation_rms, common.unit_of(cloud))}"
    )
    write_mesh_output(mesh, out, "resample", {**stats.as_metrics(), "plane": plane})


def adaptive_command(
    src: Annotated[Path, typer.Argument(help=_IN_HELP)],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    max_deviation: Annotated[
        float,
        typer.Option("--max-deviation", help="Deviation error threshold, cloud unit."),
    ],
    initial_spacing: Annotated[
        float | None,
        typer.Option(
            "--initial-spacing",
            help="Spacing of the rough regular mesh, cloud unit (default: extent / 16).",
        ),
    ] = None,
    max_iterations: Annotated[
        int, typer.Option("--max-iterations", min=0, help="Most refinement passes.")
    ] = 30,
    plane: Annotated[str, typer.Option("--plane", help=_PLANE_HELP)] = "fit",
) -> None:
    """Two-step adaptive mesh: rough regular mesh, refined where the deviation is too large."""
    from meshwright.surface.adaptive import adaptive_mesh

    cloud = load_points(src)
    if not (max_deviation > 0 and max_deviation < float("inf")):
        raise ValidationError(f"`--max-deviation` must be a finite length > 0, got {max_deviation}")
    common.check_length(max_deviation, "--max-deviation", cloud.points, common.unit_of(cloud))
    common.check_grid_spacing(
        initial_spacing, "--initial-spacing", cloud.points, common.unit_of(cloud)
    )
    with progress.status("adaptive meshing"):
        mesh, stats = adaptive_mesh(
            cloud,
            max_deviation=max_deviation,
            initial_spacing=initial_spacing,
            max_iterations=max_iterations,
            plane=_plane(plane),
        )
    state = "converged" if stats.converged else "NOT converged"
    unit = common.unit_of(cloud)
    passes = len(stats.iterations) - 1
    typer.echo(
        f"adaptive: {stats.n_rough_faces} rough -> {stats.n_faces} faces in {passes} passes, "
        f"max deviation {common.length_text(stats.max_deviation, unit)} ({state})"
    )
    if not stats.converged:
        common.check_failed(
            f"adaptive meshing did not reach --max-deviation "
            f"{common.length_text(max_deviation, unit)}: max deviation "
            f"{common.length_text(stats.max_deviation, unit)} after {passes} refinement passes "
            f"(at most {max_iterations}; refinement stops when no triangle can be split "
            "further); raise --max-deviation or give denser data"
        )
    write_mesh_output(mesh, out, "adaptive", {**stats.as_metrics(), "plane": plane})


def nodal_command(
    src: Annotated[Path, typer.Argument(help=_IN_HELP)],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    spacing: Annotated[
        float,
        typer.Option("--spacing", help="Side t of the equilateral grid triangles, cloud unit."),
    ],
    plane: Annotated[str, typer.Option("--plane", help=_PLANE_HELP)] = "xy",
    depth: Annotated[
        str,
        typer.Option(
            "--depth",
            help="'point': vertices are the selected points (laser-scanner method); 'fit': "
            "their height from a local quadric through the points within spacing / 2 (less noise).",
        ),
    ] = "point",
) -> None:
    """Nodal grid mesh: equilateral grid, nodal points moved onto the data (criteria A/B/C)."""
    from meshwright.surface.nodal import nodal_grid_mesh

    cloud = load_points(src)
    common.check_grid_spacing(spacing, "--spacing", cloud.points, common.unit_of(cloud))
    with progress.status("nodal grid meshing"):
        mesh, stats = nodal_grid_mesh(cloud, spacing=spacing, plane=_plane(plane), depth=depth)
    typer.echo(
        f"nodal: {stats.n_nodes} nodes of {stats.n_grid_nodes}, {stats.n_faces} faces, "
        f"RMS {stats.rms:.4g} {cloud.unit or ''}".rstrip()
    )
    write_mesh_output(mesh, out, "nodal", {**stats.as_metrics(), "plane": plane, "depth": depth})


def register(app: typer.Typer) -> None:
    """Add ``resample``, ``adaptive`` and ``nodal`` to ``app`` (the ``mesh`` sub-app)."""
    common.command(app, "resample")(resample_command)
    common.command(app, "adaptive")(adaptive_command)
    common.command(app, "nodal")(nodal_command)
