"""``meshwright stereo run``: seed 003's binocular face reconstruction, end to end and measured.

Inputs: chessboard images of the rig (or a saved rig file) and one image per camera of a rig
of two or more cameras side by side (seed 003: three, giving the left-middle and middle-right
pairs). Folder layout (``k`` = camera index, left to right; pairs are cameras ``k, k + 1``)::

    boards/cam0_<id>.png  cam1_<id>.png ...   the same board pose shares its <id>
    images/cam0.png  cam1.png  cam2.png       one image of the object per camera
    ground_truth.json                         optional, beside images/ (synthetic captures)

Steps (seed 003 section letters), each a library function of its own:

1. calibration (a): :func:`meshwright.calib.stereo.calibrate_stereo` per pair, chained into
   one rig in the frame of camera 0; or a rig file (:mod:`meshwright.io.cameras`);
2. lens distortion compensation (b): :func:`meshwright.stereo.undistort.undistort_image`
   (the shift it makes is measured); rectification removes the distortion again in the same
   resampling as it turns the images;
3. global colour normalisation (c, eq. 4-6) of all images to the middle one;
4. rectification (e) with its epipolar-line picture and the vertical disparity of board
   corners after rectification;
5. SGM (f, eq. 7) with parameters derived from the pair, unreliable-disparity detection
   (uniqueness, left-right, speckles) and refinement (g, eq. 8 and WLS etc.);
6. background masks (d): the seed's Canny + morphology, depth-based, GrabCut seeded from the
   depth mask; scored against the true masks when there is a ground truth;
7. reprojection (h, eq. 9-11) of the masked disparities to coloured clouds in camera 0's frame;
8. ICP (i, eq. 12) of each later pair's cloud onto the earlier ones, starting from the
   calibrated poses, then the distance-threshold merge and outlier removal;
9. meshing (j): 2.5D Delaunay over the view plane after the seed's resolution sieve, with the
   long-edge filter; isotropic remeshing when its eq. 14 reliability is below the target;
   screened Poisson beside it;
10. quality report (eq. 14) and, with a ground truth, the point error of the cloud and the
    meshes against the true surface.

Everything goes into one run folder (:func:`meshwright.report.run.open_run`): ``rig.json``,
``undistorted/``, ``rectified/``, ``disparity/`` (PFM, +inf invalid, and colour PNGs),
``masks/``, ``clouds/``, ``merged.ply``, ``mesh.ply``, ``mesh_poisson.ply``, ``metrics.json``
and ``report.html``. Figures, ground-truth reading, meshing and its quality report are in
:mod:`.stereo_report`.

Hand-written here: only the orchestration (folder discovery, chaining the pair calibrations,
automatic spacing-based thresholds); every algorithm is a meshwright step or a library's.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from meshwright.core.camera import Camera
from meshwright.core.errors import (
    ConfigError,
    DegenerateGeometryError,
    MeshwrightError,
    ValidationError,
)
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.core.progress import info, status
from meshwright.io._images import read_texture
from meshwright.io.cameras import read_cameras_and_unit, write_cameras
from meshwright.io.registry import save
from meshwright.pipelines import stereo_report as rep
from meshwright.pipelines.stereo_inputs import (
    StereoInputs,
    find_board_pairs,
    find_camera_images,
    read_images,
)
from meshwright.report.metrics import quantity
from meshwright.report.run import RunOutput, open_run

MASK_METHODS = ("canny", "disparity", "grabcut", "none")


class StereoConfig(BaseModel):
    """Settings of the stereo pipeline; lengths in ``unit`` unless a field says otherwise."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    unit: str = Field("m", description="Length unit of the board square, rig and outputs.")
    board_pattern: str = Field("9x6", description="Chessboard inner corners, cols x rows.")
    square_size: float = Field(0.025, gt=0, description="Chessboard square side, in `unit`.")
    max_disparity: int | Literal["auto"] = Field(
        "auto", description="Largest disparity searched, px, or 'auto' (from the images)."
    )
    sgm_mode: Literal["3way", "hh", "sgbm", "hh4"] = Field("3way", description="SGBM paths.")
    refine: Literal["joint-bilateral", "bilateral", "wmf", "wls", "fgs", "fill", "none"] = Field(
        "bilateral",
        description="Disparity refinement: 'joint-bilateral' averages the reliable neighbours "
        "(colour-weighted, not dense); 'bilateral' (default) fills holes first, then the same "
        "joint bilateral filter; 'wmf' weighted median, 'fgs' fast global smoother; 'wls' is best "
        "for Middlebury bad-2 but smooths depth here (synthetic face: point RMS 1.9 mm against "
        "0.8 mm); 'none' keeps the checked raw map.",
    )
    normalization: Literal["meanstd", "histogram", "quantile", "none"] = Field(
        "meanstd",
        description="Colour normalisation to the middle image: 'meanstd' (mean and standard "
        "deviation per channel), 'histogram' (CDF matching), 'quantile', 'none'.",
    )
    mask_method: Literal["canny", "disparity", "grabcut", "none"] = Field(
        "grabcut",
        description="Mask that selects the object's pixels: 'canny' (edges + morphology), "
        "'disparity' "
        "(stands out of the background plane), 'grabcut' (seeded from 'disparity'), 'none'.",
    )
    mask_threshold: float = Field(
        1.0, gt=0, description="Depth mask: disparity margin above the background plane, px."
    )
    cloud_pixels: Literal["all", "reliable"] = Field(
        "all",
        description="Pixels reprojected inside the mask: 'all' (refined, holes filled) or "
        "'reliable' (only those that passed the reliability tests).",
    )
    icp: bool = Field(True, description="Refine the calibrated pair poses by ICP.")
    icp_method: Literal["point_to_point", "point_to_plane"] = Field(
        "point_to_plane", description="ICP error: point-to-point or point-to-plane."
    )
    icp_max_distance: float | Literal["auto"] = Field(
        "auto", description="ICP capture radius, `unit`; 'auto' = 4 x the point spacing."
    )
    merge_distance: float | Literal["auto"] = Field(
        "auto",
        description="Points of a group no wider than this are fused into their mean, `unit`; "
        "'auto' = the point spacing.",
    )
    outlier_k: int = Field(20, ge=1, description="Statistical outlier removal: neighbours.")
    outlier_std_ratio: float = Field(2.0, gt=0, description="Outlier threshold, std units.")
    mesh_method: Literal["delaunay", "poisson"] = Field(
        "delaunay", description="Mesh written as mesh.ply: 'delaunay' (2.5D) or 'poisson'."
    )
    poisson_beside: bool = Field(True, description="Also build the other mesh, for comparison.")
    grid_resolution: float | Literal["auto", "none"] = Field(
        "auto",
        description="Resolution sieve before Delaunay (grid cell in the view plane, "
        "`unit`); 'auto' = 1.5 x spacing, 'none' keeps every point.",
    )
    max_edge: float | Literal["auto", "none"] = Field(
        "auto",
        description="Long-edge filter of the Delaunay mesh, `unit`; 'auto' = 8 x cell "
        "(4 x left holes where steep, noisy slopes stretch triangles).",
    )
    angle_threshold_deg: float = Field(
        30.0,
        gt=0,
        le=60,
        description="Mesh reliability counts triangles whose minimum angle is at least this, "
        "degrees.",
    )
    min_reliability: float = Field(
        0.95,
        ge=0,
        le=1,
        description="Remesh the Delaunay mesh when its reliability (share of triangles with a "
        "minimum angle >= the threshold) is below this.",
    )
    remesh_feature_deg: float = Field(
        180.0,
        ge=0,
        le=180,
        description="Remeshing keeps edges with a dihedral angle above this as creases, "
        "degrees; 180 keeps none (a noisy stereo surface has no trustworthy sharp edges).",
    )
    remesh_edge: float | Literal["auto"] = Field(
        "auto", description="Target edge of the remeshing, `unit`; 'auto' = 2 x spacing."
    )
    remesh_iterations: int = Field(5, ge=1, le=50, description="Remeshing passes.")
    poisson_depth: int = Field(
        7, ge=4, le=12, description="Poisson octree depth (finest cell ~ extent / 2^depth)."
    )
    rectify_alpha: float = Field(0.0, ge=0, le=1, description="Rectification free scaling.")
    render: bool = Field(True, description="Render the cloud and mesh pictures of the report.")

    @field_validator("refine", mode="before")
    @classmethod
    def _refine_alias(cls, value: Any) -> Any:
        return {"seed": "joint-bilateral"}.get(value, value)

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> StereoConfig:
        """A named preset (:data:`PRESETS`) with ``overrides`` on top.

        Raises:
            ConfigError: unknown preset name.
        """
        name = PRESET_ALIASES.get(name, name)
        if name not in PRESETS:
            raise ConfigError(f"unknown stereo preset {name!r}; choose one of {sorted(PRESETS)}")
        return cls(**{**PRESETS[name], **overrides})


