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
from meshwright.core import progress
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
                "it they are oriented consistently by propagation (outwards on closed shapes; "
                "clouds over 2,000,000 points are propagated on a random subset of that size "
                "and the rest follow their nearest subset points)."
            ),
        ] = None,
    ) -> None:
        """PCA normals and curvature (attribute `curvature`, surface variation, unitless) and
        `normal_valid` (0 where fewer than 3 neighbours, or collinear ones, gave no normal:
        those take the nearest valid point's normal). Exit 3 when over 90 % are invalid."""
        from meshwright.cloud.normals import (
            PROPAGATION_POINTS,
            estimate_normals,
            normals_memory,
            orient_normals_consistent,
            orient_normals_towards,
        )
        from meshwright.core.errors import DegenerateGeometryError
        from meshwright.core.progress import status, warn
        from meshwright.core.resources import check_memory
        from meshwright.report.metrics import quantity

        if radius is not None and not (radius > 0 and np.isfinite(radius)):
            raise ValidationError(f"`--radius` must be a finite length > 0, got {radius!r}")
        view = _parse_xyz(towards, "--towards") if towards is not None else None
        cloud = common.load_cloud(cloud_in, min_points=3)
        unit = common.unit_of(cloud)
        common.check_length(radius, "--radius", cloud.points, unit)
        check_memory(
            normals_memory(len(cloud), k),
            option=f"--k {k}",
            what=f"normals of {len(cloud):,} points",
            advice="use a smaller --k (20-50 suits most scans) or downsample the cloud first",
        )
        with status("estimating normals"):
            result = estimate_normals(cloud, k=k, radius=radius)
        n = len(result)
        valid = np.asarray(result.attributes["normal_valid"], dtype=bool)
        n_invalid = int(n - np.count_nonzero(valid))
        spacing = common.data_scale(cloud.points)[1]
        hint = (
            f"--radius {common.length_text(radius, unit)} holds fewer than 3 neighbours "
            f"(the point spacing is {common.length_text(spacing, unit)}; use a radius of a "
            "few spacings)"
            if radius is not None
            else "the neighbourhoods are collinear or duplicate points (raise --k)"
        )
        if n_invalid == n:
            raise DegenerateGeometryError(
                f"no point got a normal: every neighbourhood is degenerate; {hint}"
            )
        if view is not None:
            result = orient_normals_towards(result, view)
        else:
            with status("orienting normals"):
                result = orient_normals_consistent(result, k=min(k, 10))
            attrs = {
                name: v for name, v in result.attributes.items() if name != "orientation_component"
            }
            result = result.replace(attributes=attrs)
        curv = result.attributes["curvature"]
        median = float(np.nanmedian(curv))
        share = n_invalid / n
        metrics = {
            "points": n,
            "k": k,
            "radius": None if radius is None else quantity(radius, unit),
            "orientation": "towards" if towards is not None else "consistent",
            "orientation_subset": (
                PROPAGATION_POINTS if view is None and n > PROPAGATION_POINTS else None
            ),
            "valid_normals": n - n_invalid,
            "degenerate_neighbourhoods": n_invalid,
            "degenerate_share": share,
            "curvature_median": median,
        }
        if share > common.FILTER_REMOVAL_LIMIT:
            common.check_failed(
                f"{n_invalid:,} of {n:,} points ({100 * share:.1f} %) got no normal of their "
                f"own; {hint}"
            )
        elif n_invalid:
            warn(
                f"{n_invalid:,} of {n:,} points ({100 * share:.1f} %) have degenerate "
                "neighbourhoods: they took the nearest valid normal (normal_valid = 0)"
            )
        _finish(
            result,
            out,
            "normals",
            metrics,
            f"{n} normals ({n - n_invalid} valid), median curvature {median:.4g}, "
            f"{n_invalid} degenerate neighbourhoods -> {out}",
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
            with progress.status("clustering by distance"):
                labels = explode(cloud, distance, min_size=min_size)
        elif method == "plane":
            with progress.status("RANSAC plane segmentation"):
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
                help="Fuse close points into their mean, in groups less than this wide "
                "(cloud's unit): each point within half of it of the group's first point. "
                "Pick it below a scan's own point spacing to fuse only the duplicates of "
                "overlapping scans."
            ),
        ] = None,
    ) -> None:
        """Concatenate clouds (attribute `source`: input index) and optionally fuse close points."""
        from meshwright.cloud.merge import merge, merge_close_points
        from meshwright.cloud.spacing import point_spacing
        from meshwright.core import progress as status_output
        from meshwright.report.metrics import quantity

        if distance is not None and not (distance > 0 and np.isfinite(distance)):
            raise ValidationError(f"`--distance` must be a finite length > 0, got {distance!r}")
        clouds = [common.load_cloud(p) for p in clouds_in]
        merged = merge(clouds, source_attribute="source")
        unit = common.unit_of(merged)
        n_in = len(merged)
        metrics: dict[str, Any] = {
            "inputs": [str(p) for p in clouds_in],
            "points_in": n_in,
            "distance": None if distance is None else quantity(distance, unit),
        }
        summary = f"{n_in:,} points in, {n_in:,} out -> {out}"
        if distance is not None:
            common.check_length(distance, "--distance", merged.points, unit)
            spacings = {
                p.name: point_spacing(c.points) for p, c in zip(clouds_in, clouds, strict=True)
            }
            denser = {k: v for k, v in spacings.items() if 0 < v < distance}
            if denser:
                name, sp = min(denser.items(), key=lambda kv: kv[1])
                status_output.note(
                    f"--distance {common.length_text(distance, unit)} is above the point spacing "
                    f"of {name} ({common.length_text(sp, unit)}): neighbouring points of one "
                    "scan fuse too, thinning it, not only duplicates of overlapping scans"
                )
            with status_output.status(
                f"fusing points closer than {common.length_text(distance, unit)}"
            ):
                result = merge_close_points(merged, distance)
            group, fused_cloud = result.group, result.cloud
            m = len(fused_cloud)
            source = merged.attributes["source"]
            lo = np.full(m, np.iinfo(np.int64).max, np.int64)
            hi = np.full(m, -1, np.int64)
            np.minimum.at(lo, group, source)
            np.maximum.at(hi, group, source)
            sizes = np.bincount(group, minlength=m)
            reach = np.linalg.norm(merged.points - fused_cloud.points[group], axis=1)
            metrics.update(
                {
                    "fused": result.fused,
                    "fused_share": result.fused / n_in if n_in else 0.0,
                    "groups_of_several": int(np.count_nonzero(sizes > 1)),
                    "groups_across_inputs": int(np.count_nonzero(lo != hi)),
                    "largest_group": int(sizes.max()) if m else 0,
                    "largest_reach": quantity(float(reach.max()) if n_in else 0.0, unit),
                    "point_spacing": {k: quantity(v, unit) for k, v in spacings.items()},
                }
            )
            common.check_removed_share(result.fused, n_in, "merging close points")
            merged = fused_cloud
            summary = (
                f"{n_in:,} points in, {m:,} out: fused {result.fused:,} points "
                f"({result.fused / n_in:.1%}) into {metrics['groups_of_several']:,} groups "
                f"({metrics['groups_across_inputs']:,} joining several inputs), each output "
                f"point within {common.length_text(float(reach.max()), unit)} of the points it "
                f"absorbed -> {out}"
            )
        metrics["points_out"] = len(merged)
        _finish(merged, out, "merge", metrics, summary)
