"""``meshwright cloud fit``: least-squares or RANSAC fit of a geometric element to a cloud.

Parses options, calls :mod:`meshwright.cloud.fitting` / :mod:`meshwright.cloud.fitting_ransac`,
writes the parameters, RMS and standard deviations to OUT (JSON), ``metrics.json`` beside it,
and prints them. No algorithm of its own.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from meshwright.cli import common
from meshwright.core import progress


def fit_command(
    src: Annotated[Path, typer.Argument(help="Point cloud file (PLY, XYZ, PCD, LAS, ...).")],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help="Output JSON with the fitted parameters, RMS and standard deviations (unit "
            "of the input; directions unitless); OUT-stem.metrics.json is written beside it.",
        ),
    ],
    shape: Annotated[
        str, typer.Option(help="Element to fit: plane, sphere, cylinder, circle or line.")
    ] = "plane",
    ransac: Annotated[
        float | None,
        typer.Option(
            "--ransac",
            min=0.0,
            help="RANSAC inlier distance, unit of the input; omitted: least squares on all points.",
        ),
    ] = None,
    iterations: Annotated[int, typer.Option(min=1, help="Most RANSAC samples (count).")] = 10000,
    seed: Annotated[int, typer.Option(help="Random seed of the RANSAC samples.")] = 0,
    min_radius: Annotated[
        float | None,
        typer.Option("--min-radius", help="RANSAC: smallest radius accepted, unit of the input."),
    ] = None,
    max_radius: Annotated[
        float | None,
        typer.Option("--max-radius", help="RANSAC: largest radius accepted, unit of the input."),
    ] = None,
) -> None:
    """Fit a plane, sphere, cylinder, circle or line (least squares, or RANSAC then least
    squares on the inliers) and report parameters with standard deviations."""
    from meshwright.cloud.fitting import FITTERS, fit_shape
    from meshwright.cloud.fitting_ransac import RANSAC_FITTERS
    from meshwright.core.atomic import write_text_atomic
    from meshwright.core.errors import ValidationError
    from meshwright.report.metrics import dumps_metrics, quantity

    if shape not in FITTERS:
        raise ValidationError(f"`--shape` must be one of {sorted(FITTERS)}, got {shape!r}")
    cloud = common.load_cloud(src)
    unit = common.unit_of(cloud)
    common.check_length(ransac, "--ransac", cloud.points, unit)
    payload: dict[str, Any] = {"shape": shape, "method": "lsq", "points": len(cloud)}
    if ransac is not None:
        options: dict[str, Any] = {"iterations": iterations, "seed": seed}
        radius_given = min_radius is not None or max_radius is not None
        if shape in ("sphere", "circle", "cylinder") and radius_given:
            options["radius_range"] = (
                0.0 if min_radius is None else min_radius,
                float("inf") if max_radius is None else max_radius,
            )
        with progress.status("RANSAC fit"):
            rfit = RANSAC_FITTERS[shape](cloud, ransac, **options)
        fit = rfit.fit
        payload.update(
            method="ransac",
            threshold=quantity(ransac, unit),
            inliers=rfit.n_inliers,
            hypotheses=rfit.hypotheses,
        )
    else:
        fit = fit_shape(cloud, shape)
    payload["parameters"] = fit.parameters()
    payload["rms"] = quantity(fit.rms, unit, note="RMS of orthogonal distances")
    payload["sigma0"] = quantity(fit.sigma0, unit)
    payload["unit"] = cloud.unit
    write_text_atomic(out, dumps_metrics(payload))
    common.write_output_metrics(out, "fit", payload, command_name="cloud fit")

    typer.echo(f"{shape} fit ({payload['method']}) to {len(cloud)} points of {src.name}")
    if ransac is not None:
        typer.echo(f"  inliers {payload['inliers']} within {common.length_text(ransac, unit)}")
    params = fit.parameters()
    std = params.pop("std")
    for key, value in params.items():
        suffix = "" if key in ("normal", "direction", "axis") or not unit else f" {unit}"
        typer.echo(f"  {key}: {_fmt(value)} ± {_fmt(std.get(key, float('nan')))}{suffix}")
    u = f" {unit}" if unit else ""
    typer.echo(f"  RMS {fit.rms:.6g}{u}, sigma0 {fit.sigma0:.6g}{u}")


def _fmt(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:.6g}" for v in value) + "]"
    return f"{value:.6g}"


def register(app: typer.Typer) -> None:
    """Add ``fit`` to the ``cloud`` sub-app."""
    common.command(app, "fit")(fit_command)
