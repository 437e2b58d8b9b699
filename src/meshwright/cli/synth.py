"""``meshwright synth ...``: synthetic data sets with ground truth, to try the commands on.

``photos`` writes photos of the built-in scene from several directions, with different
exposures, 3D control points and their measured image positions: the inputs of ``calibrate
dlt`` and ``triangulate``, with the true cameras beside them. The data come from
:func:`meshwright.synth.photos.photo_set`; this module only writes files.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from meshwright.cli import common
from meshwright.core import progress

app = typer.Typer(
    help="Synthetic data sets with ground truth (photos with control points; stereo captures "
    "are made by 'meshwright stereo synth').",
    no_args_is_help=True,
)


@common.command(app, "photos", out="folder", unit=False)
def photos_command(
    out: Annotated[Path, typer.Argument(help="Folder to write the data set into.")],
    photos: Annotated[int, typer.Option("--photos", min=2, max=20, help="Photos (count).")] = 5,
    control: Annotated[
        int, typer.Option("--control", min=6, max=500, help="Control points (count, >= 6).")
    ] = 30,
    pixel_noise: Annotated[
        float,
        typer.Option("--pixel-noise", min=0.0, help="Noise of the measured image points, px."),
    ] = 0.5,
    seed: Annotated[int, typer.Option("--seed", help="Random seed of exposures and noise.")] = 0,
) -> None:
    """Photos of the built-in scene with control points: photos/*.png, points3d.csv (metres),
    observations.csv (pixels), cameras_true.json and scene.ply."""
    from meshwright.core.atomic import ensure_folder, write_bytes_atomic, write_text_atomic
    from meshwright.core.observations import ControlPoints, Observations
    from meshwright.io import save
    from meshwright.io._images import encode_png
    from meshwright.io.cameras import write_cameras
    from meshwright.io.observations import write_control_points, write_observations
    from meshwright.synth import default_scene
    from meshwright.synth.photos import photo_set

    scene = default_scene()
    with progress.status(f"rendering {photos} photos"):
        ps = photo_set(
            scene, n_photos=photos, n_control=control, pixel_noise=pixel_noise, seed=seed
        )
    ensure_folder(out / "photos")
    names = [c.name for c in ps.cameras]
    for name, image in zip(names, ps.images, strict=True):
        write_bytes_atomic(out / "photos" / f"{name}.png", encode_png(image))
    obs = Observations.from_arrays(
        ps.observations, camera_names=names, point_names=list(ps.control_names)
    )
    write_observations(obs, out / "observations.csv")
    write_control_points(
        ControlPoints(tuple(ps.control_names), ps.control_points, unit="m"), out / "points3d.csv"
    )
    write_cameras(list(ps.cameras), out / "cameras_true.json", unit="m")
    save(scene.mesh(0.004).replace(unit="m"), out / "scene.ply")
    width, height = ps.images[0].shape[1], ps.images[0].shape[0]
    summary = {
        "photos": str(out / "photos"),
        "image_size": f"{width}x{height}",
        "control_points": str(out / "points3d.csv"),
        "observations": str(out / "observations.csv"),
        "cameras_true": str(out / "cameras_true.json"),
        "scene": str(out / "scene.ply"),
        "observed": int(obs.uv.shape[0]),
        "pixel_noise": pixel_noise,
    }
    write_text_atomic(out / "dataset.json", json.dumps(summary, indent=2) + "\n")
    typer.echo(json.dumps(summary, indent=2))
