"""``meshwright mesh poisson|bpa``: full-3D surface reconstruction from a point cloud.

The commands parse options, call :func:`meshwright.surface.poisson.poisson_mesh` and
:func:`meshwright.surface.ball_pivoting.ball_pivoting_mesh`, save the mesh with
:func:`meshwright.io.save`, print a short summary and write ``OUT-stem.metrics.json`` beside
OUT. They hold no algorithm of their own. A mesh given as input is used as a cloud of its
vertices (with
its vertex normals, or area-weighted face normals when it has none).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from meshwright.cli import common
from meshwright.cli.mesh_io import load_points, parse_floats, write_mesh_output
from meshwright.core import progress
from meshwright.core.errors import ValidationError


def _length(value: float | None, unit: str | None) -> Any:
    from meshwright.report.metrics import quantity

    if value is None:
        return None
    return quantity(value, unit) if unit else value


_IN_HELP = "Input point cloud (or mesh: its vertices are used) file."
_OUT_HELP = (
    "Output mesh file (suffix picks the format, e.g. .ply); OUT-stem.metrics.json is written "
    "beside it."
)
_VIEW_HELP = (
    "Sensor position 'x,y,z' (cloud unit) to orient estimated normals towards; without it "
    "they are oriented by propagation (outwards on closed surfaces). Unused when IN has normals."
)


def poisson_command(
    src: Annotated[Path, typer.Argument(help=_IN_HELP)],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    depth: Annotated[
        int,
        typer.Option(
            "--depth",
            min=1,
            max=16,
            help="Octree depth; the finest cell is 1.1 x the cloud's extent / 2^depth.",
        ),
    ] = 9,
    trim: Annotated[
        str,
        typer.Option(
            "--trim",
            help="Remove unsupported surface: both (density, then distance), density "
            "(low point density), distance (far from every input point) or none.",
        ),
    ] = "both",
    density_drop: Annotated[
        float,
        typer.Option(
            "--density-drop",
            help="Density trim: remove vertices this far below the median density "
            "(log2-like: 1 = half the supporting points).",
        ),
    ] = 1.5,
    max_distance: Annotated[
        float | None,
        typer.Option(
            "--max-distance",
            help="Distance trim: cloud unit (default 4 x mean point spacing, >= 2 voxels).",
        ),
    ] = None,
    viewpoint: Annotated[str | None, typer.Option("--viewpoint", help=_VIEW_HELP)] = None,
) -> None:
    """Screened Poisson surface (Open3D), trimmed where the points do not support it."""
    from meshwright.surface.poisson import TRIM_MODES, poisson_mesh

    if trim not in TRIM_MODES:
        raise ValidationError(f"`--trim` must be one of {', '.join(TRIM_MODES)}, got {trim!r}")
    vp = None if viewpoint is None else parse_floats(viewpoint, "--viewpoint", 3)
    cloud = load_points(src, face_normals=True)
    common.check_length(max_distance, "--max-distance", cloud.points, common.unit_of(cloud))
    with progress.status("Poisson reconstruction"):
        mesh, info = poisson_mesh(
            cloud,
            depth=depth,
            trim=trim,  # type: ignore[arg-type]
            density_drop=density_drop,
            max_distance=max_distance,
            viewpoint=vp,
        )
    unit = cloud.unit
    typer.echo(
        f"poisson depth {depth}: {info.n_points} points -> {info.n_faces_raw} faces, trimmed "
        f"({trim}) to {info.n_faces}: {info.removed_by_density} vertices by density, "
        f"{info.removed_by_distance} by distance"
    )
    metrics = info.as_dict()
    for key in ("spacing", "voxel_size", "max_distance"):
        metrics[key] = _length(metrics[key], unit)
    metrics["viewpoint"] = vp
    write_mesh_output(mesh, out, "poisson", metrics)


def bpa_command(
    src: Annotated[Path, typer.Argument(help=_IN_HELP)],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    radii: Annotated[
        str | None,
        typer.Option(
            "--radii",
            help="Ball radii 'r1,r2,..' in cloud unit (default: 1, 2 and 4 x mean spacing).",
        ),
    ] = None,
    viewpoint: Annotated[str | None, typer.Option("--viewpoint", help=_VIEW_HELP)] = None,
) -> None:
    """Ball pivoting (Open3D): triangles through the points themselves, holes where sparse."""
    from meshwright.surface.ball_pivoting import ball_pivoting_mesh

    r = None if radii is None else parse_floats(radii, "--radii")
    vp = None if viewpoint is None else parse_floats(viewpoint, "--viewpoint", 3)
    cloud = load_points(src, face_normals=True)
    for radius in r or []:
        common.check_length(radius, "--radii", cloud.points, common.unit_of(cloud))
    with progress.status("ball pivoting"):
        mesh = ball_pivoting_mesh(cloud, radii=r, viewpoint=vp)
    stats = dict(mesh.meta["ball_pivoting"])
    typer.echo(
        f"bpa: {len(cloud)} points -> {mesh.n_faces} faces; {stats['n_boundary_edges']} "
        f"boundary edges, {stats['n_unused_points']} points unused"
    )
    unit = cloud.unit
    metrics = {
        "n_points": len(cloud),
        "n_faces": mesh.n_faces,
        "radii": [_length(x, unit) for x in stats["radii"]],
        "spacing": _length(stats["spacing"], unit),
        "normals": stats["normals"],
        "n_boundary_edges": stats["n_boundary_edges"],
        "n_unused_points": stats["n_unused_points"],
        "unit": unit,
    }
    write_mesh_output(mesh, out, "bpa", metrics)


def register(app: typer.Typer) -> None:
    """Add ``poisson`` and ``bpa`` to ``app`` (the ``mesh`` sub-app)."""
    common.command(app, "poisson")(poisson_command)
    common.command(app, "bpa")(bpa_command)
