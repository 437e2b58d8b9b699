"""The Kinect thesis' model (seed 001, 3.3-3.6): stitched clouds -> 2.5D Delaunay mesh.

The thesis' chain, for objects (3.5) and environments (3.6):

1. **stitch**: the scans, already posed in the world frame (the thesis placed them by a
   manually chosen reference and fixed rotations; here the pipeline gives tracked or known
   poses), are merged into one cloud (:func:`meshwright.cloud.merge.merge`, the scan index
   kept per point). The thesis' scaling to a magnification ``M`` (3.3.1) is left out: the
   clouds are metric.
2. **grid down-sampling** (3.3.2): with the scans' poses, each scan is gridded in its own
   Kinect frame, as the thesis did (``voxel`` x ``voxel`` cells of the XY image plane, the point
   nearest the cell's mean depth kept: :func:`meshwright.cloud.downsample.grid_downsample`);
   without poses a 3D grid of the stitched cloud (the point nearest each cell centre).
3. **noise threshold**: the thesis' "reduce the noise with a threshold value" as a depth
   threshold (points measured farther than ``noise_threshold`` go: the Kinect's error grows
   as the square of the depth, 1.3 cm at 3 m), then statistical outliers
   (:func:`meshwright.cloud.outliers.remove_statistical`).
4. **isolate** (object mode, 3.4.1): :func:`meshwright.rgbd.isolate.isolate_object`.
5. **2.5D Delaunay** (3.4.4) on the best-fit base plane
   (:func:`meshwright.surface.delaunay.delaunay_25d`, Triangle).
6. **triangles removed by their normal** (4.1.2, the chair): those whose normal is more than
   ``max_normal_angle_deg`` from the base-plane normal (the viewing direction), and those with
   an edge longer than ``max_edge`` (:func:`meshwright.surface.triangle_filters.combined_mask`).
7. **colour**: the vertices are measured points and keep their colours.

The thesis' single projection is weak where several scans see the object from around it (the
bucket, the sofa): the sides fold onto each other in one base plane. ``triangulation=
"per_view"`` is the better way beside it: each scan is triangulated in its own image (where a
depth map really is 2.5D), triangles are filtered by the angle to their own camera's ray, and
the per-scan meshes are joined. ``info`` holds the thesis table's columns: raw points, sampled
points, triangles, runtime per stage.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from meshwright.cloud.downsample import grid_downsample
from meshwright.cloud.merge import merge
from meshwright.cloud.outliers import remove_statistical
from meshwright.core.checks import check_array, check_positive
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.rgbd.isolate import isolate_object
from meshwright.surface.delaunay import delaunay_25d, triangulate_2d
from meshwright.surface.triangle_filters import combined_mask, keep_faces

__all__ = ["DEFAULT_MAX_EDGE_VOXELS", "DEFAULT_VOXEL", "seed_model"]

#: Default grid cell (metres): keeps about a fifth of the pixels of an object scanned at
#: 1-1.6 m (17-22 % on the synthetic chair, bucket and sofa), the 18-20 % of the thesis'
#: table 2.
DEFAULT_VOXEL = 0.007
#: Default longest triangle edge, in grid cells.
DEFAULT_MAX_EDGE_VOXELS = 5.0

Triangulation = Literal["stitched", "per_view"]


def _check_clouds(clouds: Any) -> list[PointCloud]:
    if isinstance(clouds, PointCloud):
        return [clouds]
    try:
        out = list(clouds)
    except TypeError:
        raise ValidationError("`clouds` must be a list of PointClouds") from None
    if not out:
        raise ValidationError("`clouds` must hold at least one point cloud (one per scan)")
    for i, c in enumerate(out):
        if not isinstance(c, PointCloud):
            raise ValidationError(f"`clouds[{i}]` must be a PointCloud, got {type(c).__name__}")
    return out


def _check_poses(poses: Any, n: int) -> list[np.ndarray] | None:
    if poses is None:
        return None
    out = [check_array(p, f"poses[{i}]", shape=(4, 4), dtype=np.float64) for i, p in
           enumerate(poses)]  # fmt: skip
    if len(out) != n:
        raise ValidationError(f"`poses` holds {len(out)} poses for {n} clouds: give one per scan")
    return out


def _to_camera(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World points (n, 3) into the camera frame of a camera-to-world pose (4, 4)."""
    R, t = pose[:3, :3], pose[:3, 3]
    return np.asarray((points - t) @ R)


