"""``meshwright rgbd``: RGB-D frames to a tracked, fused, coloured model (seed 001 + KinectFusion).

Steps (each a function of the layers below; the loop is :mod:`.rgbd_fusion`):

1. frames from a folder (Redwood, TUM or 7-Scenes layout, :mod:`meshwright.io.rgbd_folder`) or
   memory (the demo), depth range and bilateral filtering (:mod:`meshwright.rgbd.preprocess`);
2. poses: given (a trajectory file, the folder's poses) or tracked frame to model against the
   raycast of the TSDF volume (KinectFusion: projective ICP, point to plane, coarse to fine,
   with a photometric term, :mod:`meshwright.rgbd.odometry`), keyframes, tracking failures
   detected (the frame is not fused);
3. loop closure on the keyframes and pose-graph optimisation (:mod:`meshwright.rgbd.pose_graph`);
   when it moves the poses, the frames are fused again at the corrected poses;
4. the model: ``--method tsdf`` marching cubes of the TSDF with colours; ``--method seed`` the
   thesis' way (stitched clouds -> grid down-sampling -> noise threshold -> 2.5D Delaunay ->
   triangles removed by their normal, :mod:`meshwright.rgbd.seed_model`); ``--mode object``
   isolates the object (dominant plane removed, then a box or the largest cluster,
   :mod:`meshwright.rgbd.isolate`);
5. outputs: ``trajectory.txt`` (frame index + camera-to-world 4x4 row-major), ``trajectory.log``
   (Redwood), ``mesh.ply``, ``mesh.glb``, ``cloud.ply``, ``tracking.csv``, metrics and report.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from meshwright.core.atomic import write_text_atomic
from meshwright.core.errors import ConfigError, TooFewPointsError
from meshwright.core.frames import Trajectory
from meshwright.core.mesh import Mesh
from meshwright.core.progress import info, note, status, warn
from meshwright.core.transform import RigidTransform
from meshwright.pipelines.rgbd_fusion import FrameSource, FusionRun, track_and_fuse
from meshwright.report.metrics import quantity


class RGBDConfig(BaseModel):
    """Settings of the RGB-D pipeline (lengths in metres)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: Literal["tsdf", "seed"] = Field(
        "tsdf",
        description="Model: 'tsdf' (volumetric fusion, marching cubes) or 'seed' (stitched "
        "clouds, grid down-sampling, 2.5D Delaunay, triangles removed by their normal).",
    )
    mode: Literal["environment", "object"] = Field(
        "environment",
        description="'object' isolates the object: dominant plane removed, then the box or "
        "the largest cluster.",
    )
    poses: Literal["track", "given"] = Field(
        "track", description="Track the camera, or fuse at the given poses."
    )
    voxel: float = Field(0.008, gt=0, description="TSDF voxel (and seed grid) size, m.")
    trunc: float | None = Field(
        None, gt=0, description="TSDF truncation distance, m (default 5 voxels)."
    )
    min_depth: float = Field(0.2, ge=0, description="Nearest depth used, m.")
    max_depth: float = Field(4.0, gt=0, description="Farthest depth used, m.")
    bilateral: bool = Field(True, description="Bilateral filtering of the depth images.")
    bilateral_sigma_depth: float = Field(
        0.03, gt=0, description="Bilateral filter: depth difference scale, m."
    )
    bilateral_sigma_px: float = Field(
        1.5, gt=0, description="Bilateral filter: spatial scale, pixels."
    )
    min_valid_share: float = Field(
        0.02, ge=0, le=1, description="Frames with a smaller share of valid depth are skipped."
    )
    levels: int = Field(2, ge=1, le=5, description="Tracking pyramid levels.")
    track_scale: int | None = Field(
        None,
        ge=1,
        le=4,
        description="Track at 1/N of the frame size, the model raycast at that size too "
        "(default: 2 for frames at least 480 pixels wide, else 1).",
    )
    keyframe_every: int = Field(10, ge=1, description="A keyframe every N fused frames.")
    loop_closure: bool = Field(True, description="Loop closure and pose-graph optimisation.")
    max_failed_share: float = Field(
        0.1,
        ge=0,
        le=1,
        description="The run fails its checks when a larger share of the frames could not be "
        "tracked.",
    )
    seed_stride: int = Field(
        4, ge=1, le=16, description="Seed method: every N-th pixel of each frame."
    )
    seed_triangulation: Literal["stitched", "per_view"] = Field(
        "stitched",
        description="Seed method: 'stitched' (one 2.5D Delaunay of the merged cloud on its "
        "base plane, the thesis) or 'per_view' (each frame in its own image, then joined; "
        "keeps the sides of objects seen from around).",
    )
    seed_normal_angle: float = Field(
        80.0,
        gt=0,
        le=90,
        description="Seed method: triangles whose normal is further than this from the "
        "viewing direction are removed, degrees.",
    )
    box: tuple[float, float, float, float, float, float] | None = Field(
        None, description="Object mode: xmin,ymin,zmin,xmax,ymax,zmax of the object, m."
    )
    first: int = Field(0, ge=0, description="First frame to use.")
    count: int | None = Field(None, ge=1, description="Number of frames to use (default all).")
    render: bool = Field(True, description="Render the model and the trajectory in the report.")

    def tracking_scale(self, width: int) -> int:
        """The tracking image is 1/this of a frame ``width`` pixels wide."""
        if self.track_scale is not None:
            return int(self.track_scale)
        return 2 if width >= 480 else 1

    def truncation(self) -> float:
        """The truncation distance, m."""
        return float(self.trunc) if self.trunc is not None else 5.0 * self.voxel


