"""``meshwright register SCAN... --out DIR``: automatic multi-scan registration.

Writes ``DIR/poses.json`` (``{"direction": "scan -> reference (p_ref = T @ p_scan)",
"reference": first scan, "unit": ..., "poses": {file name: 4x4}}``, see
:mod:`meshwright.io.poses`), ``DIR/merged.ply`` (all placed scans in the reference frame,
attribute ``scan`` = the scan's position on the command line, optionally voxel
down-sampled), ``DIR/report.html`` with a picture coloured by scan, and ``DIR/metrics.json``
with per-pair overlap and failure checks. The algorithm is
:func:`meshwright.cloud.multiscan.register_scans`; this module only parses options.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from meshwright.cli import common
from meshwright.core import progress
from meshwright.core.errors import MeshwrightError, ValidationError

# matplotlib's tab10: a categorical palette of ten distinct colours, one per scan
SCAN_PALETTE = np.array(
    [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ],
    dtype=np.uint8,
)
PALETTE_NAMES = (
    "blue",
    "orange",
    "green",
    "red",
    "purple",
    "brown",
    "pink",
    "grey",
    "olive",
    "cyan",
)
POSES_HELP = (
    "poses.json holds, per placed scan, the 4x4 matrix T taking that scan's points into the "
    "reference frame (the first scan's, unless it could not be placed): p_ref = T @ p_scan. "
    'Layout: {"direction": ..., "reference": NAME, "unit": ..., "poses": {NAME: 4x4}}.'
)


def scan_colors(scan: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 colours from the scan index of each point (tab10, cycling after ten)."""
    return SCAN_PALETTE[np.asarray(scan, dtype=np.int64) % len(SCAN_PALETTE)]


def register_command(
    scans: Annotated[list[Path], typer.Argument(help="Two or more scans (PLY, PCD, XYZ, ...).")],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help="Output folder: poses.json (per scan the 4x4 T taking it into the reference "
            "frame, p_ref = T @ p_scan), merged.ply, report.html, metrics.json.",
        ),
    ],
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
    """Register scans with no initial guess; poses into the first scan's frame.

    poses.json holds, per placed scan, the 4x4 matrix T taking that scan's points into the
    reference frame (the first scan's, unless it could not be placed): p_ref = T @ p_scan.
    merged.ply holds the placed scans in that frame (attribute `scan`: position on the
    command line); the report's picture colours each scan differently.
    """
    from meshwright.cloud.downsample import voxel_downsample
    from meshwright.cloud.global_registration import (
        MIN_COARSE_POINTS,
        auto_voxel,
        check_voxel,
    )
    from meshwright.cloud.multiscan import register_scans
    from meshwright.cloud.spacing import extent
    from meshwright.core.pointcloud import PointCloud
    from meshwright.io import save
    from meshwright.io.poses import write_poses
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
        cloud = common.load_points(path, min_points=MIN_COARSE_POINTS)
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
    coarse_voxel = auto_voxel(clouds) if voxel is None else voxel
    for path, cloud in zip(scans, clouds, strict=True):
        check_voxel(cloud, coarse_voxel, name=path.name)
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
        frame = names[result.frame]
        poses = {
            name: result.poses[k].as_matrix() for k, name in enumerate(names) if result.placed[k]
        }
        write_poses(run.path("poses.json"), poses, reference=frame, unit=unit or None)
        with progress.status("merging the placed scans"):
            placed = [
                c.transformed(result.poses[k])
                .replace(unit=clouds[0].unit)
                .with_attribute("scan", np.full(len(c), k, np.int64))
                for k, c in enumerate(clouds)
                if result.placed[k]
            ]
            merged = PointCloud.concatenate(placed)
            if merged_voxel:
                merged = voxel_downsample(merged, merged_voxel)[0]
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
                "normal_required": None if chk is None else chk.normal_required,
                "normal_consistency": None if chk is None else chk.normal_consistency,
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
                    "reference": frame,
                    "graph_reference": names[result.reference],
                    "poses_direction": "scan -> reference (p_ref = T @ p_scan)",
                    "voxel": quantity(result.voxel, unit),
                    "placed": {n: bool(result.placed[k]) for k, n in enumerate(names)},
                    "pairs": pairs,
                    "reasons": list(result.reasons),
                }
            }
        )
        run.add_summary("all scans placed and consistent", result.ok)
        run.add_summary("reference frame (poses map each scan into it)", frame)
        run.add_summary("pose graph reference (most connected)", names[result.reference])
        run.add_summary(
            "pairs used / registered", f"{sum(p.used for p in result.pairs)} / {len(result.pairs)}"
        )
        for reason in result.reasons:
            run.add_warning(reason)
        colours = {
            names[k]: f"{PALETTE_NAMES[k % len(SCAN_PALETTE)]} "
            f"#{''.join(f'{v:02x}' for v in SCAN_PALETTE[k % len(SCAN_PALETTE)])}"
            for k in range(len(names))
            if result.placed[k]
        }
        run.add_section("scan colours in the picture", colours)
        if render:
            try:
                with progress.status("rendering the merged scans"):
                    shown = merged.replace(colors=scan_colors(merged.attributes["scan"]))
                    up_axis = resolve_up(up, shown.points, scans[0])
                    run.render("merged scans, one colour per scan", shown, "merged.png", up=up_axis)
            except MeshwrightError as exc:  # a missing GL backend must not fail the run
                run.add_warning(f"no render: {exc}")
    n_ok = sum(pr.used for pr in result.pairs)
    typer.echo(
        f"registered {int(result.placed.sum())} of {len(clouds)} scans into the frame of "
        f"{names[result.frame]} ({n_ok} of {len(result.pairs)} pairs used); "
        f"{'ok' if result.ok else 'CHECK FAILED: ' + '; '.join(result.reasons)}"
    )
    typer.echo(f"  wrote {out / 'poses.json'}, {out / 'merged.ply'}, {out / 'report.html'}")


def register(app: typer.Typer) -> None:
    """Add the root command ``register`` to ``app``."""
    common.command(
        app, "register", out="folder", epilog=POSES_HELP + "\n\n" + common.EXIT_CODES_HELP
    )(register_command)
