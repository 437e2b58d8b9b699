"""``meshwright mesh fill-holes|despike|smooth|decimate IN --out OUT``: surface editing.

The commands parse options, call :mod:`meshwright.surface.holes`,
:mod:`meshwright.surface.spikes`, :mod:`meshwright.surface.smoothing` and
:mod:`meshwright.surface.decimate`, save the result with :func:`meshwright.io.save` (atomic),
print a short summary and write ``OUT-stem.metrics.json`` beside OUT. They hold no algorithm
of their own.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from meshwright.cli import common
from meshwright.cli.mesh_io import load_mesh, write_mesh_output
from meshwright.core import progress
from meshwright.core.errors import ValidationError

_IN_HELP = "Input triangle mesh file (PLY, OBJ, glTF, ...)."
_OUT_HELP = (
    "Output mesh file (suffix picks the format); OUT-stem.metrics.json is written beside it."
)


def fill_holes_command(
    src: Annotated[Path, typer.Argument(help=_IN_HELP)],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    max_hole_edges: Annotated[
        int | None,
        typer.Option("--max-hole-edges", min=3, help="Fill only holes with at most N edges."),
    ] = None,
    max_hole_diameter: Annotated[
        float | None,
        typer.Option(
            "--max-hole-diameter", help="Fill only holes at most this wide, in the mesh's unit."
        ),
    ] = None,
    fill_border: Annotated[
        bool,
        typer.Option(
            "--fill-border",
            help="Also fill the longest loop of each part when it spans at least half the "
            "part (by default taken as an open scan's outer border and left open).",
        ),
    ] = False,
) -> None:
    """Close holes up to a size (fitted, faired patches) and report the holes left open."""
    from meshwright.surface.holes import fill_holes

    mesh = load_mesh(src)
    common.check_length(
        max_hole_diameter, "--max-hole-diameter", mesh.vertices, common.unit_of(mesh)
    )
    with progress.status("filling holes"):
        result, report = fill_holes(
            mesh,
            max_hole_edges=max_hole_edges,
            max_hole_diameter=max_hole_diameter,
            keep_outer_border=not fill_border,
        )
    typer.echo(
        f"fill-holes: {report.n_found} holes found, {report.n_filled} filled, "
        f"{report.n_left} left open ({report.n_borders} outer borders kept)"
    )
    for hole in report.holes:
        if not hole.filled and not hole.is_border:
            typer.echo(
                f"  left open: {hole.n_edges} edges, diameter {hole.diameter:.6g}: {hole.reason}"
            )
    write_mesh_output(
        result,
        out,
        "fill_holes",
        {
            "unit": mesh.unit,
            "max_hole_edges": max_hole_edges,
            "max_hole_diameter": max_hole_diameter,
            "input_vertices": mesh.n_vertices,
            "input_faces": mesh.n_faces,
            "output_vertices": result.n_vertices,
            "output_faces": result.n_faces,
            **report.to_dict(),
        },
    )


def despike_command(
    src: Annotated[Path, typer.Argument(help=_IN_HELP)],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    threshold: Annotated[
        float | None,
        typer.Option(
            "--threshold",
            help="Spike score |offset| / local edge length above which a vertex is moved back "
            "(dimensionless; default: robust median + 8 MAD, at least 0.5).",
        ),
    ] = None,
    iterations: Annotated[
        int, typer.Option("--iterations", min=1, help="Detection passes at most.")
    ] = 5,
) -> None:
    """Move spike vertices back onto the plane of their neighbours."""
    from meshwright.surface.spikes import remove_spikes

    mesh = load_mesh(src)
    with progress.status("removing spikes"):
        result, report = remove_spikes(mesh, threshold=threshold, iterations=iterations)
    typer.echo(
        f"despike: {report.n_fixed} of {mesh.n_vertices} vertices moved back "
        f"(threshold {report.threshold:.3g}, {report.passes} passes)"
    )
    write_mesh_output(result, out, "despike", {"unit": mesh.unit, **report.to_dict()})


def smooth_command(
    src: Annotated[Path, typer.Argument(help=_IN_HELP)],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    method: Annotated[
        str, typer.Option("--method", help="taubin (no shrinkage) or laplacian.")
    ] = "taubin",
    iterations: Annotated[int, typer.Option("--iterations", min=1, help="Iterations.")] = 10,
    max_deviation: Annotated[
        float | None,
        typer.Option(
            "--max-deviation",
            help="No vertex moves farther than this from its input position, mesh unit.",
        ),
    ] = None,
    weights: Annotated[
        str, typer.Option("--weights", help="Neighbour weights: uniform or cotangent.")
    ] = "uniform",
    fix_boundary: Annotated[
        bool, typer.Option("--fix-boundary", help="Keep open-border vertices still.")
    ] = False,
) -> None:
    """Laplacian or Taubin smoothing, limited by a deviation tolerance."""
    from meshwright.surface.smoothing import smooth_mesh

    if method not in ("taubin", "laplacian"):
        raise ValidationError(f"`--method` must be taubin or laplacian, got {method!r}")
    if weights not in ("uniform", "cotangent"):
        raise ValidationError(f"`--weights` must be uniform or cotangent, got {weights!r}")
    mesh = load_mesh(src)
    common.check_length(max_deviation, "--max-deviation", mesh.vertices, common.unit_of(mesh))
    with progress.status("smoothing"):
        result, report = smooth_mesh(
            mesh,
            method=method,  # type: ignore[arg-type]
            iterations=iterations,
            weights=weights,  # type: ignore[arg-type]
            max_deviation=max_deviation,
            fix_boundary=fix_boundary,
        )
    summary = report.to_dict()
    typer.echo(
        f"smooth ({method}, {iterations} iterations): max displacement "
        f"{summary['max_displacement']:.6g}, {report.n_clamped} vertices at the tolerance"
    )
    write_mesh_output(result, out, "smooth", {"unit": mesh.unit, **summary})


def decimate_command(
    src: Annotated[Path, typer.Argument(help=_IN_HELP)],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    target_faces: Annotated[
        int | None, typer.Option("--target-faces", min=1, help="Faces to keep.")
    ] = None,
    ratio: Annotated[
        float | None, typer.Option("--ratio", help="Fraction of the faces to keep, in (0, 1).")
    ] = None,
    preserve_border: Annotated[
        bool,
        typer.Option(
            "--preserve-border/--free-border",
            help="Never collapse edges on an open border (keeps a scan's outline and islands).",
        ),
    ] = True,
) -> None:
    """Quadric decimation (fast-simplification) with the deviation from the input."""
    from meshwright.surface.decimate import decimate

    if (target_faces is None) == (ratio is None):
        raise ValidationError("give exactly one of `--target-faces` and `--ratio`")
    mesh = load_mesh(src)
    with progress.status("decimating"):
        result, report = decimate(
            mesh, target_faces=target_faces, ratio=ratio, preserve_border=preserve_border
        )
    unit = common.unit_of(mesh)
    typer.echo(
        f"decimate: {report.n_faces_in} -> {report.n_faces_out} faces; deviation from the "
        f"input surface RMS {common.length_text(report.deviation_back['rms'], unit)} (max "
        f"{common.length_text(report.deviation_back['max'], unit)}), of the input from the "
        f"result RMS {common.length_text(report.deviation['rms'], unit)} (max "
        f"{common.length_text(report.deviation['max'], unit)}); Hausdorff "
        f"{common.length_text(report.hausdorff, unit)}"
    )
    write_mesh_output(result, out, "decimate", {"unit": mesh.unit, **report.to_dict()})


def register(app: typer.Typer) -> None:
    """Add ``fill-holes``, ``despike``, ``smooth`` and ``decimate`` to ``app`` (``mesh``)."""
    common.command(app, "fill-holes")(fill_holes_command)
    common.command(app, "despike")(despike_command)
    common.command(app, "smooth")(smooth_command)
    common.command(app, "decimate")(decimate_command)