@dataclass(frozen=True, eq=False)
class RGBDResult:
    """What :func:`run_rgbd` wrote and measured.

    Attributes:
        out_dir, report, metrics_path: the run folder, report.html, metrics.json.
        mesh: the coloured model.
        trajectory: camera-to-world poses of the placed frames (frame ids = frame indices).
        metrics: what metrics.json holds.
    """

    out_dir: Path
    report: Path
    metrics_path: Path
    mesh: Mesh
    trajectory: Trajectory
    metrics: dict[str, Any]


def _trajectory(poses: dict[int, np.ndarray]) -> Trajectory:
    ids = sorted(poses)
    return Trajectory(
        [RigidTransform(R=poses[i][:3, :3], t=poses[i][:3, 3]) for i in ids],
        frame_ids=np.asarray(ids, dtype=np.int64),
    )


def _given_poses(source: FrameSource) -> dict[int, np.ndarray]:
    """Frame index -> given camera-to-world pose (frames without one are skipped)."""
    if source.poses is None:
        raise ConfigError(
            "fusing at given poses needs poses: give --poses FILE, or a folder with poses "
            "(trajectory.log, groundtruth.txt or frame-*.pose.txt)"
        )
    mats = source.poses.as_matrices()
    ids = np.asarray(source.poses.frame_ids).tolist()
    out = {int(k): mats[j] for j, k in enumerate(ids) if 0 <= int(k) < len(source)}
    if not out:
        raise ConfigError(
            f"none of the {len(ids)} given poses belongs to one of the {len(source)} frames"
        )
    return out


def _loop_closure(
    fusion: FusionRun, config: RGBDConfig, source: FrameSource
) -> tuple[dict[int, np.ndarray], dict[str, Any]]:
    """Pose-graph optimisation over the keyframes; returns the corrected poses of all placed
    frames and what it found."""
    poses = {r.index: r.pose for r in fusion.placed() if r.pose is not None}
    if not config.loop_closure or config.poses == "given" or len(fusion.keyframes) < 3:
        return poses, {"run": False}
    from meshwright.rgbd.pose_graph import close_loops

    corrected, found = close_loops(
        poses, fusion.keyframes, np.asarray(source.camera.K, dtype=np.float64), voxel=config.voxel
    )
    return corrected, {"run": True, **found}


def _initial_pose(reference: Trajectory | None, first: int) -> np.ndarray | None:
    """The reference's pose of the first frame (the tracked trajectory starts there, so the
    model lies in the reference's frame), or None."""
    if reference is None:
        return None
    ids = np.asarray(reference.frame_ids).tolist()
    if first not in ids:
        return None
    return reference.as_matrices()[ids.index(first)]


