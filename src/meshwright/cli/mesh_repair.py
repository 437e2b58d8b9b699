"""``meshwright mesh repair MESH --out OUT``: make a mesh clean and manifold, counting each fix.

Parses options, calls :func:`meshwright.surface.repair.repair_mesh`, checks the result with the
quality report's manifold test, saves it (atomic), prints the counts per fix and writes
``OUT-stem.metrics.json`` beside OUT. Exit 3 when the result is still not manifold.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from meshwright.cli import common
from meshwright.cli.mesh_io import write_mesh_output
from meshwright.core import progress
from meshwright.core.errors import ValidationError

_FIX_NAMES = (
    ("merged_vertices", "duplicate vertices merged"),
    ("degenerate_faces", "degenerate faces removed"),
    ("duplicate_faces", "duplicate faces removed"),
    ("non_manifold_edges", "non-manifold edges"),
    ("non_manifold_edge_faces", "faces removed at them"),
    ("non_manifold_vertices", "non-manifold vertices split"),
    ("small_component_faces", "small-component faces removed"),
    ("unreferenced_vertices", "unreferenced vertices removed"),
)


def repair_command(
    src: Annotated[Path, typer.Argument(metavar="MESH", help="Input triangle mesh file.")],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help="Output mesh file (suffix picks the format); OUT-stem.metrics.json beside it.",
        ),
    ],
    merge_distance: Annotated[
        float,
        typer.Option(
            "--merge-distance",
            min=0.0,
            help="Merge vertices closer than this, in the mesh's unit (default 0: only "
            "vertices at exactly the same position).",
        ),
    ] = 0.0,
    min_component_faces: Annotated[
        int,
        typer.Option(
            "--min-component-faces",
            min=1,
            help="Remove connected parts with fewer faces than this (count; 1 keeps all).",
        ),
    ] = 1,
    min_component_area: Annotated[
        float,
        typer.Option(
            "--min-component-area",
            min=0.0,
            max=0.999,
            help="Remove connected parts with less than this share of the total area "
            "(0-1; 0 keeps all).",
        ),
    ] = 0.0,
) -> None:
    """Repair a mesh: merge duplicate vertices, remove degenerate and duplicate faces, remove
    faces at non-manifold edges, split bow-tie vertices, drop small parts and unreferenced
    vertices. Holes stay (use `mesh fill-holes`)."""
    from meshwright.surface.quality import mesh_quality
    from meshwright.surface.repair import repair_mesh

    if merge_distance < 0:
        raise ValidationError(f"`--merge-distance` must be >= 0, got {merge_distance!r}")
    mesh = common.load_mesh(src)
    unit = common.unit_of(mesh)
    if merge_distance > 0:
        common.check_length(
            merge_distance, "--merge-distance", mesh.vertices, unit, error_above_extent=True
        )
    before = mesh_quality(mesh)
    with progress.status("repairing the mesh"):
        result = repair_mesh(
            mesh,
            merge_distance=merge_distance,
            min_component_faces=min_component_faces,
            min_component_area=min_component_area,
        )
    after = mesh_quality(result.mesh)
    if not after.is_manifold:
        common.check_failed(
            f"the repaired mesh is still not manifold ({after.n_non_manifold_edges} "
            f"non-manifold edges, {after.n_non_manifold_vertices} non-manifold vertices)"
        )
    counts = result.counts
    typer.echo(
        f"repair: {result.n_vertices_before} -> {result.n_vertices_after} vertices, "
        f"{result.n_faces_before} -> {result.n_faces_after} faces; manifold "
        f"{before.is_manifold} -> {after.is_manifold}"
    )
    typer.echo("  " + ", ".join(f"{label} {counts[key]}" for key, label in _FIX_NAMES))
    typer.echo(
        f"  components {before.n_components} -> {after.n_components}, holes "
        f"{before.n_holes} -> {after.n_holes}"
        + (" (close them with `meshwright mesh fill-holes`)" if after.n_holes else "")
    )
    metrics = {
        **result.to_metrics(),
        "merge_distance": merge_distance,
        "min_component_faces": min_component_faces,
        "min_component_area": min_component_area,
        "before": _topology(before),
        "after": _topology(after),
    }
    write_mesh_output(result.mesh, out, "repair", metrics)


def _topology(q: object) -> dict[str, object]:
    keys = (
        "n_vertices",
        "n_faces",
        "is_manifold",
        "is_edge_manifold",
        "is_closed",
        "n_non_manifold_edges",
        "n_non_manifold_vertices",
        "n_duplicate_faces",
        "n_degenerate_faces",
        "n_unreferenced_vertices",
        "n_components",
        "n_boundary_loops",
        "n_holes",
        "euler_characteristic",
    )
    return {k: getattr(q, k) for k in keys}


def register(app: typer.Typer) -> None:
    """Add ``repair`` to ``app`` (the ``mesh`` sub-app)."""
    common.command(app, "repair")(repair_command)
