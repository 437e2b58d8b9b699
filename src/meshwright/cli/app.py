"""The ``meshwright`` command line. Errors a user can fix print one line and exit with 2."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from meshwright import __version__
from meshwright.core.errors import MeshwrightError
from meshwright.core.progress import info, set_quiet

app = typer.Typer(
    name="meshwright",
    help="Turn raw 3D measurements into clean, measured, textured surface models.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"meshwright {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version."),
    ] = False,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress bars or status messages.")
    ] = False,
) -> None:
    set_quiet(quiet)


@app.command("info")
def info_command(
    file: Annotated[Path, typer.Argument(help="Any file meshwright reads (PLY, OBJ, PCD, ...).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Type, counts, bounds (in the file's unit), fields and attributes of FILE."""
    from meshwright.io import load
    from meshwright.report.summary import format_summary, summarize

    obj = load(file)
    summary = {"file": str(file), **summarize(obj)}
    warnings = list(getattr(obj, "meta", {}).get("warnings", []))
    if warnings:
        summary["warnings"] = warnings
    typer.echo(json.dumps(summary, indent=2) if as_json else format_summary(summary))


@app.command("convert")
def convert_command(
    src: Annotated[Path, typer.Argument(help="Input file.")],
    dst: Annotated[Path, typer.Argument(help="Output file; its suffix picks the format.")],
    ascii_: Annotated[
        bool, typer.Option("--ascii", help="PLY/PCD: write text instead of binary.")
    ] = False,
) -> None:
    """Convert between formats (PLY, OBJ, GLB, PCD, XYZ/CSV, LAS/LAZ, seed lists, ...)."""
    from meshwright.io.convert import convert_file
    from meshwright.io.registry import format_for

    options: dict[str, object] = {}
    if ascii_:
        suffix = format_for(dst)
        if suffix == ".ply":
            options["binary"] = False
        elif suffix == ".pcd":
            options["data"] = "ascii"
    for note in convert_file(src, dst, **options):
        info(f"note: {note}")
    info(f"wrote {dst}")


@app.command("render")
def render_command(
    src: Annotated[Path, typer.Argument(help="Mesh or point cloud file.")],
    out: Annotated[Path, typer.Argument(help="Output PNG.")],
    view: Annotated[
        str,
        typer.Option(
            help="front|back|left|right|top|bottom|iso, or 'az=30,el=20' (degrees).",
        ),
    ] = "iso",
    width: Annotated[int, typer.Option(min=16, max=8192, help="Image width in pixels.")] = 800,
    height: Annotated[int, typer.Option(min=16, max=8192, help="Image height in pixels.")] = 600,
    up: Annotated[
        str, typer.Option(help="World axis shown upwards: +z (default), +y (e.g. the bunny), -y.")
    ] = "+z",
    color_by: Annotated[
        str,
        typer.Option(
            help="auto, texture, vertex, grey, height, or the name of a scalar attribute."
        ),
    ] = "auto",
) -> None:
    """Render a shaded picture of a mesh or point cloud, headless (no display needed)."""
    from meshwright.io import load
    from meshwright.report.render import parse_view, render_to_png

    obj = load(src)
    render_to_png(
        obj, out, view=parse_view(view), width=width, height=height, up=up, color_by=color_by
    )
    info(f"wrote {out}")


@app.command("demo")
def demo_command(
    out: Annotated[Path, typer.Option(help="Output folder (created; files are replaced).")] = Path(
        "demo_out"
    ),
    seed: Annotated[int, typer.Option(help="Random seed of the synthetic scene and noise.")] = 0,
    frames: Annotated[
        int, typer.Option(min=2, max=60, help="Number of simulated RGB-D frames.")
    ] = 8,
) -> None:
    """Run the built-in demo: a synthetic scene, measured and reported (report.html)."""
    from meshwright.pipelines.demo import DemoConfig, run_demo

    result = run_demo(DemoConfig(seed=seed, n_frames=frames), out)
    typer.echo(f"report: {result.report}")
    typer.echo(f"metrics: {result.metrics_path}")


def _register_subcommands() -> None:
    from meshwright.cli import (
        calibrate,
        cloud,
        evaluate,
        mesh,
        nurbs,
        quality,
        register,
        stereo,
        triangulate,
    )

    app.add_typer(calibrate.app, name="calibrate")
    app.add_typer(cloud.app, name="cloud")
    app.add_typer(mesh.app, name="mesh")
    app.add_typer(nurbs.app, name="nurbs")
    app.add_typer(stereo.app, name="stereo")
    app.add_typer(evaluate.app, name="evaluate")
    triangulate.register(app)
    register.register(app)
    quality.register(app)


_register_subcommands()


def main() -> None:
    """Entry point: run the app, map MeshwrightError to one line on stderr and exit code 2."""
    try:
        app(prog_name="meshwright")
    except MeshwrightError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":  # pragma: no cover
    main()
