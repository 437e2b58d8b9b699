"""``meshwright cloud normals|segment|merge``: structure of point clouds.

Commands parse options, call :mod:`meshwright.cloud.normals`, :mod:`meshwright.cloud.segmentation`
and :mod:`meshwright.cloud.merge`, save the result with :func:`meshwright.io.save`, print a short
summary and write ``metrics.json`` beside OUT. They hold no algorithm of their own.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from meshwright.cli import common
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud

_OUT_HELP = "Output point cloud (PLY, PCD, XYZ, ...); OUT-stem.metrics.json is written beside it."


def _parse_xyz(text: str, name: str) -> np.ndarray:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not np.all(np.isfinite(values)):
        raise ValidationError(f"`{name}` must be three numbers 'x,y,z', got {text!r}")
    return np.array(values)


def _finish(
    cloud: PointCloud, out: Path, section: str, metrics: dict[str, Any], summary: str
) -> None:
    common.save_output(cloud, out, what=f"{section} result")
    common.write_output_metrics(out, section, metrics, command_name=f"cloud {section}")
    typer.echo(summary)


def register(app: typer.Typer) -> None:
    """Add the ``normals``, ``segment`` and ``merge`` commands to ``app`` (``cloud`` sub-app)."""

    @common.command(app, "normals")
    def normals_command(
        cloud_in: Annotated[Path, typer.Argument(metavar="IN", help="Input point cloud.")],
        out: Annotated[Path, typer.Option(help=_OUT_HELP)],
        k: Annotated[
            int, typer.Option(min=3, help="Neighbours per point for the PCA (count).")
        ] = 20,
        radius: Annotated[
            float | None,
            typer.Option(help="Only neighbours within this radius, in the cloud's unit."),
        ] = None,
        towards: Annotated[
            str | None,
            typer.Option(
                help="Orient normals towards this viewpoint 'x,y,z' (cloud's unit); without "
                "it they are oriented consistently by propagation (outwards on closed shapes)."
            ),
        ] = None,
    ) -> None:
        """PCA normals and curvature (attribute `curvature`, surface variation, unitless)."""
        from meshwright.cloud.normals import (
            estimate_normals,
            orient_normals_consistent,
            orient_normals_towards,
        )
        from meshwright.report.metrics import quantity

        view = _parse_xyz(towards, "--towards") if towards is not None else None
        cloud = common.load_cloud(cloud_in, min_points=3)
        common.check_length(radius, "--radius", cloud.points, common.unit_of(cloud))
        result = estimate_normals(cloud, k=k, radius=radius)
        if view is not None:
            result = orient_normals_towards(result, view)
        else:
            result = orient_normals_consistent(result, k=min(k, 10))
            attrs = {n: v for n, v in result.attributes.items() if n != "orientation_component"}
            result = result.replace(attributes=attrs)
        curv = result.attributes["curvature"]
        degenerate = int(np.count_nonzero(np.isnan(curv)))
        median = float(np.nanmedian(curv)) if degenerate < len(curv) else float("nan")
        metrics = {
            "points": len(result),
            "k": k,
            "radius": None if radius is None else quantity(radius, common.unit_of(cloud)),
            "orientation": "towards" if towards is not None else "consistent",
            "degenerate_neighbourhoods": degenerate,
            "curvature_median": median,
        }
        _finish(
            result,
            out,
            "normals",
            metrics,
            f"{len(result)} normals, median curvature {median:.4g}, "
            f"{degenerate} degenerate neighbourhoods -> {out}",
        )

    @common.command(app, "segment")
    def segment_command(
        cloud_in: Annotated[Path, typer.Argument(metavar="IN", help="Input point cloud.")],
        out: Annotated[Path, typer.Option(help=_OUT_HELP + " Labels: point attribute `segment`.")],
        distance: Annotated[
            float,
            typer.Option(
                help="explode: largest gap inside one cluster; plane: inlier distance; "
                "in the cloud's unit."
            ),
        ],
        method: Annotated[
            str, typer.Option(help="'explode' (distance clusters) or 'plane' (RANSAC planes).")
        ] = "explode",
        min_size: Annotated[
            int,
            typer.Option(
                "--min-size", min=1, help="Smallest cluster / plane kept (count); others get -1."
            ),
        ] = 1,
        max_planes: Annotated[
            int, typer.Option("--max-planes", min=1, help="plane: most planes (count).")
        ] = 3,
        seed: Annotated[int, typer.Option(help="plane: random seed.")] = 0,
    ) -> None:
        """Label points by segment (attribute `segment`, int64, -1 for unassigned points)."""
        from meshwright.cloud.segmentation import explode, segment_planes
        from meshwright.report.metrics import quantity

        common.require_choice(method, "--method", ("explode", "plane"))
        if not (distance > 0 and np.isfinite(distance)):
            raise ValidationError(f"`--distance` must be a finite length > 0, got {distance!r}")
        cloud = common.load_cloud(cloud_in)
        unit = common.unit_of(cloud)
        common.check_length(distance, "--distance", cloud.points, unit)
        metrics: dict[str, Any] = {
            "method": method,
            "distance": quantity(distance, unit),
        }
        if method == "explode":
            labels = explode(cloud, distance, min_size=min_size)
        elif method == "plane":
            found = segment_planes(
                cloud, distance, max_planes=max_planes, min_inliers=max(3, min_size), seed=seed
            )
            labels = found.labels
            metrics["planes"] = [
                {"plane": p.tolist(), "rms": quantity(r, unit)}
                for p, r in zip(found.planes, found.rms, strict=True)
            ]
        else:
            raise ValidationError(f"`--method` must be 'explode' or 'plane', got {method!r}")
        n_seg = int(labels.max()) + 1 if len(labels) else 0
        sizes = np.bincount(labels[labels >= 0], minlength=n_seg).tolist()
        unassigned = int(np.count_nonzero(labels < 0))
        metrics.update(
            {"points": len(cloud), "segments": n_seg, "sizes": sizes, "unassigned": unassigned}
        )
        _finish(
            cloud.with_attribute("segment", labels),
            out,
            "segment",
            metrics,
            f"{n_seg} segments (sizes {sizes[:10]}), {unassigned} points unassigned -> {out}",
        )

    @common.command(app, "merge")
    def merge_command(
        clouds_in: Annotated[
            list[Path], typer.Argument(metavar="IN...", help="Point clouds, same unit.")
        ],
        out: Annotated[Path, typer.Option(help=_OUT_HELP)],
        distance: Annotated[
            float | None,
            typer.Option(
                help="Fuse points closer than this (cloud's unit) into their mean (seed 003)."
            ),
        ] = None,
    ) -> None:
        """Concatenate clouds (attribute `source`: input index) and optionally fuse close points."""
        from meshwright.cloud.merge import merge, merge_close_points
        from meshwright.report.metrics import quantity

        if distance is not None and not (distance > 0 and np.isfinite(distance)):
            raise ValidationError(f"`--distance` must be a finite length > 0, got {distance!r}")
        clouds = [common.load_cloud(p) for p in clouds_in]
        merged = merge(clouds, source_attribute="source")
        n_in = len(merged)
        if distance is not None:
            merged = merge_close_points(merged, distance).cloud
        metrics = {
            "inputs": [str(p) for p in clouds_in],
            "points_in": n_in,
            "points_out": len(merged),
            "distance": None if distance is None else quantity(distance, common.unit_of(merged)),
        }
        _finish(merged, out, "merge", metrics, f"{n_in} points in, {len(merged)} out -> {out}")
