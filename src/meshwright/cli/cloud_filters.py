"""``meshwright cloud crop|downsample|denoise``: selection, decimation and outlier removal.

The commands parse options, call :mod:`meshwright.cloud.selection`,
:mod:`meshwright.cloud.downsample` and :mod:`meshwright.cloud.outliers`, save the result with
:func:`meshwright.io.save`, print a short summary and write ``metrics.json`` beside OUT. They
hold no algorithm of their own.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from meshwright.cli import common
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud


def _floats(text: str, count: int, option: str) -> list[float]:
    return common.parse_floats(text, option, count)


def _finish(cloud: PointCloud, out: Path, section: str, metrics: dict[str, Any]) -> None:
    common.save_output(cloud, out, what=f"{section} result")
    path = common.write_output_metrics(out, section, metrics, command_name=f"cloud {section}")
    typer.echo(f"wrote {out} ({len(cloud)} points) and {path}")


_OUT_HELP = (
    "Output point cloud file (suffix picks the format); OUT-stem.metrics.json is written beside it."
)


def crop_command(
    src: Annotated[Path, typer.Argument(help="Input point cloud file.")],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    box: Annotated[
        str | None,
        typer.Option(
            "--box",
            help="Keep points in the box 'xmin,ymin,zmin,xmax,ymax,zmax' (cloud unit, inclusive).",
        ),
    ] = None,
    sphere: Annotated[
        str | None,
        typer.Option("--sphere", help="Keep points in the ball 'x,y,z,r' (cloud unit)."),
    ] = None,
    invert: Annotated[
        bool, typer.Option("--invert", help="Keep the points outside instead.")
    ] = False,
) -> None:
    """Keep the points inside a box (isolation of an object from its surroundings) or a
    sphere."""
    from meshwright.cloud.selection import crop_box, crop_sphere

    if (box is None) == (sphere is None):
        raise ValidationError("give exactly one of `--box` and `--sphere`")
    b = _floats(box, 6, "--box") if box is not None else None
    sph = _floats(sphere, 4, "--sphere") if sphere is not None else None
    cloud = common.load_cloud(src)
    if b is not None:
        _, mask = crop_box(cloud, b[:3], b[3:])
        region: dict[str, Any] = {"box_min": b[:3], "box_max": b[3:]}
    else:
        assert sph is not None
        _, mask = crop_sphere(cloud, sph[:3], sph[3])
        region = {"sphere_center": sph[:3], "sphere_radius": sph[3]}
    if invert:
        mask = ~mask
    result = cloud.select(mask)
    if len(result) == 0:
        lo, hi = cloud.points.min(axis=0), cloud.points.max(axis=0)
        span = ", ".join(f"{a:.4g}..{c:.4g}" for a, c in zip(lo, hi, strict=True))
        raise ValidationError(
            f"the {'box' if b is not None else 'sphere'}{' (inverted)' if invert else ''} keeps "
            f"none of the {len(cloud):,} points; the cloud spans x, y, z = {span}"
            f"{' ' + common.unit_of(cloud) if common.unit_of(cloud) else ''}; nothing written"
        )
    typer.echo(f"crop: kept {len(result)} of {len(cloud)} points")
    _finish(
        result,
        out,
        "crop",
        {
            "input_points": len(cloud),
            "kept": len(result),
            "invert": invert,
            "unit": cloud.unit,
            **region,
        },
    )


def downsample_command(
    src: Annotated[Path, typer.Argument(help="Input point cloud file.")],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    voxel: Annotated[
        float | None,
        typer.Option(
            "--voxel", help="Voxel centroid down-sampling, voxel edge in the cloud's unit."
        ),
    ] = None,
    grid: Annotated[
        float | None,
        typer.Option(
            "--grid",
            help="Grid mode: XY cell size in the cloud's unit; keeps per cell the point "
            "whose z is nearest the cell's mean z.",
        ),
    ] = None,
    random: Annotated[
        int | None, typer.Option("--random", min=1, help="Keep N random points.")
    ] = None,
    even: Annotated[
        int | None,
        typer.Option("--even", min=1, help="Keep N evenly spread points (farthest point)."),
    ] = None,
    seed: Annotated[int, typer.Option(help="Random seed for --random.")] = 0,
) -> None:
    """Reduce the density: voxel centroids, XY grid, random subset or even spacing."""
    from meshwright.cloud import downsample as ds

    chosen = [
        name
        for name, v in (("voxel", voxel), ("grid", grid), ("random", random), ("even", even))
        if v is not None
    ]
    if len(chosen) != 1:
        raise ValidationError("give exactly one of `--voxel`, `--grid`, `--random`, `--even`")
    for name, size in (("--voxel", voxel), ("--grid", grid)):
        if size is not None and not (size > 0 and size < float("inf")):
            raise ValidationError(f"`{name}` must be a finite length > 0, got {size!r}")
    cloud = common.load_cloud(src)
    unit = common.unit_of(cloud)
    common.check_length(voxel, "--voxel", cloud.points, unit, error_above_extent=True)
    common.check_length(grid, "--grid", cloud.points, unit, error_above_extent=True)
    if voxel is not None:
        result, _ = ds.voxel_downsample(cloud, voxel)
        param: dict[str, Any] = {"voxel": voxel}
    elif grid is not None:
        result, _ = ds.grid_downsample(cloud, grid)
        param = {"grid": grid}
    elif random is not None:
        result, _ = ds.random_downsample(cloud, random, seed=seed)
        param = {"random": random, "seed": seed}
    else:
        result, _ = ds.farthest_point_downsample(cloud, int(even or 1))
        param = {"even": even}
    if random is not None and random > len(cloud):
        common.progress.note(f"--random {random} is more than the {len(cloud):,} points: kept all")
    if (voxel is not None or grid is not None) and len(result) < 3 <= len(cloud):
        common.check_failed(
            f"down-sampling left {len(result)} of {len(cloud):,} points; use a smaller size"
        )
    typer.echo(f"downsample ({chosen[0]}): {len(cloud)} -> {len(result)} points")
    _finish(
        result,
        out,
        "downsample",
        {
            "method": chosen[0],
            "input_points": len(cloud),
            "output_points": len(result),
            "unit": cloud.unit,
            **param,
        },
    )


def denoise_command(
    src: Annotated[Path, typer.Argument(help="Input point cloud file.")],
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
    method: Annotated[
        str,
        typer.Option(
            "--method",
            help="statistical (k-NN mean distance), radius (min neighbours in a ball) or "
            "isolated (k-th neighbour farther than --max-distance).",
        ),
    ] = "statistical",
    k: Annotated[
        int | None,
        typer.Option(
            "--k", min=1, help="statistical: neighbours (default 20); isolated: which one (1)."
        ),
    ] = None,
    std_ratio: Annotated[
        float, typer.Option("--std-ratio", help="statistical: threshold in std deviations.")
    ] = 2.0,
    radius: Annotated[
        float | None, typer.Option("--radius", help="radius: ball radius, the cloud's unit.")
    ] = None,
    min_neighbors: Annotated[
        int, typer.Option("--min-neighbors", min=1, help="radius: others needed in the ball.")
    ] = 4,
    max_distance: Annotated[
        float | None,
        typer.Option(
            "--max-distance", help="isolated: neighbour distance threshold, the cloud's unit."
        ),
    ] = None,
    removed: Annotated[
        Path | None, typer.Option("--removed", help="Also save the removed points here.")
    ] = None,
) -> None:
    """Remove outliers and scattered points; the removed points can be saved too."""
    from meshwright.cloud import outliers

    common.require_choice(method, "--method", ("statistical", "radius", "isolated"))
    if method == "radius" and radius is None:
        raise ValidationError("`--method radius` needs `--radius` (the cloud's unit)")
    if method == "isolated" and max_distance is None:
        raise ValidationError("`--method isolated` needs `--max-distance` (the cloud's unit)")
    cloud = common.load_cloud(src)
    unit = common.unit_of(cloud)
    common.check_length(radius, "--radius", cloud.points, unit)
    common.check_length(max_distance, "--max-distance", cloud.points, unit)
    if method == "statistical":
        k_stat = 20 if k is None else k
        _, mask = outliers.remove_statistical(cloud, k=k_stat, std_ratio=std_ratio)
        param: dict[str, Any] = {"k": k_stat, "std_ratio": std_ratio}
    elif method == "radius":
        if radius is None:
            raise ValidationError("`--method radius` needs `--radius` (cloud unit)")
        _, mask = outliers.remove_radius(cloud, radius, min_neighbors=min_neighbors)
        param = {"radius": radius, "min_neighbors": min_neighbors}
    elif method == "isolated":
        if max_distance is None:
            raise ValidationError("`--method isolated` needs `--max-distance` (cloud unit)")
        k_iso = 1 if k is None else k
        _, mask = outliers.remove_isolated(cloud, max_distance, k=k_iso)
        param = {"max_distance": max_distance, "k": k_iso}
    else:
        raise ValidationError(f"`--method` must be statistical, radius or isolated, got {method!r}")
    result = cloud.select(mask)
    if removed is not None and len(result) < len(cloud):
        common.save_output(cloud.select(~mask), removed, what="set of removed points")
    typer.echo(f"denoise ({method}): removed {len(cloud) - len(result)} of {len(cloud)} points")
    if len(result) == 0:
        raise ValidationError(
            f"denoise ({method}) removed all {len(cloud):,} points; nothing written: check its "
            "parameters"
        )
    common.check_removed_share(len(cloud) - len(result), len(cloud), f"denoise ({method})")
    _finish(
        result,
        out,
        "denoise",
        {
            "method": method,
            "input_points": len(cloud),
            "kept": len(result),
            "removed": len(cloud) - len(result),
            "unit": cloud.unit,
            **param,
        },
    )


def register(app: typer.Typer) -> None:
    """Add ``crop``, ``downsample`` and ``denoise`` to ``app`` (the ``cloud`` sub-app)."""
    common.command(app, "crop")(crop_command)
    common.command(app, "downsample")(downsample_command)
    common.command(app, "denoise", outputs=("removed",))(denoise_command)
