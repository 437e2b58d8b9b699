"""``meshwright stereo run`` and ``meshwright stereo synth``: the seed-003 pipeline end to end.

``run`` parses options, builds a :class:`~meshwright.pipelines.stereo.StereoConfig` (from
``--config`` and the options given), calls :func:`~meshwright.pipelines.stereo.run_stereo`
and prints where the report is. ``synth`` writes the synthetic three-camera capture of
:mod:`meshwright.synth.stereo_dataset`. ``run --synthetic`` does both in one command.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from meshwright.cli import common
from meshwright.core.errors import ConfigError

_RUN_HELP = """Reconstruct a measured mesh from a stereo rig (Zhang calibration, rectification, SGM,
reprojection, ICP merge, Delaunay/Poisson meshing), with a report.

Folder layout (k = camera index, left to right; pairs are cameras k and k+1):

  BOARDS/cam0_<id>.png, cam1_<id>.png, ...  chessboard images; one board pose has one <id>
  in every camera (e.g. cam0_00.png, cam1_00.png, cam2_00.png)

  IMAGES/cam0.png, cam1.png, cam2.png  one image of the object per camera

  IMAGES/../ground_truth.json  optional (synthetic captures): adds point errors and mask IoU

OUT gets rig.json, rectified/, disparity/ (PFM, inf = invalid), masks/, clouds/, merged.ply,
mesh.ply, mesh_poisson.ply, metrics.json and report.html.

