"""``meshwright quality MESH [--reference CLOUD_OR_MESH] --json OUT.json``: the mesh quality report.

Parses options, calls :func:`meshwright.surface.quality.mesh_quality`, prints a readable summary
and writes the report as JSON (atomically, via :func:`meshwright.report.metrics.write_metrics`).
No algorithm of its own.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import typer

from meshwright.cli import common
from meshwright.cli.mesh_io import load_mesh
from meshwright.core import progress
from meshwright.core.errors import FormatError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud


def _load_reference(path: Path) -> Mesh | PointCloud:
    obj = common.load_any(path)
    if isinstance(obj, Mesh) and obj.n_faces == 0:
        return obj.to_pointcloud()
    if not isinstance(obj, Mesh | PointCloud):
        raise FormatError(
            f"holds a {type(obj).__name__}, not a point cloud or mesh to compare with", path=path
        )
    return obj


def _number(value: float, digits: int = 4) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.{digits}g}"


def _length(value: float, unit: str) -> str:
    return f"{_number(value)} {unit}" if unit else _number(value)


def format_quality(metrics: dict[str, Any]) -> str:
    """A few readable lines from ``QualityReport.to_metrics()`` output."""
    unit = metrics.get("unit") or ""
    ma = metrics["min_angle_deg"]
    lines = [
        f"faces {metrics['n_faces']}, vertices {metrics['n_vertices']}, "
        f"components {metrics['n_components']}, Euler characteristic "
        f"{metrics['euler_characteristic']}",
        f"reliability (min angle >= {metrics['angle_threshold_deg']:.4g} deg): "
        f"{metrics['reliability']:.4f}",
        "min angle deg: "
        + ", ".join(f"{k} {_number(ma[k], 3)}" for k in ("p0", "p1", "p5", "p25", "p50", "mean")),
        f"area ratio {_number(metrics['area_ratio'])}, edge ratio "
        f"{_number(metrics['edge_ratio'])}, node quality "
        f"{_number(metrics['node_quality']['mean'])}",
        f"manifold {metrics['is_manifold']}, closed {metrics['is_closed']}, boundary loops "
        f"{metrics['n_boundary_loops']}, holes {metrics['n_holes']}",
        f"duplicate faces {metrics['n_duplicate_faces']}, degenerate faces "
        f"{metrics['n_degenerate_faces']}, unreferenced vertices "
        f"{metrics['n_unreferenced_vertices']}",
    ]
    if "deviation_hausdorff" in metrics:
        for name, label in (
            ("to_reference", "deviation mesh -> reference"),
            ("from_reference", "deviation reference -> mesh"),
        ):
            lines.append(
                f"{label}: RMS {_length(metrics[f'deviation_{name}_rms'], unit)}, mean "
                f"{_length(metrics[f'deviation_{name}_mean'], unit)}, max "
                f"{_length(metrics[f'deviation_{name}_max'], unit)}"
            )
        lines.append(
            f"symmetric Hausdorff distance: {_length(metrics['deviation_hausdorff'], unit)}"
        )
    return "\n".join(lines)


def quality_command(
    mesh_path: Annotated[Path, typer.Argument(metavar="MESH", help="Triangle mesh file.")],
    json_out: Annotated[
        Path, typer.Option("--json", help="Write the report here as JSON (numbers in mesh unit).")
    ],
    reference: Annotated[
        Path | None,
        typer.Option(
            "--reference",
            help="Ground-truth point cloud or mesh in the mesh's unit: adds the deviation "
            "both ways, in that unit: deviation_to_reference_rms/_mean/_max (mesh vertices -> "
            "reference), deviation_from_reference_rms/_mean/_max (reference -> mesh surface) "
            "and deviation_hausdorff (the larger maximum).",
        ),
    ] = None,
    angle_threshold: Annotated[
        float,
        typer.Option(
            "--angle-threshold",
            min=0.0,
            max=60.0,
            help="Mesh reliability counts triangles whose minimum angle is at least this, "
            "degrees (default 30 = pi/6).",
        ),
    ] = 30.0,
    bins: Annotated[
        int, typer.Option("--bins", min=1, help="Histogram bins of the deviation.")
    ] = 20,
) -> None:
    """Mesh quality report: reliability (share of triangles with a minimum angle >= the
    threshold), angle, area and edge statistics, topology, deviation from a reference."""
    from meshwright.report.metrics import write_metrics
    from meshwright.surface.quality import mesh_quality

    mesh = load_mesh(mesh_path)
    ref = None if reference is None else _load_reference(reference)
    with progress.status("measuring mesh quality"):
        report = mesh_quality(
            mesh, angle_threshold=math.radians(angle_threshold), reference=ref, deviation_bins=bins
        )
    metrics = {**common.command_record("quality"), "file": str(mesh_path), **report.to_metrics()}
    if reference is not None:
        metrics["reference"] = str(reference)
    write_metrics(metrics, json_out)
    typer.echo(format_quality(metrics))
    typer.echo(f"wrote {json_out}")


def register(app: typer.Typer) -> None:
    """Add the top-level ``quality`` command to ``app``."""
    common.command(app, "quality", out=None, outputs=("json_out",))(quality_command)
