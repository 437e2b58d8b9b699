"""``meshwright calibrate dlt``: cameras from 3D control points (DLT + refinement).

The command parses options, reads the control points and observations CSVs, calls
:func:`meshwright.geometry.dlt_calibration.calibrate_dlt`, prints the summary (RMS per camera,
worst points) and writes the cameras file, ``OUT-stem.metrics.json`` beside it and the
calibration report (:func:`meshwright.report.calibration_report.write_dlt_report`) into
``OUT-stem_report/`` (``--report DIR`` elsewhere, ``--no-report`` none).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Any, Literal, cast

import typer

from meshwright.cli import common
from meshwright.cli.calibrate_board import (
    NOREPORT_HELP,
    REPORT_HELP,
    report_folder,
    write_command_metrics,
    write_report,
    wrote,
)
from meshwright.core.errors import FormatError, ValidationError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".ppm", ".pgm")


def parse_image_size(text: str) -> tuple[int, int]:
    """``"640x480"`` -> (640, 480) pixels.

    Raises:
        ValidationError: not ``WIDTHxHEIGHT`` with positive integers.
    """
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match or int(match[1]) == 0 or int(match[2]) == 0:
        raise ValidationError(
            f"`--image-size` must be WIDTHxHEIGHT in pixels such as 640x480, got {text!r}"
        )
    return int(match[1]), int(match[2])


def image_sizes_from_folder(folder: Path, names: list[str]) -> dict[str, tuple[int, int]]:
    """Size (width, height) in pixels of the image of each camera name in ``folder``.

    A camera named ``left01.jpg`` reads ``folder/left01.jpg``; one named ``photo_00`` reads
    the single ``folder/photo_00.<png|jpg|...>``. Only the image headers are read (Pillow).

    Raises:
        FormatError: a missing, ambiguous or unreadable image (naming the camera).
    """
    from PIL import Image, UnidentifiedImageError

    if not folder.is_dir():
        raise FormatError("is not a folder of images (--images)", path=folder)
    sizes = {}
    for name in names:
        path = folder / name
        if not path.is_file():
            found = [
                p
                for p in sorted(folder.glob(f"{glob_escape(name)}.*"))
                if p.suffix.lower() in IMAGE_SUFFIXES
            ]
            if len(found) != 1:
                what = "no image" if not found else f"{len(found)} images"
                raise FormatError(
                    f"{what} for camera {name!r} (looked for {name} and {name}.<image suffix>)",
                    path=folder,
                )
            path = found[0]
        try:
            with Image.open(path) as im:
                sizes[name] = (int(im.size[0]), int(im.size[1]))
        except (OSError, UnidentifiedImageError, ValueError) as exc:
            raise FormatError(f"cannot read the image size: {exc}", path=path) from None
    return sizes


def glob_escape(name: str) -> str:
    """``name`` with the glob metacharacters ``*?[`` escaped."""
    return re.sub(r"([*?\[])", r"[\1]", name)


def _distortion(text: str) -> tuple[str, ...]:
    value = text.strip().lower()
    if value in ("none", "no", "0", ""):
        return ()
    return tuple(part.strip() for part in value.split(",") if part.strip())


def _parameter_unit(name: str, unit: str) -> str:
    if name in ("rx", "ry", "rz"):
        return "rad"
    if name in ("tx", "ty", "tz"):
        return unit
    return "px" if name in ("fx", "fy", "cx", "cy") else "1"


def _metrics(result: Any, unit: str | None) -> dict[str, Any]:
    from meshwright.report.metrics import quantity

    u = unit or ""
    cams = {}
    for c in result.cameras:
        cam = c.camera
        entry: dict[str, Any] = {
            "rms": quantity(c.rms, "px"),
            "rms_linear": quantity(c.rms_linear, "px"),
            "n_points": len(c.point_names),
            "fx": quantity(cam.fx, "px"),
            "fy": quantity(cam.fy, "px"),
            "cx": quantity(cam.cx, "px"),
            "cy": quantity(cam.cy, "px"),
            "skew_linear": quantity(c.skew, "px"),
            "center": quantity(cam.center.tolist(), u),
            "distortion": dict(zip(("k1", "k2", "p1", "p2", "k3"), cam.dist.tolist(), strict=True)),
            "thickness": c.thickness,
            "condition": c.condition,
        }
        if c.covariance is not None:
            entry["sigma0"] = quantity(c.sigma0, "px", note="a-posteriori, unit weight = 1 px")
            entry["std"] = {
                name: quantity(value, _parameter_unit(name, u)) for name, value in c.std.items()
            }
        cams[c.name] = entry
    return {
        "dlt": {
            "rms": quantity(result.rms, "px"),
            "n_cameras": len(result.cameras),
            "n_points": len(result.points),
            "iterations": result.iterations,
            "converged": result.converged,
            "last_change": quantity(float(result.changes[-1]) if result.iterations else None, u),
            "worst_points": [
                {"name": n, "rms": quantity(r, "px")} for n, r in result.worst_points(5)
            ],
            "ignored_points": list(result.ignored_points),
            "cameras": cams,
        }
    }


def register(app: typer.Typer) -> None:
    """Add the ``dlt`` command to ``app`` (the ``calibrate`` sub-app)."""

    @common.command(app, "dlt")
    def dlt_command(
        control: Annotated[
            Path,
            typer.Option(
                help="Control points CSV (name,X,Y,Z; '# unit: mm' line optional), world unit."
            ),
        ],
        observations: Annotated[
            Path, typer.Option(help="Observations CSV (camera,point,u,v[,sigma]), pixels.")
        ],
        out: Annotated[
            Path,
            typer.Option(help="Cameras file to write (.json); OUT-stem.metrics.json beside it."),
        ],
        image_size: Annotated[
            str | None,
            typer.Option(help="Size of every image, WIDTHxHEIGHT in pixels (e.g. 640x480)."),
        ] = None,
        images: Annotated[
            Path | None,
            typer.Option(
                help="Folder with the images, named like the cameras, to read their sizes "
                "(pixels) from."
            ),
        ] = None,
        iterate: Annotated[
            bool,
            typer.Option(
                help="Iterate: recompute the control points by forward intersection from all "
                "images and re-run the DLT until they move less than --tol."
            ),
        ] = True,
        refine: Annotated[
            bool,
            typer.Option(
                help="Nonlinear refinement of the reprojection error (pixels) with distortion."
            ),
        ] = True,
        tol: Annotated[
            float | None,
            typer.Option(
                help="Iteration threshold on the largest point movement, in the control points' "
                "unit (default: 1e-9 of their extent)."
            ),
        ] = None,
        distortion: Annotated[
            str,
            typer.Option(
                help="Distortion terms refined (unitless): comma-separated from k1,k2,p1,p2,k3, "
                "or none."
            ),
        ] = "k1,k2,p1,p2",
        shared_intrinsics: Annotated[
            bool,
            typer.Option(help="Refine one K and distortion for all images (one camera body)."),
        ] = False,
        solver: Annotated[
            str,
            typer.Option(help="Linear solver: svd, or normal-equations (as in the DLT papers)."),
        ] = "svd",
        datum: Annotated[
            str,
            typer.Option(
                help="Datum of the iteration: projective (points held to the control frame) "
                "or free (the published iteration as printed; drifts)."
            ),
        ] = "projective",
        report: Annotated[Path | None, typer.Option("--report", help=REPORT_HELP)] = None,
        no_report: Annotated[bool, typer.Option("--no-report", help=NOREPORT_HELP)] = False,
    ) -> None:
        """Calibrate cameras from 3D control points and their image observations (DLT).

        The direct linear transformation gives each image's projection matrix, decomposed
        into K, R and t; optionally the control points are re-intersected from all images
        and the DLT repeated, and the cameras refined with distortion. Writes the cameras
        file, OUT-stem.metrics.json and the calibration report.
        """
        from meshwright.geometry.dlt import Solver
        from meshwright.geometry.dlt_calibration import calibrate_dlt
        from meshwright.io.cameras import write_cameras
        from meshwright.io.observations import read_control_points, read_observations
        from meshwright.report.calibration_report import write_dlt_report

        folder = report_folder(out, report, no_report)

        if (image_size is None) == (images is None):
            raise ValidationError(
                "give the image size with exactly one of --image-size WIDTHxHEIGHT or --images DIR"
            )
        solvers = {"svd": "svd", "normal-equations": "normal_equations"}
        if solver not in solvers:
            raise ValidationError(f"`--solver` must be svd or normal-equations, got {solver!r}")
        ctrl = read_control_points(control)
        obs = read_observations(observations)
        sizes: Any = None
        if image_size is not None:
            sizes = parse_image_size(image_size)
        elif images is not None:
            sizes = image_sizes_from_folder(images, list(obs.camera_names))
        result = calibrate_dlt(
            ctrl,
            obs,
            image_sizes=sizes,
            iterate=iterate,
            tol=tol,
            datum=cast(Literal["projective", "free"], datum),
            refine=refine,
            distortion=_distortion(distortion),
            shared_intrinsics=shared_intrinsics,
            solver=cast(Solver, solvers[solver]),
        )
        unit = ctrl.unit or common.STATE.unit
        write_cameras(result.camera_list(), out, unit=unit)
        metrics_path = write_command_metrics(out, "calibrate dlt", _metrics(result, unit), folder)
        page = write_report(
            folder,
            write_dlt_report,
            result,
            obs,
            unit=unit,
            config={
                "control": str(control),
                "observations": str(observations),
                "image_size": image_size,
                "images": None if images is None else str(images),
                "iterate": iterate,
                "refine": refine,
                "tol": tol,
                "distortion": list(_distortion(distortion)),
                "shared_intrinsics": shared_intrinsics,
                "solver": solver,
                "datum": datum,
            },
            inputs={
                "control points": str(control),
                "observations": str(observations),
                "unit": unit or "(not stated)",
                "cameras file": str(out),
                "metrics file": str(metrics_path),
            },
        )
        typer.echo(
            f"DLT calibration of {len(result.cameras)} images from {len(result.points)} "
            f"control points ({'refined' if refine else 'linear'}):"
        )
        for c in result.cameras:
            s0 = f", sigma0 {c.sigma0:.3f} px" if c.covariance is not None else ""
            typer.echo(
                f"  {c.name}: RMS {c.rms:.3f} px (linear {c.rms_linear:.3f} px){s0}, "
                f"fx {c.camera.fx:.1f} px, fy {c.camera.fy:.1f} px, skew (linear) "
                f"{c.skew:.2f} px, {len(c.point_names)} points"
            )
        if iterate:
            state = "converged" if result.converged else "NOT converged"
            last = float(result.changes[-1]) if result.iterations else 0.0
            typer.echo(
                f"  iterative DLT (control points re-intersected): {result.iterations} "
                f"iterations, {state}, last change "
                f"{last:.3g} {unit or '(world unit)'}"
            )
        worst = ", ".join(f"{n} {r:.3f} px" for n, r in result.worst_points(5))
        typer.echo(f"  RMS {result.rms:.3f} px; worst points: {worst}")
        if result.ignored_points:
            typer.echo(
                f"  ignored {len(result.ignored_points)} observed points that are not control "
                f"points: {', '.join(result.ignored_points[:5])}"
            )
        typer.echo(wrote(out, metrics_path, page))