#: Named settings. ``paper``: seed 003 as it describes itself (Canny mask, eq. 8 smoothing of
#: the reliable pixels, point-to-point ICP of eq. 12, no remeshing); ``default``: the measured
#: better steps (GrabCut mask, hole filling + joint bilateral, remeshing below 0.95).
PRESETS: dict[str, dict[str, Any]] = {
    "default": {},
    "paper": {
        "mask_method": "canny",
        "refine": "joint-bilateral",
        "normalization": "meanstd",
        "icp_method": "point_to_point",
        "min_reliability": 0.0,
    },
}
#: Older preset names still accepted.
PRESET_ALIASES: dict[str, str] = {"seed": "paper"}


@dataclass(frozen=True, eq=False)
class StereoResult:
    """What :func:`run_stereo` wrote and measured.

    Attributes:
        out_dir: the run folder.
        report, metrics_path: report.html and metrics.json.
        cameras: the rig's cameras, in camera 0's frame.
        cloud: the merged, cleaned cloud (camera 0 frame, ``unit``).
        mesh: the mesh written as mesh.ply.
        metrics: the metrics written to metrics.json.
    """

    out_dir: Path
    report: Path
    metrics_path: Path
    cameras: tuple[Camera, ...]
    cloud: PointCloud
    mesh: Mesh
    metrics: dict[str, Any]