def _downsample(cloud: PointCloud, voxel: float, poses: list[np.ndarray] | None) -> PointCloud:
    """The thesis' grid down-sampling (per scan in its Kinect frame, or a 3D grid)."""
    if poses is None:
        return grid_downsample(cloud, voxel, axes="xyz")[0]
    scan = cloud.attributes["scan"]
    keep = []
    for i, pose in enumerate(poses):
        idx = np.flatnonzero(scan == i)
        if not len(idx):
            continue
        local = PointCloud(_to_camera(cloud.points[idx], pose))
        keep.append(idx[grid_downsample(local, voxel, axes="xy")[1]])
    return cloud.select(np.sort(np.concatenate(keep)))


def _depths(cloud: PointCloud, poses: list[np.ndarray] | None) -> np.ndarray | None:
    """Per-point depth along its camera's axis (metres), or None when unknown."""
    if "depth" in cloud.attributes:
        return np.asarray(cloud.attributes["depth"], dtype=np.float64)
    if poses is None:
        return None
    z = np.empty(len(cloud))
    scan = cloud.attributes["scan"]
    for i, pose in enumerate(poses):
        sel = scan == i
        z[sel] = _to_camera(cloud.points[sel], pose)[:, 2]
    return z


def _per_view_mesh(
    cloud: PointCloud,
    poses: list[np.ndarray],
    max_edge: float | None,
    max_angle: float | None,
    stages: dict[str, float],
) -> tuple[Mesh, dict[str, int]]:
    """Each scan triangulated in its own image plane, filtered against its camera, joined;
    adds the seconds spent to ``stages['delaunay']`` and ``stages['filter']``."""
    scan = cloud.attributes["scan"]
    meshes: list[Mesh] = []
    removed: dict[str, int] = {}
    stages.setdefault("delaunay", 0.0)
    stages.setdefault("filter", 0.0)
    for i, pose in enumerate(poses):
        idx = np.flatnonzero(scan == i)
        if len(idx) < 3:
            continue
        part = cloud.select(idx)
        local = _to_camera(part.points, pose)
        front = local[:, 2] > 0
        if front.sum() < 3:
            continue
        part, local = part.select(front), local[front]
        uv = local[:, :2] / local[:, 2:3]
        t0 = time.perf_counter()
        try:
            faces = triangulate_2d(uv)
        except DegenerateGeometryError:  # collinear or identical points: no triangle
            continue
        # image triangles are CCW in (x right, y down): their normals point away from the
        # camera; flip them to face it
        mesh = Mesh(
            part.points,
            faces[:, [0, 2, 1]],
            vertex_colors=part.colors,
            vertex_attributes={"scan": np.full(len(part), i, np.int64)},
            unit=cloud.unit,
        )
        t1 = time.perf_counter()
        stages["delaunay"] += t1 - t0
        kept, gone = combined_mask(
            mesh,
            max_edge=max_edge,
            viewpoint=pose[:3, 3] if max_angle is not None else None,
            max_view_angle=max_angle,
            drop_degenerate=True,
        )
        for key, value in gone.items():
            removed[key] = removed.get(key, 0) + value
        if kept.any():
            meshes.append(keep_faces(mesh, kept))
        stages["filter"] += time.perf_counter() - t1
    if not meshes:
        raise TooFewPointsError(
            "every triangle of every scan was removed by the normal and edge filters; raise "
            "`max_normal_angle_deg` or `max_edge`"
        )
    offsets = np.cumsum([0] + [m.n_vertices for m in meshes[:-1]])
    colors = (
        np.concatenate([m.vertex_colors for m in meshes if m.vertex_colors is not None])
        if all(m.vertex_colors is not None for m in meshes)
        else None
    )
    joined = Mesh(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=True)]),
        vertex_colors=colors,
        vertex_attributes={"scan": np.concatenate([m.vertex_attributes["scan"] for m in meshes])},
        unit=cloud.unit,
    )
    return joined, removed