Chessboards to mesh: meshwright stereo synth data && meshwright stereo run --boards
data/boards --images data/images --out run; or in one command: meshwright stereo run
--synthetic --out run.
"""


def _read_config_file(path: Path) -> dict[str, Any]:
    from meshwright.report.metrics import read_json_object

    data = read_json_object(path, what="stereo config")
    # a run's config.json holds the settings under "config"
    inner = data.get("config")
    return dict(inner) if isinstance(inner, dict) and "pipeline" in data else data


def build_config(
    config_file: Path | None, overrides: dict[str, Any], *, preset: str = "default"
) -> Any:
    """A StereoConfig: the ``preset``, then an optional JSON file, then the options given on
    the command line (later ones win).

    Raises:
        ConfigError: unknown or invalid settings (naming them).
    """
    import pydantic

    from meshwright.pipelines.stereo import PRESET_ALIASES, PRESETS, StereoConfig

    preset = PRESET_ALIASES.get(preset, preset)
    if preset not in PRESETS:
        raise ConfigError(f"unknown --preset {preset!r}; choose one of {', '.join(PRESETS)}")
    data = dict(PRESETS[preset])
    data.update({} if config_file is None else _read_config_file(config_file))
    data.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return StereoConfig(**data)
    except pydantic.ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in err['loc']) or 'config'}: {err['msg']}"
            for err in exc.errors()
        )
        raise ConfigError(f"invalid stereo settings: {problems}") from None


def register(app: typer.Typer) -> None:
    """Add the ``run`` and ``synth`` commands to ``app`` (the ``stereo`` sub-app)."""

    @common.command(app, "run", help=_RUN_HELP, out="folder", unit=False)
    def run_command(
        out: Annotated[Path, typer.Option("--out", help="Run folder (created).")],
        boards: Annotated[
            Path | None, typer.Option("--boards", help="Folder of chessboard images.")
        ] = None,
        images: Annotated[
            Path | None, typer.Option("--images", help="Folder of camera images.")
        ] = None,
        rig: Annotated[
            Path | None,
            typer.Option("--rig", help="Rig file (meshwright cameras JSON) instead of boards."),
        ] = None,
        config: Annotated[
            Path | None,
            typer.Option("--config", help="JSON settings (a StereoConfig, or a run's config)."),
        ] = None,
        preset: Annotated[
            str,
            typer.Option(
                "--preset",
                help="default (the measured best steps) or paper (the published face "
                "reconstruction method's own steps: Canny mask, joint bilateral refinement, "
                "point-to-point ICP, no remeshing).",
            ),
        ] = "default",
        synthetic: Annotated[
            bool,
            typer.Option(
                "--synthetic", help="Write the synthetic capture into OUT/data first and use it."
            ),
        ] = False,
        seed: Annotated[int, typer.Option("--seed", help="Seed of --synthetic.")] = 0,
        square: Annotated[
            float | None, typer.Option("--square", help="Chessboard square side, in --unit.")
        ] = None,
        pattern: Annotated[
            str | None, typer.Option("--pattern", help="Chessboard inner corners, e.g. 9x6.")
        ] = None,
        unit: Annotated[str | None, typer.Option("--unit", help="Length unit (m).")] = None,
        max_disparity: Annotated[
            int | None, typer.Option("--max-disparity", min=1, help="px (default: estimated).")
        ] = None,
        refine: Annotated[
            str | None,
            typer.Option(
                "--refine",
                help="joint-bilateral, bilateral (default), wmf, wls, fgs, fill or none.",
            ),
        ] = None,
        mask: Annotated[
            str | None,
            typer.Option("--mask", help="canny, disparity, grabcut (default) or none."),
        ] = None,
        mesh: Annotated[
            str | None, typer.Option("--mesh", help="delaunay (default) or poisson.")
        ] = None,
        no_icp: Annotated[
            bool, typer.Option("--no-icp", help="Keep the calibrated pair poses.")
        ] = False,
        no_render: Annotated[
            bool, typer.Option("--no-render", help="Skip the cloud and mesh renders.")
        ] = False,
    ) -> None:
        from meshwright.pipelines.stereo import StereoInputs, run_stereo
        from meshwright.synth.stereo_dataset import write_stereo_dataset

        overrides: dict[str, Any] = {
            "square_size": square,
            "board_pattern": pattern,
            "unit": unit,
            "max_disparity": max_disparity,
            "refine": refine,
            "mask_method": mask,
            "mesh_method": mesh,
            "icp": False if no_icp else None,
            "render": False if no_render else None,
        }
        if synthetic:
            if images is not None or boards is not None or rig is not None:
                raise ConfigError(
                    "--synthetic makes its own data: leave out --images/--boards/--rig"
                )
            data = write_stereo_dataset(out / "data", seed=seed)
            images, boards = data.images_dir, data.boards_dir
        if images is None:
            raise ConfigError("give --images DIR (camera images cam0.png, cam1.png, ...)")
        if boards is None and rig is None:
            raise ConfigError("give --boards DIR (chessboard images) or --rig RIG.json")
        cfg = build_config(config, overrides, preset=preset)
        inputs = StereoInputs.discover(images, boards=boards, rig=rig)
        result = run_stereo(cfg, inputs, out)
        m = result.metrics
        typer.echo(
            f"mesh: {out / 'mesh.ply'} (reliability {m['mesh']['reliability']:.3f}: share of "
            f"triangles with a minimum angle >= {cfg.angle_threshold_deg:g} deg)"
        )
        if "accuracy" in m:
            rms = m["accuracy"]["merged_cloud"]["rms"]["value"]
            typer.echo(f"merged cloud RMS error against the truth: {rms:.6g} {cfg.unit}")
        typer.echo(f"report: {result.report}")
        typer.echo(f"metrics: {result.metrics_path}")

    @common.command(app, "synth", unit=False, out=None)
    def synth_command(
        out_dir: Annotated[Path, typer.Argument(help="Folder to write the capture into.")],
        cameras: Annotated[int, typer.Option("--cameras", min=2, help="Cameras (3).")] = 3,
        seed: Annotated[int, typer.Option("--seed", help="Seed of poses, noise, texture.")] = 0,
        width: Annotated[int, typer.Option("--width", min=64, help="Image width, px.")] = 480,
        height: Annotated[int, typer.Option("--height", min=48, help="Image height, px.")] = 360,
        views: Annotated[int, typer.Option("--views", min=3, help="Chessboard poses.")] = 8,
    ) -> None:
        """Write a synthetic three-camera stereo capture: boards/, images/, ground truth (m)."""
        from meshwright.core.progress import info
        from meshwright.synth.stereo_dataset import write_stereo_dataset

        data = write_stereo_dataset(
            out_dir, n_cameras=cameras, seed=seed, width=width, height=height, n_views=views
        )
        info(f"wrote {len(data.cameras)} cameras' boards and images to {data.root}")
        typer.echo(
            json.dumps(
                {
                    "boards": str(data.boards_dir),
                    "images": str(data.images_dir),
                    "ground_truth": str(data.ground_truth),
                    "rig": str(data.rig),
                }
            )
        )
