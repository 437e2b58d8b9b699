"""``meshwright mesh hull --images IMG... --cameras FILE --out OUT``: the visual hull of an
object photographed against a dark background. Parses options and calls
:func:`meshwright.surface.visual_hull.silhouettes_from_images` and
:func:`meshwright.surface.visual_hull.visual_hull`; no algorithm of its own."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from meshwright.cli import common
from meshwright.core import progress

_HELP = """Visual hull (shape from silhouettes): photos of an object against a dark background
and their cameras -> a closed mesh. --images IMG... (required): the photos, any number (a
shell glob works); cameras are matched to them by name (file stem or file name), else by order.
"""


def hull_command(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option("--out", help="Output mesh (.ply, .obj, .glb).")],
    cameras: Annotated[Path, typer.Option("--cameras", help="Cameras file, one per photo.")],
    resolution: Annotated[
        int,
        typer.Option("--resolution", min=16, max=1024, help="Voxels along the box's longest side."),
    ] = 128,
    threshold: Annotated[
        float | None,
        typer.Option(
            "--threshold",
            help="Grey level (0-255) separating the object from the background (default: Otsu "
            "per photo).",
        ),
    ] = None,
) -> None:
    """The visual hull of photographed silhouettes (see the description above)."""
    from meshwright.core.resources import check_memory
    from meshwright.pipelines.texture_inputs import photos_with_cameras
    from meshwright.surface.visual_hull import silhouettes_from_images, visual_hull

    images = common.collect_option_values(list(ctx.args), "--images")
    check_memory(
        resolution**3 * 48.0,
        option=f"--resolution {resolution}",
        what=f"a {resolution}^3 voxel grid",
        advice="use at most about 512",
    )
    photos = photos_with_cameras(images, cameras)
    with progress.status("silhouettes"):
        masks = silhouettes_from_images(list(photos.images), threshold)
    with progress.status(f"carving {resolution}^3 voxels, marching cubes"):
        mesh = visual_hull(masks, list(photos.cameras), resolution=resolution, unit=photos.unit)
    share = [float(np.mean(m)) for m in masks]
    metrics = {
        "photos": len(photos),
        "cameras_matched_by": photos.matched_by,
        "resolution": resolution,
        "n_vertices": mesh.n_vertices,
        "n_faces": mesh.n_faces,
        "silhouette_share": {p.stem: s for p, s in zip(photos.paths, share, strict=True)},
    }
    common.save_output(mesh, out, what="visual hull")
    path = common.write_output_metrics(out, "hull", metrics, command_name="mesh hull")
    typer.echo(f"wrote {out} ({mesh.n_vertices} vertices, {mesh.n_faces} faces) and {path}")


def register(app: typer.Typer) -> None:
    """Add ``hull`` to ``app`` (the ``mesh`` sub-app)."""
    common.command(
        app,
        "hull",
        help=_HELP,
        context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
    )(hull_command)
