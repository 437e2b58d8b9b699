"""``meshwright texture MESH --images IMG... (--cameras FILE | --control CSV --observations CSV)
--out DIR``: colour a mesh from photos. Parses options and calls
:func:`meshwright.pipelines.texture.run_texture`; no algorithm of its own.

``--images`` takes any number of photos (``--images a.jpg b.jpg`` or a shell glob); click
options take one value each, so the photos are read from the command's remaining arguments.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from meshwright.cli import common
from meshwright.core.errors import ConfigError, ValidationError

_HELP = """Colour a mesh from photos: visibility, multi-photo blending, radiometric correction,
a texture atlas; writes textured.obj (+ .mtl + .png), textured.glb, vertex_colour.ply,
metrics.json and report.html into OUT.

--images IMG... (required): the photos, any number (a shell glob works).

Cameras: --cameras FILE (meshwright cameras JSON, a bare JSON list of cameras, OpenCV or
Open3D files), matched to the photos by camera name = photo file stem, else by order; or
--control points3d.csv --observations obs.csv: each photo is calibrated from the control
points it shows (normalised DLT, refined).
"""


def _fill(text: str | None) -> tuple[int, int, int] | None:
    if text is None:
        return None
    values = common.parse_floats(text, "--fill-colour", 3)
    if not all(0 <= v <= 255 and float(v).is_integer() for v in values):
        raise ValidationError(f"`--fill-colour` must be three integers 0-255, got {text!r}")
    return (int(values[0]), int(values[1]), int(values[2]))


def texture_command(
    ctx: typer.Context,
    mesh_path: Annotated[Path, typer.Argument(metavar="MESH", help="Triangle mesh to colour.")],
    out: Annotated[Path, typer.Option("--out", help="Run folder (created).")],
    cameras: Annotated[
        Path | None, typer.Option("--cameras", help="Cameras file, one camera per photo.")
    ] = None,
    control: Annotated[
        Path | None,
        typer.Option("--control", help="Control points CSV (name,X,Y,Z), the mesh's unit."),
    ] = None,
    observations: Annotated[
        Path | None,
        typer.Option("--observations", help="Control points in the photos (camera,point,u,v), px."),
    ] = None,
    refine: Annotated[
        bool,
        typer.Option("--refine/--no-refine", help="Refine each DLT camera (with distortion)."),
    ] = True,
    shared_intrinsics: Annotated[
        bool,
        typer.Option("--shared-intrinsics", help="DLT: one camera body for all photos."),
    ] = False,
    visibility: Annotated[
        str, typer.Option("--visibility", help="zbuffer (default) or raycast.")
    ] = "zbuffer",
    depth_tolerance: Annotated[
        float | None,
        typer.Option(
            "--depth-tolerance",
            help="Depth test tolerance, the mesh's unit (default: from its resolution).",
        ),
    ] = None,
    blend: Annotated[
        str,
        typer.Option(
            "--blend",
            help="smooth (default: angle x resolution, feathered at image borders and occlusion "
            "edges), angle (normal . viewing direction), average or best (one photo each).",
        ),
    ] = "smooth",
    feather: Annotated[
        float, typer.Option("--feather", help="smooth: fall-off width at borders, px.")
    ] = 20.0,
    radiometric: Annotated[
        str,
        typer.Option(
            "--radiometric",
            help="Correction between photos: gain-offset (default, per channel), gain, "
            "matrix (3x3 colour matrix), gamma (per-channel power law) or none.",
        ),
    ] = "gain-offset",
    reference_photo: Annotated[
        int, typer.Option("--reference-photo", min=0, help="Photo the others are matched to.")
    ] = 0,
    texture_size: Annotated[
        int,
        typer.Option("--texture-size", min=64, max=16384, help="Texture atlas side, texels."),
    ] = 2048,
    atlas: Annotated[
        bool, typer.Option("--atlas/--no-atlas", help="Bake a texture atlas (OBJ/GLB).")
    ] = True,
    padding: Annotated[
        int, typer.Option("--padding", min=0, max=64, help="Texels of padding around charts.")
    ] = 4,
    fill_colour: Annotated[
        str | None,
        typer.Option(
            "--fill-colour",
            help="R,G,B (0-255) for surface no photo sees (default: from the nearest seen "
            "surface).",
        ),
    ] = None,
    render: Annotated[
        bool, typer.Option("--render/--no-render", help="Re-render the model from each photo.")
    ] = True,
    config: Annotated[
        Path | None, typer.Option("--config", help="JSON settings (a TextureConfig).")
    ] = None,
) -> None:
    """Colour a mesh from photos (see the description above)."""
    from meshwright.pipelines.texture import TextureConfig, run_texture
    from meshwright.pipelines.texture_inputs import (
        check_mesh,
        photos_from_control_points,
        photos_with_cameras,
    )

    images = common.collect_option_values(list(ctx.args), "--images")
    if (cameras is None) == (control is None and observations is None):
        raise ValidationError(
            "give the cameras either as --cameras FILE or as --control CSV --observations CSV"
        )
    if (control is None) != (observations is None):
        raise ValidationError("--control and --observations go together")
    common.require_choice(visibility, "--visibility", ("zbuffer", "raycast"))
    common.require_choice(blend, "--blend", ("smooth", "angle", "average", "best"))
    common.require_choice(
        radiometric, "--radiometric", ("gain-offset", "gain", "matrix", "gamma", "none")
    )
    settings: dict[str, Any] = {}
    if config is not None:
        from meshwright.report.metrics import read_json_object

        doc = read_json_object(config, what="texture settings")
        settings.update(doc.get("config", doc))
    settings.update(
        visibility=visibility,
        depth_tolerance=depth_tolerance,
        blend=blend,
        feather_px=feather,
        radiometric=radiometric,
        reference_photo=reference_photo,
        texture_size=texture_size,
        atlas=atlas,
        padding=padding,
        fill_colour=_fill(fill_colour),
        render=render,
    )
    try:
        cfg = TextureConfig(**settings)
    except Exception as exc:  # pydantic's ValidationError
        raise ConfigError(f"bad texture settings: {' '.join(str(exc).split())}") from None
    mesh = check_mesh(common.load_any(mesh_path), mesh_path)
    if cameras is not None:
        photos = photos_with_cameras(images, cameras)
    else:
        assert control is not None and observations is not None
        photos = photos_from_control_points(
            images, control, observations, refine=refine, shared_intrinsics=shared_intrinsics
        )
    result = run_texture(cfg, mesh, photos, out, source=mesh_path)
    for reason in result.metrics["checks"]["reasons"]:
        common.check_failed(reason)
    views = result.metrics.get("views", {})
    psnrs = sorted(v["psnr"]["value"] for v in views.values() if v["psnr"]["value"] is not None)
    median = psnrs[len(psnrs) // 2] if psnrs else None
    typer.echo(
        json.dumps(
            {
                "coverage": round(result.coverage, 4),
                "median_view_psnr_db": None if median is None else round(median, 2),
                "report": str(result.report),
                "metrics": str(result.metrics_path),
            },
            indent=2,
        )
    )


def register(app: typer.Typer) -> None:
    """Add the root command ``texture`` to ``app``."""
    common.command(
        app,
        "texture",
        out="folder",
        help=_HELP,
        context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
    )(texture_command)
