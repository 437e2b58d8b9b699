"""The ``meshwright`` command line.

Exit codes: 0 success; 2 bad input or options (one ``error:`` line); 3 the result failed its
own checks (outputs written, ``failed:`` line last); 130 interrupted. See
:mod:`meshwright.cli.common` for the conventions every command follows.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path
from typing import Annotated, Any

import typer

try:  # typer >= 0.20 vendors click as typer._click
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover - older typer on plain click
    from click import exceptions as click_exceptions  # type: ignore[no-redef]

from meshwright import __version__
from meshwright.cli import common
from meshwright.cli.common import EXIT_CODES_HELP, command
from meshwright.core import progress
from meshwright.core.errors import (
    CheckFailedError,
    FormatError,
    MeshwrightError,
    ValidationError,
)
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud

app = typer.Typer(
    name="meshwright",
    help="Turn raw 3D measurements into clean, measured, textured surface models.\n\n"
    + EXIT_CODES_HELP,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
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
        bool, typer.Option("--quiet", "-q", help="No status output (stderr stays empty).")
    ] = False,
    verbose: Annotated[
        bool, typer.Option("--verbose", "-v", help="More detail: stages, timings, choices.")
    ] = False,
    log: Annotated[
        Path | None, typer.Option("--log", help="Append every status line to this file.")
    ] = None,
    allow_failed: Annotated[
        bool,
        typer.Option("--allow-failed", help="Failed result checks are warnings (exit 0)."),
    ] = False,
    strict: Annotated[
        bool, typer.Option("--strict", help="Refuse input with non-finite points.")
    ] = False,
    memory: Annotated[
        str | None, typer.Option("--memory", help="Memory budget, e.g. 8G or 50%.")
    ] = None,
) -> None:
    """Options here apply to the subcommand; each subcommand accepts them too."""
    common.set_root_options(
        quiet=quiet,
        verbose=verbose,
        log=log,
        allow_failed=allow_failed,
        strict=strict,
        memory=memory,
    )
    progress.set_quiet(quiet)


#: Inputs read as maps (disparity PFM, 16-bit depth images), not as geometry.
MAP_SUFFIXES = (".pfm", ".png", ".pgm", ".tif", ".tiff", ".jpg", ".jpeg")


@command(app, "info", out=None)
def info_command(
    file: Annotated[
        Path,
        typer.Argument(help="Any file meshwright reads (PLY, OBJ, PCD, ..., PFM, depth PNG)."),
    ],
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    depth_scale: Annotated[
        float,
        typer.Option(
            help="16-bit depth images: stored values per metre (1000 = millimetres; TUM: 5000)."
        ),
    ] = 1000.0,
) -> None:
    """Type, counts, bounds (in the file's unit), fields and attributes of FILE; for a
    disparity PFM or depth image its size, valid pixels and value range."""
    from meshwright.core.checks import check_positive
    from meshwright.io import load
    from meshwright.report.summary import format_summary, summarize

    options: dict[str, Any] = {}
    if file.suffix.lower() in MAP_SUFFIXES:
        options["depth_scale"] = check_positive(depth_scale, "--depth-scale")
    obj = load(file, **options)
    if common.STATE.unit is not None and isinstance(obj, Mesh | PointCloud) and obj.unit is None:
        obj = obj.replace(unit=common.STATE.unit)
    summary = {"file": str(file), **summarize(obj)}
    warnings_ = list((getattr(obj, "meta", None) or {}).get("warnings", []))
    if warnings_:
        summary["warnings"] = warnings_
    typer.echo(json.dumps(summary, indent=2) if as_json else format_summary(summary))


@command(app, "convert", out=None, outputs=("dst",))
def convert_command(
    src: Annotated[Path, typer.Argument(help="Input file.")],
    dst: Annotated[Path, typer.Argument(help="Output file; its suffix picks the format.")],
    ascii_: Annotated[
        bool, typer.Option("--ascii", help="PLY/PCD: write text instead of binary.")
    ] = False,
    no_texture: Annotated[
        bool,
        typer.Option("--no-texture", help="Drop the texture image (keep geometry and UVs)."),
    ] = False,
) -> None:
    """Convert between formats (PLY, OBJ, GLB, OFF, PCD, XYZ/CSV, LAS/LAZ, point/edge lists, ...).

    Camera files convert among meshwright .json, Open3D .open3d.json, OpenCV .yml / .xml and
    (read only) Middlebury _par.txt.
    """
    from meshwright.io.convert import prepare_conversion
    from meshwright.io.registry import format_for, save

    options: dict[str, object] = {}
    if ascii_:
        suffix = format_for(dst)
        if suffix == ".ply":
            options["binary"] = False
        elif suffix == ".pcd":
            options["data"] = "ascii"
    format_for(dst)  # an unknown output type fails before reading
    obj = common.load_any(src)
    obj, notes = prepare_conversion(obj, src, dst, texture=not no_texture)
    for note in notes:
        progress.note(note)
    if isinstance(obj, PointCloud | Mesh):
        common.save_output(obj, dst, what=f"cloud read from {src}", **options)
    else:
        save(obj, dst, **options)
    progress.info(f"wrote {dst}")


@command(app, "render", out=None, outputs=("out",))
def render_command(
    src: Annotated[
        Path,
        typer.Argument(
            help="Mesh or point cloud file, a disparity PFM or a 16-bit depth image (PNG)."
        ),
    ],
    out: Annotated[Path, typer.Argument(help="Output PNG.")],
    view: Annotated[
        str,
        typer.Option(
            help="front|back|left|right|top|bottom|iso, or 'az=30,el=20' (degrees).",
        ),
    ] = "iso",
    width: Annotated[
        int | None,
        typer.Option(
            min=16, max=8192, help="Image width in pixels (default 800; a map: its own size)."
        ),
    ] = None,
    height: Annotated[
        int | None,
        typer.Option(
            min=16, max=8192, help="Image height in pixels (default 600; a map: its own size)."
        ),
    ] = None,
    up: Annotated[
        str,
        typer.Option(
            help="World axis shown upwards: auto (from the file type and how the data stands: "
            "OBJ/glTF and the Stanford bunny +y, LAS and terrains +z; the choice is shown with "
            "--verbose), +z, -z, +y, -y, +x, -x."
        ),
    ] = "auto",
    color_by: Annotated[
        str,
        typer.Option(
            help="auto, texture, vertex, grey, height, or the name of a scalar attribute."
        ),
    ] = "auto",
    colormap: Annotated[
        str | None,
        typer.Option(
            help="Colours for height, attributes and maps: viridis, turbo, jet, inferno, "
            "magma, plasma, cividis, gray (a '_r' suffix reverses), or categorical for labels "
            "(default: labels such as segment/cluster/scan categorical, else viridis; maps "
            "turbo)."
        ),
    ] = None,
    value_range: Annotated[
        str | None,
        typer.Option(
            "--range",
            help="'low,high' values at the ends of the colours (default: min and max; for "
            "meshes and clouds without far stray values, marked < / > on the bar).",
        ),
    ] = None,
    legend: Annotated[
        bool,
        typer.Option(
            "--legend/--no-legend",
            help="Colour bar with the range and unit (or the label legend) at the right.",
        ),
    ] = True,
    depth_scale: Annotated[
        float,
        typer.Option(
            help="Depth images: stored values per metre (1000 = millimetres, Kinect/Redwood; "
            "TUM RGB-D: 5000)."
        ),
    ] = 1000.0,
    depth_unit: Annotated[
        str, typer.Option(help="Depth images: unit of the colour bar: mm, cm, m or in.")
    ] = "mm",
) -> None:
    """Render a shaded picture of a mesh or point cloud, headless (no display needed), or a
    colour picture of a disparity PFM / 16-bit depth image (invalid pixels black)."""
    from meshwright.report.views import parse_view, resolve_up

    parsed_view = parse_view(view)
    if up.strip().lower() != "auto":
        resolve_up(up)  # a bad axis fails before any work
    limits = None if value_range is None else common.parse_floats(value_range, "--range", 2)
    if limits is not None and not limits[0] < limits[1]:
        raise ValidationError(f"`--range` needs low < high, got {value_range!r}")
    if src.suffix.lower() in MAP_SUFFIXES:
        _render_map(src, out, width, height, colormap, limits, legend, depth_scale, depth_unit)
        return
    from meshwright.report.render import render_to_png

    obj = common.load_any(src)
    if not isinstance(obj, Mesh | PointCloud):
        raise FormatError(f"holds a {type(obj).__name__}, not a mesh or point cloud", path=src)
    if up.strip().lower() != "auto":
        progress.debug(f"up axis {up} (from --up)")
    render_to_png(
        obj,
        out,
        view=parsed_view,
        width=width or 800,
        height=height or 600,
        up=up,
        source=src,
        color_by=color_by,
        colormap=colormap,
        value_range=limits,
        legend=legend,
    )
    progress.info(f"wrote {out}")


def _render_map(
    src: Path,
    out: Path,
    width: int | None,
    height: int | None,
    colormap: str | None,
    limits: list[float] | None,
    legend: bool,
    depth_scale: float,
    depth_unit: str,
) -> None:
    """``meshwright render`` of a disparity PFM or a 16-bit depth image."""
    from meshwright.core.checks import check_positive
    from meshwright.io.raster import read_raster
    from meshwright.report.images import DEPTH_UNITS, render_map_picture, save_image

    check_positive(depth_scale, "--depth-scale")
    common.require_choice(depth_unit, "--depth-unit", DEPTH_UNITS)
    if out.suffix.lower() != ".png":
        raise ValidationError(f"the output must be a .png file, got {out.name!r}")
    raster = read_raster(src, depth_scale=depth_scale)
    for text in raster.meta.get("warnings", []) or []:
        progress.note(f"{src.name}: {text}")
    if raster.kind == "disparity":
        values, unit = raster.values, "px"
    elif raster.kind == "depth":
        values, unit = raster.values / DEPTH_UNITS[depth_unit], depth_unit
    else:
        channels = "one channel" if raster.channels == 1 else f"{raster.channels} channels"
        raise FormatError(
            f"is an image of {raster.stored_dtype} pixels with {channels}, not a disparity map "
            "(one-channel PFM) or a 16-bit depth image; nothing to render",
            path=src,
        )
    try:
        picture = render_map_picture(
            values,
            kind=raster.kind,
            unit=unit,
            colormap=colormap,
            value_range=limits,
            legend=legend,
            size=(width, height),
        )
    except ValidationError as exc:
        raise ValidationError(f"{src}: {exc}; nothing written") from None
    save_image(picture, out)
    progress.info(f"wrote {out}")


@command(app, "demo", out="folder", unit=False)
def demo_command(
    out: Annotated[Path, typer.Option(help="Output folder (created; files are replaced).")] = Path(
        "demo_out"
    ),
    seed: Annotated[int, typer.Option(help="Random seed of the synthetic scene and noise.")] = 0,
    frames: Annotated[
        int, typer.Option(min=2, max=400, help="Number of simulated RGB-D frames.")
    ] = 40,
) -> None:
    """Run the built-in demo: a synthetic Kinect sequence around a known scene, tracked,
    fused into a coloured mesh, and measured against the truth (report.html)."""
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
        rgbd,
        stereo,
        synth,
        texture,
        triangulate,
    )

    app.add_typer(calibrate.app, name="calibrate")
    app.add_typer(cloud.app, name="cloud")
    app.add_typer(mesh.app, name="mesh")
    app.add_typer(nurbs.app, name="nurbs")
    app.add_typer(stereo.app, name="stereo")
    app.add_typer(evaluate.app, name="evaluate")
    app.add_typer(synth.app, name="synth")
    triangulate.register(app)
    register.register(app)
    texture.register(app)
    rgbd.register(app)
    quality.register(app)


_register_subcommands()


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """Python warnings reach the user as ``note:`` lines, without a source line."""
    progress.note(str(message))


def _usage_line(exc: click_exceptions.UsageError) -> str:
    where = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
    text = " ".join(exc.format_message().split())
    return f"error: {text}{where}"


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the app and map outcomes to exit codes.

    MeshwrightError and usage errors print one ``error:`` line and exit 2; a result that
    failed its checks prints ``failed: ...`` last and exits 3; an operating-system error on an
    output prints one line and exits 2.
    """
    warnings.showwarning = _show_warning
    try:
        code = app(args=argv, prog_name="meshwright", standalone_mode=False)
    except CheckFailedError as exc:
        typer.echo(f"failed: {exc}", err=True)
        sys.exit(common.EXIT_CHECK_FAILED)
    except MeshwrightError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(common.EXIT_BAD_INPUT)
    except click_exceptions.NoArgsIsHelpError as exc:
        typer.echo(exc.ctx.get_help() if exc.ctx is not None else str(exc))
        sys.exit(common.EXIT_BAD_INPUT)
    except click_exceptions.UsageError as exc:
        typer.echo(_usage_line(exc), err=True)
        sys.exit(common.EXIT_BAD_INPUT)
    except (typer.Abort, EOFError):
        typer.echo("interrupted", err=True)
        sys.exit(130)
    except click_exceptions.ClickException as exc:
        typer.echo(f"error: {' '.join(exc.format_message().split())}", err=True)
        sys.exit(common.EXIT_BAD_INPUT)
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)
    except OSError as exc:  # a file-system failure that no reader or writer mapped
        where = f"{exc.filename}: " if exc.filename else ""
        typer.echo(f"error: {where}{exc.strerror or exc}", err=True)
        sys.exit(common.EXIT_BAD_INPUT)
    finally:
        progress.set_log(None)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
