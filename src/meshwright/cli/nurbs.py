"""``meshwright nurbs fit``: seed 004's NURBS surface fit of a grid mesh or a cloud.

The command parses options, calls :func:`meshwright.surface.nurbs_fit.fit_nurbs`, writes
``DIR/surface.json`` (control net, weights, knots, degrees, unit), ``DIR/sampled.ply`` (the
surface sampled to a mesh) and ``DIR/metrics.json`` (RMS and max residual before / after
Levenberg-Marquardt, per-iteration cost), and prints a short summary. No algorithm of its own.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from meshwright.core.errors import FormatError, ValidationError

app = typer.Typer(help="NURBS surfaces (seed 004): least-squares fit, LM refinement, sampling.")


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


def _load_points(path: Path) -> Any:
    from meshwright.core.mesh import Mesh
    from meshwright.core.pointcloud import PointCloud
    from meshwright.io import load

    obj = load(path)
    if not isinstance(obj, Mesh | PointCloud):
        raise FormatError(f"holds a {type(obj).__name__}, not a mesh or point cloud", path=path)
    return obj


def fit_command(
    src: Annotated[
        Path,
        typer.Argument(
            help="Input mesh or point cloud (PLY, OBJ, XYZ, ...). A mesh with the vertex "
            "attribute grid_index is parameterised by its grid, anything else by its best plane."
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
            help="Refine weights, knots and parameters by Levenberg-Marquardt after the "
            "linear fit.",
        ),
    ] = True,
    knots: Annotated[
        str, typer.Option("--knots", help="Knot placement: averaging (data-driven) or uniform.")
    ] = "averaging",
    iterations: Annotated[
        int, typer.Option("--iterations", min=1, help="LM evaluations per round.")
    ] = 20,
    weight_constraint: Annotated[
        str,
        typer.Option(
            "--weight-constraint",
            help="Keep LM weights positive by a hard bound (bound) or seed 004's penalty.",
        ),
    ] = "bound",
    smoothing: Annotated[
        float | None,
        typer.Option(
            "--smoothing",
            help="Relative control-net regularisation of the linear fit (>= 0, unitless); "
            "default: none, or 1e-6 when some knot spans hold no data.",
        ),
    ] = None,
    samples: Annotated[
        str,
        typer.Option("--samples", help="Sampled mesh resolution 'N' or 'N,M' (u, v), each >= 2."),
    ] = "60,60",
    max_lm_points: Annotated[
        int,
        typer.Option(
            "--max-lm-points",
            min=4,
            help="LM refines on a random subset of this many points; the linear fit and the "
            "reported RMS use all points.",
        ),
    ] = 5000,
) -> None:
    """Fit a NURBS surface; write its control net (JSON), a sampled mesh and the fit RMS."""
    from meshwright.io import save
    from meshwright.report.metrics import quantity, write_metrics
    from meshwright.surface.bspline import sample_mesh, write_surface_json
    from meshwright.surface.nurbs_fit import fit_nurbs

    n_control = _ints(control, "--control")
    n_samples = _ints(samples, "--samples")
    data = _load_points(src)
    fit = fit_nurbs(
        data,
        degree=degree,
        n_control=n_control,
        knots=knots,
        optimize=optimize,
        max_iterations=iterations,
        weight_constraint=weight_constraint,
        smoothing=smoothing,
        max_lm_points=max_lm_points,
    )
    mesh = sample_mesh(fit.surface, *n_samples)
    out.mkdir(parents=True, exist_ok=True)
    surface_path = write_surface_json(fit.surface, out / "surface.json")
    save(mesh, out / "sampled.ply")
    unit = fit.unit or "unit"
    metrics = fit.metrics()
    for key in ("rms_before_lm", "max_before_lm", "rms", "max"):
        metrics[key] = quantity(metrics[key], unit)
    metrics.update(
        input=str(src),
        optimize=optimize,
        knots=knots,
        weight_constraint=weight_constraint,
        samples=list(n_samples),
    )
    metrics_path = write_metrics({"nurbs_fit": metrics}, out / "metrics.json")
    typer.echo(
        f"nurbs fit: {len(fit.residuals)} points, {n_control[0]} x {n_control[1]} control "
        f"points, degree {degree}; RMS {fit.rms_linear:.4g} -> {fit.rms:.4g} {unit} "
        f"(max {fit.max_linear:.4g} -> {fit.max_error:.4g}), {fit.n_iterations} LM iterations"
    )
    typer.echo(f"wrote {surface_path}, {out / 'sampled.ply'} and {metrics_path}")


def register(app: typer.Typer) -> None:
    """Add ``fit`` to ``app`` (the ``nurbs`` sub-app)."""
    app.command("fit")(fit_command)


@app.callback()
def _nurbs() -> None:
    """NURBS surfaces (seed 004): least-squares fit, LM refinement, sampling."""


register(app)
