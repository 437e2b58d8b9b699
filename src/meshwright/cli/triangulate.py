"""``meshwright triangulate``: forward ray intersection of observed image points.

The command reads a cameras file and an observations CSV, intersects every point with
:func:`meshwright.geometry.intersection.intersect`, writes the solved points to a PLY that
carries their precision and flags as properties, prints a summary and writes
``OUT-stem.metrics.json`` beside the PLY. Cameras that share one projection centre (no
baseline) are refused; points seen only from one centre are flagged ``NO_BASELINE`` and not
counted as good. It holds no algorithm of its own.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from meshwright.cli import common
from meshwright.core import progress
from meshwright.core.camera import Camera
from meshwright.core.errors import FormatError
from meshwright.core.pointcloud import PointCloud


def _read_cameras(path: Path) -> tuple[list[Camera], str | None]:
    from meshwright.io import load
    from meshwright.io.cameras import read_cameras_and_unit

    if path.suffix.lower() == ".json":
        return read_cameras_and_unit(path)
    cameras = load(path)
    if not isinstance(cameras, list) or not all(isinstance(c, Camera) for c in cameras):
        raise FormatError(
            "is not a cameras file (expected meshwright cameras .json or Middlebury _par.txt)",
            path=path,
        )
    return cameras, None


def _median(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if len(finite) else float("nan")


def triangulate_command(
    cameras: Annotated[
        Path,
        typer.Option(
            "--cameras",
            help="Cameras file: meshwright cameras .json or Middlebury _par.txt (K in pixels, "
            "R, t world to camera, t in the project's length unit).",
        ),
    ],
    observations: Annotated[
        Path,
        typer.Option(
            "--observations",
            help="Observations CSV 'camera,point,u,v[,sigma]': measured pixels (u, v) and "
            "optional a-priori sigma in pixels.",
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help="Output PLY of the solved points (project length unit) with properties "
            "covariance_0..8 (length²), sigma0, rays, angle (degrees), flags (bits: 1 too few "
            "rays, 2 small angle, 4 behind or in the plane of a camera, 8 not converged, "
            "16 singular, 32 bad observation, 64 no baseline), point_index; "
            "OUT-stem.metrics.json is written beside it.",
        ),
    ],
    sigma_px: Annotated[
        float | None,
        typer.Option(
            "--sigma-px",
            min=0.0,
            help="A-priori standard deviation of one image coordinate, pixels: adds the a-priori "
            "covariance (covariance_apriori_0..8, unit²) and overrides the sigma column.",
        ),
    ] = None,
    min_angle: Annotated[
        float,
        typer.Option(
            "--min-angle",
            min=0.0,
            max=180.0,
            help="Flag points whose largest angle between two rays is smaller, degrees.",
        ),
    ] = 1.0,
    min_rays: Annotated[
        int,
        typer.Option(
            "--min-rays", min=2, help="Points seen in fewer images are left out (count >= 2)."
        ),
    ] = 2,
    model: Annotated[
        str,
        typer.Option(
            help="'exact' (distortion Jacobian in the weights) or 'linearised' (the classical "
            "collinearity iteration: distortion corrections evaluated at the estimate, their "
            "derivatives omitted); identical without lens distortion.",
        ),
    ] = "exact",
    max_iter: Annotated[
        int, typer.Option("--max-iter", min=1, help="Most Gauss-Newton iterations (count).")
    ] = 10,
) -> None:
    """Intersect observed image points from several calibrated cameras (least-squares forward
    ray intersection), with per-point covariance, sigma0 and residuals. Cameras that share
    one projection centre are refused (no baseline)."""
    from meshwright.core.progress import warn
    from meshwright.geometry.intersection import IntersectionFlag, intersect
    from meshwright.io.observations import read_observations
    from meshwright.report.metrics import quantity

    cams, unit = _read_cameras(cameras)
    obs = read_observations(observations)
    known = {c.name for c in cams}
    missing = [name for name in obs.camera_names if name not in known]
    if missing:
        raise FormatError(
            f"names {len(missing)} camera(s) that {cameras} does not hold: {missing[:10]}",
            path=observations,
        )
    with progress.status("forward intersection"):
        result = intersect(
            cams,
            obs,
            sigma_px=sigma_px,
            min_angle_deg=min_angle,
            min_rays=min_rays,
            model=model,  # type: ignore[arg-type]
            max_iter=max_iter,
        )
    solved = np.flatnonzero(result.solved)
    attributes: dict[str, Any] = {
        "covariance": result.covariance[solved],
        "sigma0": result.sigma0[solved],
        "rays": result.rays[solved],
        "angle": result.angle_deg[solved],
        "flags": result.flags[solved],
        "point_index": solved.astype(np.int64),
    }
    if result.covariance_apriori is not None:
        attributes["covariance_apriori"] = result.covariance_apriori[solved]
    common.save_output(
        PointCloud(result.points[solved], attributes=attributes, unit=unit),
        out,
        what="triangulated point set",
    )
    n_no_baseline = result.flag_counts()["NO_BASELINE"]
    if n_no_baseline:
        warn(
            f"{n_no_baseline} points are seen only from cameras that share one projection "
            "centre (no baseline): flagged NO_BASELINE, not good"
        )

    # summary: overall, per flag, per point
    lu = unit or ""
    s0_unit = "px" if obs.sigma is None or sigma_px is not None else "1"
    finite = np.isfinite(result.residuals).all(axis=1)
    v2 = np.where(finite, np.sum(np.nan_to_num(result.residuals) ** 2, axis=1), 0.0)
    n_obs = np.bincount(obs.point_index, weights=finite, minlength=len(result))
    with np.errstate(invalid="ignore", divide="ignore"):
        point_rms = np.sqrt(np.bincount(obs.point_index, weights=v2, minlength=len(result)) / n_obs)
    point_rms[~result.solved] = np.nan
    worst = [int(i) for i in np.argsort(np.where(np.isfinite(point_rms), -point_rms, np.inf))[:5]]
    worst = [i for i in worst if np.isfinite(point_rms[i])]
    sxyz = result.sigma_xyz[result.good]
    med_sigma = np.median(sxyz, axis=0) if len(sxyz) else np.full(3, np.nan)
    counts = {k: v for k, v in result.flag_counts().items() if v}
    typer.echo(
        f"triangulated {len(solved)} of {len(result)} points from {len(obs)} observations in "
        f"{obs.n_cameras} cameras (model {model}); {int(result.good.sum())} good"
    )
    typer.echo(
        f"  RMS reprojection error {result.rms:.4g} px, median sigma0 "
        f"{_median(result.sigma0):.4g} {s0_unit}"
    )
    typer.echo(
        "  median precision (a posteriori) "
        + ", ".join(f"s{a} {s:.4g}" for a, s in zip("XYZ", med_sigma, strict=True))
        + (f" {lu}" if lu else "")
    )
    typer.echo(
        "  flagged: " + (", ".join(f"{k} {v}" for k, v in counts.items()) if counts else "none")
    )
    if worst:
        typer.echo(
            "  worst points (RMS px): "
            + ", ".join(
                f"{obs.point_names[i]} {point_rms[i]:.3g} (rays {result.rays[i]}, "
                f"sigma0 {result.sigma0[i]:.3g})"
                for i in worst
            )
        )
    metrics = {
        "triangulate": {
            "unit": unit,
            "model": model,
            "points": len(result),
            "solved": len(solved),
            "good": int(result.good.sum()),
            "observations": len(obs),
            "cameras": obs.n_cameras,
            "rms": quantity(result.rms, "px", note="sqrt(mean(vu² + vv²)) over observations"),
            "sigma0_median": quantity(_median(result.sigma0), s0_unit),
            "sigma_median": {
                a: quantity(float(s), lu) for a, s in zip("xyz", med_sigma, strict=True)
            },
            "min_angle": quantity(min_angle, "deg"),
            "flags": {f.name: result.flag_counts()[str(f.name)] for f in IntersectionFlag},
            "worst_points": [
                {
                    "name": obs.point_names[i],
                    "rms": quantity(float(point_rms[i]), "px"),
                    "rays": int(result.rays[i]),
                    "sigma0": float(result.sigma0[i]),
                }
                for i in worst
            ],
        }
    }
    metrics_path = common.write_output_metrics(out, "triangulate", metrics["triangulate"])
    typer.echo(f"wrote {out} and {metrics_path}")


def register(app: typer.Typer) -> None:
    """Add the ``triangulate`` command to ``app`` (the root meshwright app)."""
    common.command(app, "triangulate")(triangulate_command)