# -- calibration ------------------------------------------------------------------------------
def _in_first_frame(cameras: list[Camera]) -> tuple[Camera, ...]:
    R0, t0 = cameras[0].R, cameras[0].t
    out = []
    for cam in cameras:
        R = cam.R @ R0.T
        out.append(cam.replace(R=R, t=cam.t - R @ t0))
    return tuple(out)


def load_rig(path: Path, n_cameras: int, image_size: tuple[int, int]) -> tuple[Camera, ...]:
    """Cameras of a rig file, moved into camera 0's frame; checked against the images.

    Raises:
        FormatError: unreadable file. ValidationError: camera count or image size mismatch.
    """
    cameras, _ = read_cameras_and_unit(path)
    if len(cameras) != n_cameras:
        raise ValidationError(
            f"the rig file {path} holds {len(cameras)} cameras but there are {n_cameras} "
            "camera images: give the rig file of this camera set"
        )
    for k, cam in enumerate(cameras):
        if (cam.width, cam.height) != image_size:
            raise ValidationError(
                f"camera {k} of the rig file {path} was calibrated for {cam.width}x{cam.height} "
                f"px images but the images are {image_size[0]}x{image_size[1]} px: use the rig "
                "file made for these images (or recalibrate)"
            )
    return _in_first_frame(cameras)


