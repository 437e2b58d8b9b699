"""``meshwright rgbd FRAMES --out DIR``: RGB-D frames to a tracked, fused, coloured model.
Parses options and calls :func:`meshwright.pipelines.rgbd.run_rgbd`; no algorithm of its own.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Annotated, Any

import typer

from meshwright.cli import common
from meshwright.core.errors import ConfigError, MeshwrightError

_HELP = """RGB-D frames to a tracked, fused, coloured model: depth filtering, camera tracking
(frame-to-model ICP against the raycast of the fused volume, with a photometric term),
keyframes and loop closure, TSDF fusion and marching cubes (or the stitched-cloud Delaunay
method); writes trajectory.txt, trajectory.log, mesh.ply, mesh.glb, cloud.ply, tracking.csv,
metrics.json and report.html into OUT.

FRAMES is a folder in the Redwood/Open3D (color/ + depth/), TUM (rgb.txt + depth.txt) or
7-Scenes (frame-NNNNNN.color.jpg + .depth.png) layout, detected automatically. When the folder
holds poses and --poses is not given, the camera is tracked and the folder's poses are the
reference the report measures the trajectory against.
"""


def rgbd_command(
    frames: Annotated[
        Path, typer.Argument(metavar="FRAMES", help="Folder of colour + depth frames.")
    ],
    out: Annotated[Path, typer.Option("--out", help="Run folder (created).")],
    intrinsics: Annotated[
        str | None,
        typer.Option(
            "--intrinsics",
            help="fx,fy,cx,cy in pixels, or a camera file (Open3D JSON, meshwright cameras, "
            "3x3 matrix text); default: the folder's.",
        ),
    ] = None,
    depth_scale: Annotated[
        float | None,
        typer.Option(
            "--depth-scale",
            help="Stored depth units per metre (default: the layout's, 1000 or TUM 5000).",
        ),
    ] = None,
    poses: Annotated[
        str | None,
        typer.Option(
            "--poses",
            help="Fuse at these camera-to-world poses instead of tracking: a trajectory file "
            "(.log, TUM .txt, one 4x4 per line) or 'folder' for the folder's own poses.",
        ),
    ] = None,
    voxel: Annotated[
        float, typer.Option("--voxel", help="Voxel size of the fused volume, m.")
    ] = 0.008,
    trunc: Annotated[
        float | None,
        typer.Option("--trunc", help="Truncation distance, m (default 5 voxels)."),
    ] = None,
    mode: Annotated[
        str,
        typer.Option(
            "--mode",
            help="environment (default) or object (dominant plane removed, then --box or the "
            "largest cluster).",
        ),
    ] = "environment",
    method: Annotated[
        str,
        typer.Option(
            "--method",
            help="tsdf (default: volumetric fusion) or seed (stitched clouds, grid "
            "down-sampling, 2.5D Delaunay, triangles removed by their normal).",
        ),
    ] = "tsdf",
    seed_triangulation: Annotated[
        str,
        typer.Option(
            "--seed-triangulation",
            help="seed method: stitched (default: one 2.5D Delaunay of the merged cloud on its "
            "base plane) or per-view (each frame in its own image, then joined).",
        ),
    ] = "stitched",
    box: Annotated[
        str | None,
        typer.Option("--box", help="Object mode: xmin,ymin,zmin,xmax,ymax,zmax, m."),
    ] = None,
    min_depth: Annotated[float, typer.Option("--min-depth", help="Nearest depth, m.")] = 0.2,
    max_depth: Annotated[float, typer.Option("--max-depth", help="Farthest depth, m.")] = 4.0,
    bilateral: Annotated[
        bool, typer.Option("--bilateral/--no-bilateral", help="Bilateral depth filtering.")
    ] = True,
    loop_closure: Annotated[
        bool, typer.Option("--loop-closure/--no-loop-closure", help="Loop closure.")
    ] = True,
    first: Annotated[int, typer.Option("--first", min=0, help="First frame (0-based).")] = 0,
    count: Annotated[
        int | None, typer.Option("--count", min=1, help="Number of frames (default all).")
    ] = None,
    render: Annotated[
        bool, typer.Option("--render/--no-render", help="Render the model in the report.")
    ] = True,
    config: Annotated[
        Path | None, typer.Option("--config", help="JSON settings (an RGBDConfig).")
    ] = None,
) -> None:
    """RGB-D frames to a model (see the description above)."""
    from meshwright.core.progress import info
    from meshwright.io.rgbd_folder import check_depth_scale, open_rgbd_folder
    from meshwright.pipelines.rgbd import RGBDConfig, run_rgbd

    common.require_choice(mode, "--mode", ("environment", "object"))
    common.require_choice(method, "--method", ("tsdf", "seed"))
    common.require_choice(seed_triangulation, "--seed-triangulation", ("stitched", "per-view"))
    settings: dict[str, Any] = {}
    if config is not None:
        from meshwright.report.metrics import read_json_object

        doc = read_json_object(config, what="rgbd settings")
        settings.update(doc.get("config", doc))
    settings.update(
        method=method,
        mode=mode,
        seed_triangulation=seed_triangulation.replace("-", "_"),
        poses="given" if poses is not None else "track",
        voxel=voxel,
        trunc=trunc,
        min_depth=min_depth,
        max_depth=max_depth,
        bilateral=bilateral,
        loop_closure=loop_closure,
        first=first,
        count=count,
        render=render,
    )
    if box is not None:
        settings["box"] = tuple(common.parse_floats(box, "--box", 6))
    try:
        cfg = RGBDConfig(**settings)
    except Exception as exc:  # pydantic's ValidationError
        raise ConfigError(f"bad rgbd settings: {' '.join(str(exc).split())}") from None
    given = None if poses in (None, "folder") else Path(poses)
    source = open_rgbd_folder(frames, intrinsics=intrinsics, depth_scale=depth_scale, poses=given)
    info(f"{len(source)} frames in the {source.layout} layout")
    median = check_depth_scale(source)
    info(f"median depth {median:.2f} m (depth scale {source.depth_scale:g} per metre)")
    reference = source.poses if poses is None else None
    if poses == "folder" and source.poses is None:
        raise ConfigError("--poses folder: the folder holds no poses")
    existed = out.exists()
    try:
        result = run_rgbd(cfg, source, out, reference=reference)
    except MeshwrightError:
        if not existed:  # nothing usable came of it (no frame placed): leave nothing behind
            shutil.rmtree(out, ignore_errors=True)
        raise
    for reason in result.metrics["checks"]["reasons"]:
        common.check_failed(reason)
    tr = result.metrics["tracking"]
    summary: dict[str, Any] = {
        "frames_placed": tr["frames_placed"],
        "frames_failed": tr["frames_failed"],
        "triangles": result.mesh.n_faces,
        "report": str(result.report),
        "metrics": str(result.metrics_path),
    }
    acc = result.metrics.get("trajectory_accuracy", {})
    if "ate_first_frame_aligned" in acc:
        summary["ate_rmse_m"] = round(acc["ate_first_frame_aligned"]["rmse"]["value"], 4)
    typer.echo(json.dumps(summary, indent=2))


def register(app: typer.Typer) -> None:
    """Add the root command ``rgbd`` to ``app``."""
    common.command(app, "rgbd", out="folder", help=_HELP)(rgbd_command)