def seed_model(
    clouds: Sequence[PointCloud] | PointCloud,
    *,
    voxel: float = DEFAULT_VOXEL,
    noise_threshold: float | None = 3.0,
    max_normal_angle_deg: float | None = 80.0,
    object_mode: bool = False,
    poses: Sequence[Any] | None = None,
    box: Any = None,
    plane_distance: float = 0.01,
    cluster_distance: float | None = None,
    outlier_k: int = 16,
    outlier_std: float | None = 3.0,
    max_edge: float | None = None,
    triangulation: Triangulation = "stitched",
    grid: Literal["scan", "3d"] | None = None,
) -> tuple[Mesh, dict[str, Any]]:
    """The thesis' object or environment model from posed scans (see the module docstring).

    Args:
        clouds: one world-frame cloud per scan (metres), e.g. from
            :func:`meshwright.rgbd.frame_to_pointcloud` (its ``depth`` attribute is used for
            the noise threshold), colours optional.
        voxel: grid cell of the down-sampling, metres (> 0).
        noise_threshold: largest depth kept, metres (> 0), None keeps every depth. Needs the
            clouds' ``depth`` attribute or ``poses``; without either it is skipped (noted in
            ``info['notes']``).
        max_normal_angle_deg: triangles whose normal is farther than this from the base-plane
            normal (``"stitched"``) or from the ray to their camera (``"per_view"``) are
            removed, degrees in (0, 180]; None keeps them.
        object_mode: isolate the object (dominant plane removed, then ``box`` or the largest
            cluster) before meshing; otherwise the whole environment is meshed.
        poses: camera-to-world 4x4 of each scan (the poses the clouds were placed with):
            the per-scan grid in the Kinect frame, depths, the base-plane orientation and
            ``"per_view"`` need them; None uses a 3D grid.
        box: object mode: ``(min corner, max corner)`` to keep, world frame, metres.
        plane_distance: object mode: inlier distance of the dominant plane, metres.
        cluster_distance: object mode: largest gap inside the object, metres (default from the
            point spacing).
        outlier_k, outlier_std: statistical outlier removal (neighbours, standard deviations);
            ``outlier_std=None`` skips it.
        max_edge: longest triangle edge kept, metres; default 5 x ``voxel``.
        triangulation: ``"stitched"`` (the thesis: one 2.5D Delaunay of the merged cloud on its
            best-fit base plane) or ``"per_view"`` (each scan in its own image, then joined).
        grid: ``"scan"``: each scan gridded in its Kinect frame (the thesis; needs ``poses``);
            ``"3d"``: one 3D grid of the stitched cloud, which also thins where scans overlap
            (the choice for many overlapping frames); default ``"scan"`` with poses, else
            ``"3d"``.

    Returns:
        (mesh with vertex colours and a ``scan`` vertex attribute, info): ``raw_points``,
        ``sampled_points`` (after the grid), ``filtered_points`` (after the noise threshold),
        ``object_points`` (object mode), ``mesh_points`` (triangulated), ``triangles``,
        ``delaunay_triangles``, removed counts per filter, ``isolate`` (object mode: see
        :func:`isolate_object`), ``base_plane`` (``"stitched"``), ``runtime_s`` (total) and
        ``stages_s`` (seconds per stage: stitch, downsample, noise, isolate, delaunay,
        filter), ``notes``.

    Raises:
        TooFewPointsError: no points, or nothing left after a step (the message names it).
        ValidationError: bad options.
    """
    t_start = time.perf_counter()
    scans = _check_clouds(clouds)
    v = check_positive(voxel, "voxel")
    if noise_threshold is not None:
        check_positive(noise_threshold, "noise_threshold")
    if max_normal_angle_deg is not None:
        a = check_positive(max_normal_angle_deg, "max_normal_angle_deg")
        if a > 180:
            raise ValidationError(
                f"`max_normal_angle_deg` is in degrees and must be in (0, 180], got {a:g}"
            )
    if triangulation not in ("stitched", "per_view"):
        raise ValidationError(
            f"`triangulation` must be 'stitched' or 'per_view', got {triangulation!r}"
        )
    pose_list = _check_poses(poses, len(scans))
    if grid is None:
        grid = "3d" if pose_list is None else "scan"
    if grid not in ("scan", "3d"):
        raise ValidationError(f"`grid` must be 'scan' or '3d', got {grid!r}")
    if grid == "scan" and pose_list is None:
        raise ValidationError("grid='scan' needs `poses` (one camera pose per scan)")
    if triangulation == "per_view" and pose_list is None:
        raise ValidationError("triangulation='per_view' needs `poses` (one camera pose per scan)")
    edge = DEFAULT_MAX_EDGE_VOXELS * v if max_edge is None else check_positive(max_edge, "max_edge")
    stages: dict[str, float] = {}
    notes: list[str] = []
    info: dict[str, Any] = {
        "scans": len(scans),
        "voxel": v,
        "grid": grid,
        "triangulation": triangulation,
    }

    def lap(stage: str, t0: float) -> float:
        now = time.perf_counter()
        stages[stage] = now - t0
        return now

    t0 = time.perf_counter()
    raw = sum(len(c) for c in scans)
    info["raw_points"] = raw
    if raw == 0:
        raise TooFewPointsError("the scans hold no point: every depth is missing (0)")
    stitched = merge(scans, source_attribute="scan")
    t0 = lap("stitch", t0)

    cloud = _downsample(stitched, v, pose_list if grid == "scan" else None)
    info["sampled_points"] = len(cloud)
    t0 = lap("downsample", t0)

    if noise_threshold is not None:
        depth = _depths(cloud, pose_list)
        if depth is None:
            notes.append("noise threshold skipped: the clouds carry no depth and no poses")
        else:
            near = depth <= noise_threshold
            info["removed_depth"] = int(len(cloud) - near.sum())
            if not near.any():
                raise TooFewPointsError(
                    f"every point is farther than the noise threshold {noise_threshold:g} m "
                    f"(nearest {depth.min():.2f} m): raise `noise_threshold`"
                )
            cloud = cloud.select(near)
    if outlier_std is not None and len(cloud) > outlier_k:
        cloud, inl = remove_statistical(cloud, k=outlier_k, std_ratio=outlier_std)
        info["removed_outliers"] = int(len(inl) - inl.sum())
    info["filtered_points"] = len(cloud)
    t0 = lap("noise", t0)

    if object_mode:
        cloud, iso = isolate_object(
            cloud, box=box, plane_distance=plane_distance, cluster_distance=cluster_distance
        )
        iso.pop("index", None)
        info["isolate"] = iso
        info["object_points"] = len(cloud)
        t0 = lap("isolate", t0)
    if len(cloud) < 3:
        raise TooFewPointsError(
            f"only {len(cloud)} point(s) left to triangulate after the noise filters"
            + (" and the isolation" if object_mode else "")
        )

    if triangulation == "stitched":
        viewpoint = None
        if pose_list is not None:
            viewpoint = np.mean([p[:3, 3] for p in pose_list], axis=0)
        full = delaunay_25d(cloud, plane="fit", viewpoint=viewpoint)
        info["delaunay_triangles"] = int(full.meta["n_delaunay_triangles"])
        info["removed_duplicate_points"] = int(full.meta["n_duplicate_points"])
        normal = np.asarray(full.meta["plane_normal"], dtype=np.float64)
        info["base_plane"] = {"origin": full.meta["plane_origin"], "normal": normal.tolist()}
        t0 = lap("delaunay", t0)
        kept, removed = combined_mask(
            full,
            max_edge=edge,
            direction=normal if max_normal_angle_deg is not None else None,
            max_normal_angle=max_normal_angle_deg,
        )
        info.update(removed)
        if not kept.any():
            raise TooFewPointsError(
                f"all {full.n_faces:,} triangles were removed by the normal and edge filters "
                f"({removed}); raise `max_normal_angle_deg` or `max_edge`"
            )
        mesh = keep_faces(full, kept)
        mesh = mesh.replace(meta={})
        t0 = lap("filter", t0)
    else:
        assert pose_list is not None
        mesh, removed = _per_view_mesh(cloud, pose_list, edge, max_normal_angle_deg, stages)
        info.update(removed)
    info["mesh_points"] = mesh.n_vertices
    info["triangles"] = mesh.n_faces
    info["stages_s"] = stages
    info["runtime_s"] = time.perf_counter() - t_start
    info["notes"] = notes
    mesh = mesh.replace(meta={"method": "seed", "triangulation": triangulation})
    return mesh, info