def calibrate_rig(
    boards: Path, n_cameras: int, config: StereoConfig, image_size: tuple[int, int]
) -> tuple[tuple[Camera, ...], dict[str, Any]]:
    """Calibrate each consecutive pair and chain them into one rig in camera 0's frame.

    Camera ``k`` (k >= 1) keeps the intrinsics of the pair that calibrated it as its right
    camera; each pair's R, T poses the next camera.

    Returns:
        (cameras, metrics per pair).
    """
    from meshwright.calib.stereo import calibrate_stereo

    cams: list[Camera] = []
    metrics: dict[str, Any] = {}
    for k in range(n_cameras - 1):
        left, right = find_board_pairs(boards, k, k + 1)
        with status(f"calibrating cameras {k} and {k + 1}"):
            result = calibrate_stereo(
                left, right, pattern=config.board_pattern, square=config.square_size
            )
        if (result.left_camera.width, result.left_camera.height) != image_size:
            raise ValidationError(
                f"the board images of cam{k} are {result.left_camera.width}x"
                f"{result.left_camera.height} px but the camera images are {image_size[0]}x"
                f"{image_size[1]} px: boards and images must come from the same cameras"
            )
        if k == 0:
            cams.append(result.left_camera.replace(name="cam0"))
        prev = cams[k]
        R = result.R @ prev.R
        t = result.R @ prev.t + result.T
        cams.append(result.right_camera.replace(R=R, t=t, name=f"cam{k + 1}"))
        metrics[f"pair{k}"] = {
            "cameras": [k, k + 1],
            "pairs_used": len(result.pairs),
            "pairs_rejected": len(result.rejected),
            "rms": quantity(result.rms, "px"),
            "baseline": quantity(result.baseline, config.unit),
            "rotation_angle": quantity(result.rotation_angle, "deg"),
        }
    return tuple(cams), metrics


# -- per-step helpers -------------------------------------------------------------------------
def _auto(value: float | str, default: float) -> float:
    return default if value == "auto" else float(value)


