"""``meshwright nurbs fit``: NURBS surface fit of a grid mesh or a cloud (laser-scanner paper).

The command parses options, refuses sizes that would not fit in memory before reading
anything, calls :func:`meshwright.surface.nurbs_fit.fit_nurbs`, writes ``DIR/surface.json``
(control net, weights, knots, degrees, unit), ``DIR/sampled.ply`` (the surface sampled to a mesh,
trimmed to where data supports it) and ``DIR/metrics.json`` (RMS and max residual before /
after Levenberg-Marquardt, per-iteration cost, the checks), and prints a short summary. A fit
that fails its checks (it leaves the data's bounding box, ends worse than it started, ...)
still writes its outputs and ends with exit 3. No algorithm of its own.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import typer

from meshwright.cli import common
from meshwright.core.errors import ValidationError

METHOD = (
    "NURBS fit (least squares, then Levenberg-Marquardt over control points, weights and knots)"
)

app = typer.Typer(help=f"{METHOD}, sampled where the data supports it.")


def _ints(text: str, option: str) -> tuple[int, int]:
    parts = text.split(",")
    try:
        values = [int(v) for v in parts]
    except ValueError:
        raise ValidationError(f"`{option}` must be N or N,M (integers), got {text!r}") from None
    if len(values) == 1:
        return values[0], values[0]
    if len(values) != 2:
        raise ValidationError(f"`{option}` must be N or N,M, got {len(values)} numbers")
    return values[0], values[1]


def _refuse_large(
    samples: str, n_samples: tuple[int, int], control: str, n_control: tuple[int, int], degree: int
) -> None:
    """Refuse, before reading the input, sample grids and control nets too large for memory."""
    from meshwright.core.resources import check_memory, memory_budget
    from meshwright.surface.bspline import SAMPLE_BYTES, sample_memory
    from meshwright.surface.nurbs_fit import fit_memory

    if min(n_samples) < 2:
        raise ValidationError(f"`--samples` must be at least 2 in each direction, got {samples!r}")
    most = max(2, math.isqrt(max(0, memory_budget() // SAMPLE_BYTES)))
    check_memory(
        sample_memory(*n_samples, n_control),
        option=f"--samples {samples}",
        what=f"the {n_samples[0]:,} x {n_samples[1]:,} sampled surface",
        advice=f"use at most about {most:,} per direction (60 is plenty to view the surface)",
    )
    nc = n_control[0] * n_control[1]
    check_memory(
        fit_memory(nc, n_control, (degree, degree), max_lm_points=nc),
        option=f"--control {control}",
        what=f"the {n_control[0]:,} x {n_control[1]:,} control net",
        advice="use at most a few hundred control points per direction",
    )


def fit_command(
    src: Annotated[
        Path,
        typer.Argument(
            help="Input mesh or point cloud (PLY, OBJ, XYZ, ...). Points with the attribute "
            "grid_index (and a known grid shape) are parameterised by their grid, anything "
            "else by its best plane."
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out", help="Output folder: surface.json, sampled.ply and metrics.json go there."
        ),
    ],
    degree: Annotated[
        int, typer.Option("--degree", help="Degree in u and v (1-9; 3 = bicubic).")
    ] = 3,
    control: Annotated[
        str,
        typer.Option("--control", help="Control points 'N' or 'N,M' (u, v); needs N*M points."),
    ] = "8,8",
    optimize: Annotated[
        bool,
        typer.Option(
            "--optimize/--no-optimize",
            help="Refine control points, weights, knots and parameters by "
            "Levenberg-Marquardt after the linear least squares.",
        ),
    ] = True,
    knots: Annotated[
        str, typer.Option("--knots", help="Knot placement: averaging (data-driven) or uniform.")
    ] = "averaging",
    iterations: Annotated[
        int,
        typer.Option("--iterations", min=1, help="Levenberg-Marquardt evaluations per round."),
    ] = 20,
    weight_constraint: Annotated[
        str,
        typer.Option(
            "--weight-constraint",
            help="Keep the weights positive by hard bounds (bound) or by a cubic penalty "
            "below the lower bound (penalty).",
        ),
    ] = "bound",
    smoothing: Annotated[
        float | None,
        typer.Option(
            "--smoothing",
            help="Thin-plate penalty on the whole control net, relative to the data term "
            "(>= 0, unitless); default: none, or 1e-6 where the least squares is singular.",
        ),
    ] = None,
    support_smoothing: Annotated[
        float,
        typer.Option(
            "--support-smoothing",
            help="Thin-plate penalty on control points without data under them, relative to "
            "the data term (>= 0, unitless; 0 leaves them free, as plain least squares).",
        ),
    ] = 0.01,
    samples: Annotated[
        str,
        typer.Option("--samples", help="Sampled mesh resolution 'N' or 'N,M' (u, v), each >= 2."),
    ] = "60,60",
    trim: Annotated[
        bool,
        typer.Option(
            "--trim/--no-trim",
            help="Sample only where data supports the surface (parameter cells holding data, "
            "near data points); --no-trim samples the whole parameter rectangle.",
        ),
    ] = True,
    max_lm_points: Annotated[
        int,
        typer.Option(
            "--max-lm-points",
            min=4,
            help="Levenberg-Marquardt refines on a subset of this many points spread over the "
            "surface; the linear fit and the reported RMS use all points.",
        ),
    ] = 5000,
) -> None:
    """Fit a NURBS surface (least squares, then Levenberg-Marquardt over control points,
    weights and knots); write its control net (JSON), a sampled mesh and the fit RMS."""
    from meshwright.core import progress
    from meshwright.core.resources import check_memory
    from meshwright.report.metrics import quantity
    from meshwright.surface.bspline import write_surface_json
    from meshwright.surface.nurbs_fit import fit_memory, fit_nurbs

    n_control = _ints(control, "--control")
    n_samples = _ints(samples, "--samples")
    common.require_choice(knots, "--knots", ("averaging", "uniform"))
    common.require_choice(weight_constraint, "--weight-constraint", ("bound", "penalty"))
    _refuse_large(samples, n_samples, control, n_control, degree)
    cloud = common.load_points(src)
    check_memory(
        fit_memory(len(cloud), n_control, (degree, degree), max_lm_points),
        option=f"--control {control} on {len(cloud):,} points",
        what="the NURBS fit",
        advice="use fewer control points or thin the input (meshwright cloud downsample)",
    )
    fit = fit_nurbs(
        cloud,
        degree=degree,
        n_control=n_control,
        knots=knots,
        optimize=optimize,
        max_iterations=iterations,
        weight_constraint=weight_constraint,
        smoothing=smoothing,
        support_smoothing=support_smoothing,
        max_lm_points=max_lm_points,
    )
    with progress.status(f"sampling the surface ({n_samples[0]} x {n_samples[1]})"):
        mesh = fit.sample(*n_samples, trim=trim)
    reasons = fit.reasons_for(mesh) if trim else fit.reasons
    for reason in reasons:
        common.check_failed(reason)
    out.mkdir(parents=True, exist_ok=True)
    surface_path = write_surface_json(fit.surface, out / "surface.json")
    written = [str(surface_path)]
    if mesh.n_faces:
        common.save_output(mesh, out / "sampled.ply", what="sampled surface")
        written.append(str(out / "sampled.ply"))
    unit = common.unit_of(cloud)
    metrics: dict[str, Any] = fit.metrics()
    for key in ("rms_before_lm", "max_before_lm", "rms", "max", "box_excess", "box_margin"):
        metrics[key] = quantity(metrics[key], unit)
    metrics.update(
        unit=unit or None,
        method=METHOD,
        optimize=optimize,
        knots=knots,
        weight_constraint=weight_constraint,
        samples=list(n_samples),
        trim=trim,
        sampled_vertices=mesh.n_vertices,
        sampled_faces=mesh.n_faces,
        sampled_box_excess=quantity(fit.excess(mesh.vertices), unit),
        ok=not reasons,
        reasons=list(reasons),
    )
    metrics_path = common.write_output_metrics(out, "nurbs_fit", metrics, command_name="nurbs fit")
    written.append(str(metrics_path))
    shown = f" {unit}" if unit else ""
    common.echo(
        f"nurbs fit: {len(fit.residuals):,} points, {n_control[0]} x {n_control[1]} control "
        f"points, degree {degree}; RMS {fit.rms_linear:.4g} -> {fit.rms:.4g}{shown} "
        f"(max {fit.max_linear:.4g} -> {fit.max_error:.4g}), {fit.n_iterations} "
        f"Levenberg-Marquardt iterations; sampled {mesh.n_faces:,} faces over the data"
    )
    common.echo(f"wrote {', '.join(written)}")


def register(app: typer.Typer) -> None:
    """Add ``fit`` to ``app`` (the ``nurbs`` sub-app)."""
    common.command(app, "fit", out="folder")(fit_command)


@app.callback()
def _nurbs() -> None:
    """NURBS fit (least squares, then Levenberg-Marquardt), sampled where data supports it."""


register(app)