def _largest_move(a: dict[int, np.ndarray], b: dict[int, np.ndarray]) -> float:
    moves = [float(np.linalg.norm(a[k][:3, 3] - b[k][:3, 3])) for k in a if k in b]
    return max(moves, default=0.0)


def _tracking_csv(fusion: FusionRun) -> str:
    lines = [
        "index,name,placed,fused,how,rmse_m,inlier_fraction,photometric_rmse,"
        "iterations,valid_depth_share,reason"
    ]
    for r in fusion.records:
        reason = r.reason.replace(",", ";").replace("\n", " ")
        lines.append(
            f"{r.index},{r.name},{int(r.pose is not None)},{int(r.fused)},{r.how},"
            f"{r.rmse:.6g},{r.inlier_fraction:.4g},{r.photometric_rmse:.4g},{r.iterations},"
            f"{r.valid_share:.4g},{reason}"
        )
    return "\n".join(lines) + "\n"


def _stats(values: list[float]) -> dict[str, float | None]:
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=np.float64)
    if not v.size:
        return {"median": None, "max": None}
    return {"median": float(np.median(v)), "max": float(v.max())}


def _model(
    fusion: FusionRun, config: RGBDConfig, source: FrameSource, poses: dict[int, np.ndarray]
) -> tuple[Mesh, Any, dict[str, Any]]:
    """The mesh and cloud of the chosen method, and what the method measured."""
    info_: dict[str, Any] = {"method": config.method}
    if config.method == "tsdf":
        with status("marching cubes"):
            mesh = fusion.volume.extract_mesh()
            cloud = fusion.volume.extract_cloud()
        info_["voxel_blocks"] = int(fusion.volume.n_blocks)
        info_["volume_memory"] = quantity(fusion.volume.memory_bytes / 2**20, "MiB")
    else:
        from meshwright.rgbd.seed_model import seed_model

        clouds = _frame_clouds(source, config, poses)
        with status("seed method: stitching, down-sampling, 2.5D Delaunay"):
            mesh, seed_info = seed_model(
                clouds,
                voxel=config.voxel,
                noise_threshold=config.max_depth,
                max_normal_angle_deg=config.seed_normal_angle,
                object_mode=config.mode == "object",
                poses=[poses[i] for i in sorted(poses)],
                box=None if config.box is None else (config.box[:3], config.box[3:]),
                triangulation=config.seed_triangulation,
                grid="3d",
            )
        info_.update(_without_arrays(seed_info))
        from meshwright.core.pointcloud import PointCloud

        cloud = PointCloud(mesh.vertices, mesh.vertex_colors, unit="m")
    if config.mode == "object" and config.method == "tsdf":
        mesh, cloud, iso = _isolate(mesh, cloud, config)
        info_["isolation"] = iso
    return mesh, cloud, info_


