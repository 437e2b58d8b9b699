"""``meshwright register SCAN... --out DIR``: automatic multi-scan registration.

Writes ``DIR/poses.json`` (``{file name: 4x4 matrix taking that scan into the first scan's
frame}``), ``DIR/merged.ply`` (all placed scans in that frame, optionally voxel down-sampled),
``DIR/report.html`` and ``DIR/metrics.json`` with per-pair overlap and failure checks. The
algorithm is :func:`meshwright.cloud.multiscan.register_scans`; this module only parses options.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from meshwright.cli import common
from meshwright.core.errors import MeshwrightError, ValidationError


def register_command(
    scans: Annotated[list[Path], typer.Argument(help="Two or more scans (PLY, PCD, XYZ, ...).")],
    out: Annotated[Path, typer.Option("--out", help="Output folder.")],
    voxel: Annotated[
        float | None,
        typer.Option(
            "--voxel",
            min=0.0,
            help="Coarse voxel for features, in the scans' unit (default: RMS radius / 15).",
        ),
    ] = None,
    merged_voxel: Annotated[
        float | None,
        typer.Option(
            "--merged-voxel",
            min=0.0,
            help="Voxel down-sample merged.ply to this size, scans' unit (default: keep all).",
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="RANSAC seed.")] = 0,
    method: Annotated[
        str,
        typer.Option(
            "--method",
            help="Pairwise coarse step: 'auto' (FGR on every pair, then FPFH + RANSAC on "
            "failed pairs of poorly connected scans), 'ransac' (RANSAC on every pair) or "
            "'fgr' (fast global registration only: fastest, least robust).",
        ),
    ] = "auto",
    render: Annotated[
        bool, typer.Option("--render/--no-render", help="Add a picture of the merged cloud.")
    ] = True,
    up: Annotated[
        str,
        typer.Option(
            "--up",
            help="World axis shown upwards in the picture: auto (from the data), +z, +y "
            "(the bunny), -y, ...",
        ),
    ] = "auto",
) -> None:
    """Register scans with no initial guess; poses into the first scan's frame."""
    from meshwright.cloud.multiscan import register_scans
    from meshwright.cloud.spacing import extent
    from meshwright.core.atomic import write_text_atomic
    from meshwright.core.pointcloud import PointCloud
    from meshwright.io import save
    from meshwright.report.metrics import quantity
    from meshwright.report.run import open_run
    from meshwright.report.views import resolve_up

    # everything is checked before the run folder is created
    if len(scans) < 2:
        raise ValidationError("`register` needs at least two scans")
    common.require_choice(method, "--method", ("auto", "ransac", "fgr"))
    for name, size in (("--voxel", voxel), ("--merged-voxel", merged_voxel)):
        if size is not None and not (0 < size < float("inf")):
            raise ValidationError(f"`{name}` must be a finite length > 0, got {size!r}")
    if up != "auto":
        resolve_up(up)  # a bad axis name fails here, before any work
    clouds = []
    for path in scans:
        cloud = common.load_points(path, min_points=3)
        if extent(cloud.points) == 0:
            raise ValidationError(
                f"{path}: all {len(cloud)} points are identical: nothing to register"
            )
        clouds.append(cloud.replace(attributes={}, normals=None))
    names = [p.name for p in scans]
    unit = common.unit_of(clouds[0])
    if voxel is not None:
        largest = max(extent(c.points) for c in clouds)
        if voxel >= largest / 4:
            raise ValidationError(
                f"`--voxel` {common.length_text(voxel, unit)} is too coarse for scans spanning "
                f"at most {common.length_text(largest, unit)}: use at most a quarter of that "
                f"(default: chosen from the scans, about a fifteenth of their RMS radius)"
            )
    config = {
        "scans": [str(p) for p in scans],
        "voxel": voxel,
        "seed": seed,
        "method": method,
        "merged_voxel": merged_voxel,
    }
    with open_run(out, pipeline="register", config=config, command=sys.argv) as run:
        for p, c in zip(scans, clouds, strict=True):
            run.add_input(p.name, f"{len(c)} points")
        result = register_scans(
            clouds,
            voxel=voxel,
            seed=seed,
            method=method,  # type: ignore[arg-type]
        )
        poses = {
            name: result.poses[k].as_matrix().tolist()
            for k, name in enumerate(names)
            if result.placed[k]
        }
        write_text_atomic(run.path("poses.json"), json.dumps(poses, indent=2) + "\n")
        placed = [c.transformed(result.poses[k]) for k, c in enumerate(clouds) if result.placed[k]]
        merged = PointCloud.concatenate([c.replace(unit=clouds[0].unit) for c in placed])
        if merged_voxel:
            merged = PointCloud.from_open3d(
                merged.to_open3d().voxel_down_sample(merged_voxel), unit=merged.unit
            )
        save(merged, run.path("merged.ply"))
        pairs = {}
        for pr in result.pairs:
            chk = pr.result.check
            pairs[f"{names[pr.source]}->{names[pr.target]}"] = {
                "ok": pr.result.ok,
                "used": pr.used,
                "overlap_source": None if chk is None else chk.overlap_source,
                "overlap_target": None if chk is None else chk.overlap_target,
                "residual_ratio": None if chk is None else chk.residual_ratio,
                "normal_agreement": None if chk is None else chk.normal_agreement,
                "fitness": pr.result.fitness,
                "inlier_rmse": quantity(pr.result.inlier_rmse, unit),
                "cycle_gap": quantity(pr.gap_deg, "deg"),
                "reasons": list(pr.result.reasons),
            }
        n_placed = int(result.placed.sum())
        if n_placed < len(clouds):
            common.check_failed(
                f"registration placed {n_placed} of {len(clouds)} scans: "
                + "; ".join(result.reasons)
            )
        elif not result.ok:
            common.check_failed("registration checks failed: " + "; ".join(result.reasons))
        run.add_metrics(common.command_record("register"))
        run.add_metrics(
            {
                "register": {
                    "ok": result.ok,
                    "reference": names[result.reference],
                    "voxel": quantity(result.voxel, unit),
                    "placed": {n: bool(result.placed[k]) for k, n in enumerate(names)},
                    "pairs": pairs,
                    "reasons": list(result.reasons),
                }
            }
        )
        run.add_summary("all scans placed and consistent", result.ok)
        run.add_summary("reference scan (most connected)", names[result.reference])
        run.add_summary(
            "pairs used / registered", f"{sum(p.used for p in result.pairs)} / {len(result.pairs)}"
        )
        for reason in result.reasons:
            run.add_warning(reason)
        if render:
            try:
                up_axis = resolve_up(up, merged.points, scans[0])
                run.render("merged scans", merged, "merged.png", up=up_axis)
            except MeshwrightError as exc:  # a missing GL backend must not fail the run
                run.add_warning(f"no render: {exc}")
    n_ok = sum(pr.used for pr in result.pairs)
    typer.echo(
        f"registered {int(result.placed.sum())} of {len(clouds)} scans "
        f"(reference {names[result.reference]}, {n_ok} of {len(result.pairs)} pairs used); "
        f"{'ok' if result.ok else 'CHECK FAILED: ' + '; '.join(result.reasons)}"
    )
    typer.echo(f"  wrote {out / 'poses.json'}, {out / 'merged.ply'}, {out / 'report.html'}")


def register(app: typer.Typer) -> None:
    """Add the root command ``register`` to ``app``."""
    common.command(app, "register", out="folder")(register_command)