def background_masks(
    image: np.ndarray, disparity: np.ndarray, reliable: np.ndarray, config: StereoConfig
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The seed's Canny mask, the depth mask and GrabCut seeded from it, (h, w) bool each.

    Args:
        image: (h, w, 3) uint8 RGB rectified left image.
        disparity: (h, w) float32 checked disparity, px, NaN = rejected.
        reliable: (h, w) bool pixels that passed the reliability tests.
        config: ``mask_method`` (whose failure is an error) and ``mask_threshold`` (px).

    Returns:
        (masks by method, failures: method -> reason, for the methods that failed and were
        not the one selected).
    """
    from meshwright.stereo import masks as mk

    masks: dict[str, np.ndarray] = {}
    failures: dict[str, Any] = {}
    for method in ("canny", "disparity", "grabcut"):
        try:
            if method == "canny":
                m = mk.edge_mask(image)
            elif method == "disparity":
                m = mk.disparity_mask(disparity, valid=reliable, threshold=config.mask_threshold)
            elif "disparity" in masks:
                m = mk.grabcut_mask(image, masks["disparity"])
            else:
                raise DegenerateGeometryError(
                    f"GrabCut needs the depth mask as its seed, which failed: "
                    f"{failures['disparity']['failed']}"
                )
        except MeshwrightError as exc:
            if method == config.mask_method:
                raise
            failures[method] = rep.describe_failure(exc)
            continue
        masks[method] = np.asarray(m, dtype=bool)
    return masks, failures


@dataclass(frozen=True, eq=False)
class _Pair:
    cloud: PointCloud
    metrics: dict[str, Any]


def process_pair(
    run: RunOutput,
    k: int,
    cameras: tuple[Camera, ...],
    images: list[np.ndarray],
    config: StereoConfig,
    *,
    boards: Path | None,
    truth: rep.StereoGroundTruth | None,
) -> _Pair:
    """Rectify, match, check, refine, mask and reproject the pair (camera k, camera k + 1)."""
    from meshwright.report.images import save_image
    from meshwright.stereo.rectify import (
        board_rectification_check,
        epipolar_lines_image,
        rectify_pair,
        rectify_rig,
    )
    from meshwright.stereo.refine import refine_disparity
    from meshwright.stereo.reliability import apply_mask, detect_unreliable
    from meshwright.stereo.reproject import disparity_to_points
    from meshwright.stereo.sgm import compute_disparity, derive_sgm_params

    name = f"pair{k}"
    out: dict[str, Any] = {"cameras": [k, k + 1]}
    rig = rectify_rig(cameras[k], cameras[k + 1], alpha=config.rectify_alpha)
    left, right = rectify_pair(rig, images[k], images[k + 1])
    out["rectified"] = {
        "focal": quantity(rig.focal, "px"),
        "baseline": quantity(rig.baseline, config.unit),
        "doffs": quantity(rig.doffs, "px"),
    }
    save_image(left, run.path(f"rectified/{name}_left.png"))
    save_image(right, run.path(f"rectified/{name}_right.png"))
    epi = run.path(f"rectified/{name}_epipolar.png")
    save_image(epipolar_lines_image(left, right, spacing=24), epi)
    run.add_image(f"{name}: rectified cam{k} | cam{k + 1} with epipolar lines (rows)", epi)
    if boards is not None:
        bl, br = find_board_pairs(boards, k, k + 1)
        board_l, board_r = read_texture(bl[0]), read_texture(br[0])
        rect_l, rect_r = rectify_pair(rig, board_l, board_r)
        check = board_rectification_check(
            rig, board_l, board_r, rect_l, rect_r, pattern=config.board_pattern
        )
        out["rectification_check"] = {"board": bl[0].stem.split("_", 1)[1], **check.as_dict()}

    # SGM (seed f): parameters from the pair, then the checks and the refinement (seed g)
    max_d = None if config.max_disparity == "auto" else int(config.max_disparity)
    t0 = time.perf_counter()
    params = derive_sgm_params(left, right, max_disparity=max_d, mode=config.sgm_mode)
    t1 = time.perf_counter()
    raw_result = compute_disparity(left, right, params, with_right=True)
    t2 = time.perf_counter()
    checks = detect_unreliable(raw_result)
    if not checks.reliable.any():
        raise DegenerateGeometryError(
            f"no disparity found in pair {k}: every matched pixel failed the reliability "
            "tests (are the cameras in left-to-right order?)"
        )
    raw = apply_mask(raw_result.left, ~checks.reliable)
    t3 = time.perf_counter()
    if config.refine == "none":
        disparity = np.asarray(raw, dtype=np.float32)
    else:
        refined = refine_disparity(raw, left, method=config.refine)
        disparity = np.asarray(refined.disparity, dtype=np.float32)
    t4 = time.perf_counter()
    p = params
    out["sgm"] = {
        "min_disparity": quantity(p.min_disparity, "px"),
        "num_disparities": quantity(p.num_disparities, "px"),
        "block_size": quantity(p.block_size, "px"),
        "p1": p.p1,
        "p2": p.p2,
        "uniqueness": quantity(p.uniqueness, "%"),
        "time_parameters": rep.format_seconds(t1 - t0),
        "time_sgbm_left_and_right": rep.format_seconds(t2 - t1),
        "time_checks": rep.format_seconds(t3 - t2),
        "time_refinement": rep.format_seconds(t4 - t3),
    }
    out["reliability"] = {key: quantity(100.0 * v, "%") for key, v in checks.fractions().items()}
    out["refinement"] = {
        "method": config.refine,
        "density": quantity(100.0 * float(np.isfinite(disparity).mean()), "%"),
    }
    rep.write_disparities(run, name, disparity, raw, refine=config.refine)

    # background masks (seed d): the seed's and the better ones, measured when truth is known
    masks, failures = background_masks(left, raw, checks.reliable, config)
    truth_mask = None
    if truth is not None:
        gt_l, _ = rectify_pair(
            rig,
            truth.masks[k].astype(np.uint8) * 255,
            truth.masks[k + 1].astype(np.uint8) * 255,
            interpolation="nearest",
        )
        truth_mask = gt_l > 127
    out["masks"] = rep.write_masks(run, name, left, masks, truth_mask)
    out["masks"].update(failures)

    # reprojection (seed h, eq. 9-11) into camera 0's frame ("world" of the chained rig)
    # disparities below the searched range (or under 1 px: depth beyond f B) were not
    # measured: refinement and hole filling can leave such values at image borders
    select = np.isfinite(disparity)
    lowest = max(float(p.min_disparity), 1.0)
    below = select & (disparity < lowest)
    select &= ~below
    if config.mask_method != "none":
        select &= masks[config.mask_method]
    if config.cloud_pixels == "reliable":
        select &= checks.reliable
    cloud = disparity_to_points(disparity, rig, image=left, mask=select, frame="world")
    cloud = cloud.replace(unit=config.unit)
    save(cloud, run.path(f"clouds/{name}.ply"))
    out["cloud"] = {
        "points": len(cloud),
        "behind_camera": int(cloud.meta.get("behind", 0)),
        "below_search_range": int(below.sum()),
    }
    return _Pair(cloud, out)


def merge_clouds(
    clouds: list[PointCloud], config: StereoConfig
) -> tuple[PointCloud, dict[str, Any], list[str]]:
    """ICP-align every later cloud onto the earlier ones (eq. 12), merge close points, and
    remove statistical outliers. Returns (cloud, metrics, warnings)."""
    from meshwright.cloud.icp import icp
    from meshwright.cloud.merge import merge, merge_close_points
    from meshwright.cloud.outliers import remove_statistical

    spacing = rep.point_spacing(clouds[0])
    metrics: dict[str, Any] = {"spacing": quantity(spacing, config.unit)}
    warnings: list[str] = []
    aligned = [clouds[0].with_attribute("pair", np.zeros(len(clouds[0]), np.int64))]
    capture = _auto(config.icp_max_distance, 4.0 * spacing)
    for p, cloud in enumerate(clouds[1:], start=1):
        entry: dict[str, Any] = {"max_distance": quantity(capture, config.unit)}
        moved = cloud
        if config.icp:
            target = PointCloud.concatenate([a.replace(attributes={}) for a in aligned])
            result = icp(
                cloud.replace(attributes={}),
                target,
                max_distance=capture,
                method=config.icp_method,
            )
            T = result.transform
            entry.update(
                {
                    "fitness": result.fitness,
                    "inlier_rmse": quantity(result.inlier_rmse, config.unit),
                    "correction_rotation": quantity(math.degrees(T.rotation_angle()), "deg"),
                    "correction_translation": quantity(float(np.linalg.norm(T.t)), config.unit),
                    "ok": result.ok,
                }
            )
            if result.ok:
                moved = cloud.transformed(T)
            else:
                warnings.append(
                    f"ICP of pair {p} not trusted ({'; '.join(result.reasons)}): kept the "
                    "calibrated pose"
                )
        metrics[f"icp_pair{p}"] = entry
        aligned.append(moved.with_attribute("pair", np.full(len(moved), p, np.int64)))
    stacked = merge([a.replace(attributes={"pair": a.attributes["pair"]}) for a in aligned])
    distance = _auto(config.merge_distance, spacing)
    fused = merge_close_points(stacked, distance)
    clean, inliers = remove_statistical(
        fused.cloud, k=config.outlier_k, std_ratio=config.outlier_std_ratio
    )
    metrics.update(
        {
            "points_before_merge": len(stacked),
            "merge_distance": quantity(distance, config.unit),
            "points_after_merge": len(fused.cloud),
            "outliers_removed": int(np.count_nonzero(~inliers)),
            "points": len(clean),
        }
    )
    return clean, metrics, warnings


def _check_texture(images: list[np.ndarray], paths: list[Path]) -> None:
    from meshwright.stereo.sgm import textured_fraction

    for img, p in zip(images, paths, strict=True):
        share = textured_fraction(img)
        if share < 0.01:
            raise DegenerateGeometryError(
                f"no disparity can be found in {p.name}: only {share:.1%} of it has texture "
                "(blank, flat or overexposed image?); stereo matching needs texture"
            )


def _summarise(run: Any, metrics: dict[str, Any], config: StereoConfig) -> None:
    """The headline figures at the top of the report: calibration, density, accuracy, mesh."""
    for name, block in metrics.get("calibration", {}).items():
        if isinstance(block, dict) and "rms" in block:
            run.add_summary(f"calibration {name} RMS", block["rms"])
    for name, block in metrics.get("pair_results", {}).items():
        reliable = block.get("reliability", {}).get("reliable")
        if reliable is not None:
            run.add_summary(f"{name} reliable disparities", reliable)
    for name, block in metrics.get("accuracy", {}).items():
        if isinstance(block, dict) and "rms" in block:
            run.add_summary(f"{name} point error RMS vs truth", block["rms"])
    run.add_summary(
        f"mesh ({config.mesh_method}) reliability: share of triangles with a minimum angle >= "
        f"{config.angle_threshold_deg:g} deg",
        metrics["mesh"]["reliability"],
    )


def run_stereo(config: StereoConfig, inputs: StereoInputs, out_dir: str | Path) -> StereoResult:
    """Run the stereo pipeline (see the module docstring) into ``out_dir``.

    Args:
        config: the settings.
        inputs: images, boards or rig, optional ground truth.
        out_dir: the run folder (created; files of an earlier run are replaced).

    Returns:
        StereoResult with the paths, the rig, the merged cloud, the mesh and the metrics.

    Raises:
        ConfigError: neither boards nor a rig file.
        FormatError: missing folders, badly named or unreadable images, a bad rig file.
        ValidationError: images of different sizes, a rig file that does not fit them.
        DegenerateGeometryError: images without texture (no disparity can be found), a rig
            that cannot be rectified.
        TooFewPointsError: too few board views, or nothing left to mesh.
    """
    from meshwright.report.images import save_image
    from meshwright.stereo.colour import normalize_colours
    from meshwright.stereo.undistort import undistort_image

    if not isinstance(config, StereoConfig):
        raise ConfigError(f"`config` must be a StereoConfig, got {type(config).__name__}")
    if inputs.rig is None and inputs.boards is None:
        raise ConfigError("give chessboard images of the rig (boards) or a rig file (rig)")
    paths = find_camera_images(inputs.images)
    images = read_images(paths)
    n = len(images)
    size = (images[0].shape[1], images[0].shape[0])
    cams = None if inputs.rig is None else load_rig(inputs.rig, n, size)
    _check_texture(images, paths)
    truth = (
        None if inputs.ground_truth is None else rep.read_stereo_ground_truth(inputs.ground_truth)
    )
    if truth is not None and len(truth.cameras) != n:
        raise ValidationError(
            f"the ground truth describes {len(truth.cameras)} cameras but there are {n} images"
        )
    out = Path(out_dir)
    with open_run(
        out,
        pipeline="stereo",
        config=config,
        command=sys.argv,
        title="meshwright stereo: chessboards and stereo pairs to a measured mesh",
    ) as run:
        run.add_input("images", [str(p) for p in paths])
        run.add_input("boards", None if inputs.boards is None else str(inputs.boards))
        run.add_input("rig file", None if inputs.rig is None else str(inputs.rig))
        run.add_input("ground truth", None if truth is None else str(truth.path))
        run.add_input("unit", config.unit)
        metrics: dict[str, Any] = {"unit": config.unit, "cameras": n, "pairs": n - 1}
        try:
            if cams is None:
                assert inputs.boards is not None
                cams, metrics["calibration"] = calibrate_rig(inputs.boards, n, config, size)
            else:
                metrics["calibration"] = {"rig_file": str(inputs.rig)}
            if truth is not None:
                metrics["calibration_truth"] = rep.calibration_against_truth(
                    cams, truth, config.unit
                )
            write_cameras(list(cams), run.path("rig.json"), unit=config.unit)

            metrics["undistortion"] = {}
            for k, (cam, img) in enumerate(zip(cams, images, strict=True)):
                save_image(undistort_image(img, cam), run.path(f"undistorted/cam{k}.png"))
                metrics["undistortion"][f"cam{k}"] = {
                    "max_shift": quantity(
                        rep.distortion_shift(cam), "px", note="largest on the border"
                    )
                }
            if config.normalization == "none":
                normalised = [img.copy() for img in images]
            else:
                normalised = normalize_colours(images, method=config.normalization)
            metrics["colour"] = {
                f"cam{k}": {
                    "before": rep.grey_statistics(a),
                    "after": rep.grey_statistics(b),
                }
                for k, (a, b) in enumerate(zip(images, normalised, strict=True))
            }
            metrics["colour"]["reference"] = f"cam{n // 2}"

            pairs = []
            for k in range(n - 1):
                with status(f"pair {k}: rectify, match, mask, reproject"):
                    pairs.append(
                        process_pair(
                            run, k, cams, normalised, config, boards=inputs.boards, truth=truth
                        )
                    )
            metrics["pair_results"] = {f"pair{k}": p.metrics for k, p in enumerate(pairs)}

            with status("merging the clouds"):
                cloud, merge_metrics, warnings = merge_clouds([p.cloud for p in pairs], config)
            for w in warnings:
                run.add_warning(w)
            metrics["merge"] = merge_metrics
            save(cloud.replace(attributes={}), run.path("merged.ply"))
            spacing = float(merge_metrics["spacing"]["value"])
            with status("meshing"):
                meshes, mesh_metrics, warnings = rep.build_meshes(cloud, config, spacing)
            for w in warnings:
                run.add_warning(w)
            metrics["mesh"] = mesh_metrics
            primary = meshes[config.mesh_method]
            metrics["mesh"]["written_as_mesh_ply"] = config.mesh_method
            metrics["mesh"]["reliability"] = mesh_metrics[config.mesh_method]["reliability"]
            save(primary, run.path("mesh.ply"))
            if "poisson" in meshes and config.mesh_method != "poisson":
                save(meshes["poisson"], run.path("mesh_poisson.ply"))
            if "delaunay" in meshes and config.mesh_method != "delaunay":
                save(meshes["delaunay"], run.path("mesh_delaunay.ply"))
            if mesh_metrics.get("delaunay", {}).get("remeshed"):
                save(meshes["delaunay_as_built"], run.path("mesh_delaunay_as_built.ply"))
            if mesh_metrics.get("poisson", {}).get("remeshed"):
                save(meshes["poisson_raw"], run.path("mesh_poisson_raw.ply"))

            if truth is not None:
                metrics["accuracy"] = rep.accuracy_of_outputs(cloud, meshes, truth, config.unit)
            _summarise(run, metrics, config)
            rep.write_quality_pictures(
                run,
                cams[0],
                cloud,
                meshes,
                primary=config.mesh_method,
                angle_threshold_deg=config.angle_threshold_deg,
                render=config.render,
            )
        finally:
            run.add_metrics(metrics)  # also what a failed run measured
    info(f"stereo run written to {out}")
    return StereoResult(
        out, out / "report.html", out / "metrics.json", cams, cloud, primary, metrics
    )