def _without_arrays(d: dict[str, Any]) -> dict[str, Any]:
    """``d`` without its array values (indices, masks), recursively: what metrics.json keeps."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out[k] = _without_arrays(v)
        elif isinstance(v, np.ndarray) and v.size > 16:
            continue
        else:
            out[k] = v.tolist() if isinstance(v, np.ndarray) else v
    return out


def _frame_clouds(
    source: FrameSource, config: RGBDConfig, poses: dict[int, np.ndarray]
) -> list[Any]:
    from meshwright.core.frames import RGBDFrame
    from meshwright.core.progress import track
    from meshwright.rgbd.clouds import frame_to_pointcloud
    from meshwright.rgbd.preprocess import prepare_depth

    clouds = []
    for i in track(sorted(poses), "back-projecting frames"):
        depth, colour = source.read(i)
        depth = prepare_depth(
            depth,
            min_depth=config.min_depth,
            max_depth=config.max_depth,
            bilateral_sigma_depth=config.bilateral_sigma_depth if config.bilateral else 0.0,
            bilateral_sigma_px=config.bilateral_sigma_px,
        )
        w2c = np.linalg.inv(poses[i])
        cam = source.camera.replace(R=w2c[:3, :3], t=w2c[:3, 3])
        frame = RGBDFrame(np.asarray(depth, dtype=np.float64), colour, cam)
        clouds.append(frame_to_pointcloud(frame, stride=config.seed_stride, frame_index=i))
    return clouds


def _isolate(mesh: Mesh, cloud: Any, config: RGBDConfig) -> tuple[Mesh, Any, dict[str, Any]]:
    """Object mode on a fused model: isolate the cloud, keep the faces whose vertices lie
    near the isolated points."""
    from scipy.spatial import cKDTree

    from meshwright.rgbd.isolate import isolate_object

    with status("isolating the object"):
        obj, iso = isolate_object(cloud, box=config.box)
        near = cKDTree(obj.points).query(mesh.vertices, distance_upper_bound=config.voxel)[0]
        keep_v = np.isfinite(near)
        keep_f = keep_v[mesh.faces].all(axis=1)
        if not keep_f.any():
            raise TooFewPointsError(
                "object mode left no triangle of the model: give the object's --box"
            )
        from meshwright.surface.repair import remove_unreferenced_vertices

        mesh = remove_unreferenced_vertices(mesh.replace(faces=mesh.faces[keep_f]))[0]
    return mesh, obj, _without_arrays(iso)


def run_rgbd(
    config: RGBDConfig,
    source: FrameSource,
    out_dir: str | Path,
    *,
    reference: Trajectory | None = None,
    truth: Mesh | None = None,
    title: str | None = None,
    command: list[str] | None = None,
) -> RGBDResult:
    """Run the RGB-D pipeline into ``out_dir``.

    Args:
        config: the settings.
        source: the frames (see :class:`.rgbd_fusion.FrameSource`).
        out_dir: run folder (created).
        reference: poses to measure the tracked trajectory against (the folder's poses when
            tracking, or the demo's truth); frame ids = frame indices.
        truth: the true surface (the demo), to measure the model against.
        title: the report's title.
        command: the command line recorded in config.json.
    """
    from meshwright.io import save
    from meshwright.io.trajectory import write_indexed_matrix_lines
    from meshwright.pipelines import rgbd_report as rep
    from meshwright.report.run import open_run

    out = Path(out_dir)
    n_all = len(source)
    stop = n_all if config.count is None else min(n_all, config.first + config.count)
    indices = list(range(config.first, stop))
    if len(indices) < 1:
        raise ConfigError(f"--first {config.first} is past the last of the {n_all} frames")
    given = _given_poses(source) if config.poses == "given" else None
    with open_run(
        out,
        pipeline="rgbd",
        config=config,
        command=sys.argv if command is None else command,
        title=title or "meshwright rgbd: frames to a tracked, fused, coloured model",
    ) as run:
        run.add_input("frames", f"{len(indices)} of {n_all} ({source.layout} layout)")
        cam = source.camera
        run.add_input(
            "intrinsics",
            f"{cam.width}x{cam.height}, fx={cam.K[0, 0]:g}, fy={cam.K[1, 1]:g}, "
            f"cx={cam.K[0, 2]:g}, cy={cam.K[1, 2]:g}",
        )
        t_start = time.perf_counter()
        start = _initial_pose(reference, indices[0]) if given is None else None
        fusion = track_and_fuse(source, config, indices=indices, poses=given, initial_pose=start)
        t_loop = time.perf_counter() - t_start
        placed = {r.index: r.pose for r in fusion.placed() if r.pose is not None}
        if not placed:
            raise TooFewPointsError(
                "no frame could be placed: every frame lacked depth in range or failed tracking"
            )
        t0 = time.perf_counter()
        poses, loops = _loop_closure(fusion, config, source)
        moved = _largest_move(placed, poses)
        loops["largest_correction"] = quantity(moved, "m")
        timings = dict(fusion.timings)
        timings["loop_closure"] = time.perf_counter() - t0
        if loops.get("run") and moved > config.voxel:
            info(f"loop closure moved the poses by up to {moved:.3f} m: fusing again")
            t0 = time.perf_counter()
            fusion_final = track_and_fuse(
                source, config, indices=sorted(poses), poses=poses, what="fusing again"
            )
            timings["refusion"] = time.perf_counter() - t0
        else:
            fusion_final = fusion
        mesh, cloud, model_info = _model(fusion_final, config, source, poses)
        if mesh.n_faces == 0:
            raise TooFewPointsError("the fused model holds no surface (all frames empty?)")
        trajectory = _trajectory(poses)
        write_indexed_matrix_lines(trajectory, run.path("trajectory.txt"))
        save(trajectory, run.path("trajectory.log"))
        save(mesh, run.path("mesh.ply"))
        save(mesh, run.path("mesh.glb"))
        save(cloud, run.path("cloud.ply"))
        write_text_atomic(run.path("tracking.csv"), _tracking_csv(fusion))

        records = fusion.records
        failed = [r for r in records if r.how == "failed"]
        empty = [r for r in records if r.how == "no depth"]
        unposed = [r for r in records if r.how == "no pose"]
        tracked = [r for r in records if r.how in ("model", "retry", "keyframe")]
        n_loop = len(records)
        metrics: dict[str, Any] = {
            "input": {
                "layout": source.layout,
                "frames": len(indices),
                "image": f"{cam.width}x{cam.height}",
            },
            "tracking": {
                "poses": config.poses,
                "frames_placed": len(placed),
                "frames_tracked": len(tracked),
                "frames_failed": len(failed),
                "frames_without_depth": len(empty),
                "failed": [{"frame": r.name, "reason": r.reason} for r in failed],
                "without_depth": [r.name for r in empty],
                "without_given_pose": [r.name for r in unposed],
                "relocalised_on_keyframe": sum(r.how == "keyframe" for r in records),
                "rmse": {k: quantity(v, "m") for k, v in _stats([r.rmse for r in tracked]).items()},
                "inlier_fraction": _stats([r.inlier_fraction for r in tracked]),
                "keyframes": len(fusion.keyframes),
            },
            "loop_closure": loops,
            "model": {
                **model_info,
                "vertices": mesh.n_vertices,
                "triangles": mesh.n_faces,
                "cloud_points": len(cloud),
                "voxel": quantity(config.voxel, "m"),
                "truncation": quantity(config.truncation(), "m"),
            },
            "timings": {k: quantity(round(v, 3), "s") for k, v in timings.items()},
            "speed": {
                "frames_per_second": n_loop / max(t_loop, 1e-9),
                "integration_frames_per_second": sum(r.fused for r in records)
                / max(timings.get("integrate", 0.0), 1e-9),
            },
        }
        if reference is not None:
            metrics["trajectory_accuracy"] = rep.trajectory_accuracy(trajectory, reference)
        error = None
        if truth is not None:
            with status("measuring the model against the true surface"):
                metrics["surface_accuracy"], error = rep.surface_accuracy(mesh, truth)
        checks = result_checks(metrics, config, n_loop)
        metrics["checks"] = checks
        metrics["status"] = "ok" if checks["passed"] else "failed"
        metrics["failures"] = list(checks["reasons"])
        for reason in checks["reasons"]:
            run.add_warning(f"check failed: {reason}")
        if failed:
            warn(
                f"tracking failed on {len(failed)} of {n_loop} frames (not fused): "
                + ", ".join(r.name for r in failed[:5])
                + (" ..." if len(failed) > 5 else "")
            )
        if empty:
            note(f"{len(empty)} frames hold (almost) no depth in range and were skipped")
        if unposed:
            note(f"{len(unposed)} frames have no given pose and were skipped")
        run.add_metrics(metrics)
        with status("report"):
            rep.add_report(
                run,
                fusion,
                trajectory,
                reference,
                mesh,
                metrics,
                render=config.render,
                error=error,
            )
    return RGBDResult(out, out / "report.html", out / "metrics.json", mesh, trajectory, metrics)


def result_checks(metrics: dict[str, Any], config: RGBDConfig, n_frames: int) -> dict[str, Any]:
    """The run's own checks: the share of frames whose tracking failed, an empty model."""
    reasons = []
    failed = metrics["tracking"]["frames_failed"]
    if n_frames and failed / n_frames > config.max_failed_share:
        reasons.append(
            f"tracking failed on {failed} of {n_frames} frames "
            f"(more than {100 * config.max_failed_share:g} %)"
        )
    if metrics["model"]["triangles"] == 0:
        reasons.append("the model holds no triangle")
    return {"passed": not reasons, "reasons": reasons}
