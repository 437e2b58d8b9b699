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

from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.pointcloud import PointCloud


def _floats(text: str, count: int, option: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValidationError(
            f"`{option}` must be {count} comma-separated numbers, got {text!r}"
        ) from None
    if len(values) != count:
        raise ValidationError(
            f"`{option}` needs {count} comma-separated numbers, got {len(values)}"
        )
    return values


def _load_cloud(path: Path) -> PointCloud:
    from meshwright.io import load

    obj = load(path)
    if not isinstance(obj, PointCloud):
        raise FormatError(f"holds a {type(obj).__name__}, not a point cloud", path=path)
    return obj


def _finish(cloud: PointCloud, out: Path, section: str, metrics: dict[str, Any]) -> None:
    from meshwright.io import save
    from meshwright.report.metrics import write_metrics

    out.parent.mkdir(parents=True, exist_ok=True)
    save(cloud, out)
    path = write_metrics({section: metrics}, out.parent / "metrics.json")
    typer.echo(f"wrote {out} ({len(cloud)} points) and {path}")


_OUT_HELP = "Output point cloud file (suffix picks the format); metrics.json is written beside it."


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
    """Keep the points inside a box (seed 001 isolation) or a sphere."""
    from meshwright.cloud.selection import crop_box, crop_sphere

    if (box is None) == (sphere is None):
        raise ValidationError("give exactly one of `--box` and `--sphere`")
    cloud = _load_cloud(src)
    if box is not None:
        b = _floats(box, 6, "--box")
        _, mask = crop_box(cloud, b[:3], b[3:])
        region: dict[str, Any] = {"box_min": b[:3], "box_max": b[3:]}
    else:
        s = _floats(sphere or "", 4, "--sphere")
        _, mask = crop_sphere(cloud, s[:3], s[3])
        region = {"sphere_center": s[:3], "sphere_radius": s[3]}
    if invert:
        mask = ~mask
    result = cloud.select(mask)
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
        typer.Option("--voxel", help="Voxel centroid down-sampling, voxel edge in cloud unit."),
    ] = None,
    grid: Annotated[
        float | None,
        typer.Option(
            "--grid",
            help="Seed 001 grid mode: XY cell size in cloud unit; keeps per cell the point "
            "whose z is nearest the cell's mean z.",
        ),
    ] = None,
    random: Annotated[
        int | None, typer.Option("--random", min=0, help="Keep N random points.")
    ] = None,
    even: Annotated[
        int | None,
        typer.Option("--even", min=1, help="Keep N evenly spread points (farthest point)."),
    ] = None,
    seed: Annotated[int, typer.Option(help="Random seed for --random.")] = 0,
) -> None:
    """Reduce the density: voxel centroids, seed 001 grid, random subset or even spacing."""
    from meshwright.cloud import downsample as ds

    chosen = [
        name
        for name, v in (("voxel", voxel), ("grid", grid), ("random", random), ("even", even))
        if v is not None
    ]
    if len(chosen) != 1:
        raise ValidationError("give exactly one of `--voxel`, `--grid`, `--random`, `--even`")
    cloud = _load_cloud(src)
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
            "isolated (seed 000: k-th neighbour farther than --max-distance).",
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
        float | None, typer.Option("--radius", help="radius: ball radius, cloud unit.")
    ] = None,
    min_neighbors: Annotated[
        int, typer.Option("--min-neighbors", min=1, help="radius: others needed in the ball.")
    ] = 4,
    max_distance: Annotated[
        float | None,
        typer.Option("--max-distance", help="isolated: neighbour distance threshold, cloud unit."),
    ] = None,
    removed: Annotated[
        Path | None, typer.Option("--removed", help="Also save the removed points here.")
    ] = None,
) -> None:
    """Remove outliers and scattered points; the removed points can be saved too."""
    from meshwright.cloud import outliers

    cloud = _load_cloud(src)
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
    if removed is not None:
        from meshwright.io import save

        removed.parent.mkdir(parents=True, exist_ok=True)
        save(cloud.select(~mask), removed)
    typer.echo(f"denoise ({method}): removed {len(cloud) - len(result)} of {len(cloud)} points")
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
    app.command("crop")(crop_command)
    app.command("downsample")(downsample_command)
    app.command("denoise")(denoise_command)
