"""The stereo pipeline's measuring half (helpers of :mod:`.stereo`): ground truth, meshes and
their quality report, figures.

- :class:`StereoGroundTruth` / :func:`read_stereo_ground_truth`: the ``ground_truth.json`` of a
  synthetic capture (:mod:`meshwright.synth.stereo_dataset`): the true cameras, the true face
  mask of every image and the true surface, moved into the frame of the first camera (the
  frame the pipeline's clouds and meshes are in).
- :func:`accuracy_metrics`: distances of points to the true surface
  (:func:`meshwright.evaluate.point_to_mesh_distances`), in the scene unit and in mm.
- :func:`min_angle_histogram_image`: the histogram of the per-triangle minimum angle with the
  eq. 14 threshold marked, drawn with Pillow (a bar chart is a few rectangles; no plotting
  library is a dependency).
- :func:`mask_overlay_image`: an image with the outlines of several masks in colours.
- :func:`build_meshes` / :func:`quality_checked`: seed 003 j (2.5D Delaunay after the
  resolution sieve, long-edge filter; Poisson beside it) and its section C quality report
  (eq. 14), with isotropic remeshing when the reliability is below the target.

Hand-written: the drawing (Pillow primitives) and the JSON record reading.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from PIL import Image, ImageDraw

from meshwright.core.camera import Camera
from meshwright.core.errors import FormatError, MeshwrightError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.evaluate.distances import distance_statistics, point_to_mesh_distances
from meshwright.io._images import read_texture
from meshwright.report.metrics import quantity
from meshwright.report.run import RunOutput
from meshwright.surface.quality import corner_angles
from meshwright.synth.stereo_dataset import GROUND_TRUTH_FORMAT, scene_from_ground_truth

#: RGB colours of the outlines and bars of the pictures, in order
OVERLAY_COLOURS = ((255, 60, 60), (60, 200, 60), (60, 120, 255), (255, 200, 0))


@dataclass(frozen=True, eq=False)
class StereoGroundTruth:
    """The truth behind a synthetic capture.

    Attributes:
        path: the ``ground_truth.json`` file.
        cameras: the true cameras (world poses), in camera order.
        masks: (h, w) bool true foreground (face) mask per camera image.
        surface: the true scene surface in the frame of the first camera, unit ``unit``.
        unit: length unit of the scene ("m").
    """

    path: Path
    cameras: tuple[Camera, ...]
    masks: tuple[np.ndarray, ...]
    surface: Mesh
    unit: str

    def relative_pose(self, k: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        """True ``(R, T)`` from camera ``k``'s frame to camera ``j``'s: ``x_j = R x_k + T``."""
        a, b = self.cameras[k], self.cameras[j]
        R = b.R @ a.R.T
        return R, b.t - R @ a.t


def read_stereo_ground_truth(path: str | os.PathLike[str]) -> StereoGroundTruth:
    """Read a ``ground_truth.json`` written by :func:`write_stereo_dataset`.

    Args:
        path: the file; mask paths in it are relative to its folder.

    Returns:
        StereoGroundTruth (surface in the first camera's frame).

    Raises:
        FormatError: missing or malformed file, or a mask image that cannot be read.
    """
    source = Path(path)
    try:
        record = json.loads(source.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FormatError(
            f"cannot read the ground truth: {exc.strerror or exc}", path=source
        ) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"is not a JSON ground truth: {exc}", path=source) from None
    if not isinstance(record, dict) or record.get("format") != GROUND_TRUTH_FORMAT:
        raise FormatError(
            f"is not a stereo data set ground truth (format {GROUND_TRUTH_FORMAT!r} expected)",
            path=source,
        )
    try:
        cameras = tuple(Camera.from_dict(c) for c in record["cameras"])
        scene = scene_from_ground_truth(record)
        mask_names = [str(m) for m in record["masks"]]
        unit = str(record.get("unit", "m"))
    except (KeyError, TypeError) as exc:
        raise FormatError(f"ground truth lacks or mangles a field: {exc}", path=source) from None
    except ValidationError as exc:
        raise FormatError(f"ground truth is malformed: {exc}", path=source) from None
    if len(mask_names) != len(cameras):
        raise FormatError(
            f"ground truth has {len(mask_names)} masks for {len(cameras)} cameras", path=source
        )
    masks = tuple(read_texture(source.parent / name)[:, :, 0] > 127 for name in mask_names)
    cam0 = cameras[0]
    surface = scene.mesh()
    surface = surface.replace(vertices=surface.vertices @ cam0.R.T + cam0.t, vertex_normals=None)
    return StereoGroundTruth(source, cameras, masks, surface, unit)


def accuracy_metrics(points: Any, truth: Mesh, *, unit: str) -> dict[str, Any]:
    """Distances of (n, 3) float64 points (``unit``) to the true surface.

    Returns:
        ``count``, ``rms``, ``mean``, ``median``, ``p95``, ``max`` as quantities in ``unit``,
        plus ``rms_mm`` when ``unit`` is a metric length (m, cm, mm).
    """
    d = point_to_mesh_distances(points, truth)
    stats = distance_statistics(d)
    out: dict[str, Any] = {"count": int(stats["count"])}
    for key in ("rms", "mean", "median", "p95", "max"):
        out[key] = quantity(stats[key], unit)
    factor = {"m": 1000.0, "cm": 10.0, "mm": 1.0}.get(unit)
    if factor is not None:
        out["rms_mm"] = quantity(stats["rms"] * factor, "mm")
        out["median_mm"] = quantity(stats["median"] * factor, "mm")
    return out


def min_angle_histogram_image(
    meshes: Mapping[str, Mesh],
    *,
    angle_threshold_deg: float = 30.0,
    bin_deg: float = 2.0,
    width: int = 640,
    height: int = 320,
) -> np.ndarray:
    """A histogram of the per-triangle minimum angle of one or more meshes (seed 003 eq. 14).

    Args:
        meshes: name -> mesh (at least one face each); drawn as outlined bars, one colour each.
        angle_threshold_deg: the eq. 14 threshold, drawn as a vertical line, degrees.
        bin_deg: bin width, degrees (the angles lie in [0, 60]).
        width, height: picture size, px.

    Returns:
        (height, width, 3) uint8 RGB picture: share of triangles (%) per bin.
    """
    if not meshes:
        raise ValidationError("`meshes` is empty: nothing to draw")
    edges = np.arange(0.0, 60.0 + bin_deg, bin_deg)
    shares = {}
    for name, mesh in meshes.items():
        if mesh.n_faces == 0:
            raise ValidationError(f"mesh {name!r} has no faces")
        angles = np.degrees(corner_angles(mesh.vertices, mesh.faces).min(axis=1))
        counts, _ = np.histogram(np.clip(angles, 0.0, 60.0), bins=edges)
        shares[name] = 100.0 * counts / max(1, mesh.n_faces)
    top = max(float(max(s.max() for s in shares.values())), 1.0)
    picture = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(picture)
    x0, x1, y0, y1 = 48, width - 12, 12, height - 36
    draw.rectangle((x0, y0, x1, y1), outline=(0, 0, 0))

    def px(angle: float) -> float:
        return x0 + (x1 - x0) * angle / 60.0

    for k, (name, share) in enumerate(shares.items()):
        colour = OVERLAY_COLOURS[k % len(OVERLAY_COLOURS)]
        for i, s in enumerate(share):
            if s <= 0:
                continue
            top_y = y1 - (y1 - y0) * s / top
            draw.rectangle((px(edges[i]) + 1, top_y, px(edges[i + 1]) - 1, y1), outline=colour)
        draw.text((x0 + 8, y0 + 6 + 14 * k), name, fill=colour)
    tx = px(float(angle_threshold_deg))
    draw.line((tx, y0, tx, y1), fill=(0, 0, 0), width=2)
    draw.text((tx + 4, y0 + 4), f"{angle_threshold_deg:g} deg", fill=(0, 0, 0))
    for a in range(0, 61, 10):
        draw.text((px(a) - 6, y1 + 4), f"{a}", fill=(0, 0, 0))
    draw.text((x0, y1 + 18), "minimum triangle angle (deg)", fill=(0, 0, 0))
    draw.text((4, y0), f"{top:.0f}%", fill=(0, 0, 0))
    draw.text((4, y1 - 10), "0%", fill=(0, 0, 0))
    return np.asarray(picture, dtype=np.uint8)


def mask_overlay_image(image: Any, masks: Mapping[str, np.ndarray]) -> np.ndarray:
    """The image with the outline of each (h, w) bool mask drawn in its own colour.

    Args:
        image: (h, w) or (h, w, 3) uint8 RGB.
        masks: name -> (h, w) bool mask; colours follow :data:`OVERLAY_COLOURS` in order.

    Returns:
        (h, w, 3) uint8 RGB picture with the names written in the top-left corner.
    """
    img = np.asarray(image)
    rgb = img if img.ndim == 3 else np.repeat(img[:, :, None], 3, axis=2)
    out = np.ascontiguousarray(rgb.copy())
    kernel = np.ones((3, 3), np.uint8)
    for k, mask in enumerate(masks.values()):
        m = np.asarray(mask, dtype=np.uint8)
        outline = (m - cv2.erode(m, kernel)) > 0
        outline = cv2.dilate(outline.astype(np.uint8), kernel) > 0
        out[outline] = OVERLAY_COLOURS[k % len(OVERLAY_COLOURS)]
    picture = Image.fromarray(out)
    draw = ImageDraw.Draw(picture)
    for k, name in enumerate(masks):
        draw.text((6, 6 + 14 * k), name, fill=OVERLAY_COLOURS[k % len(OVERLAY_COLOURS)])
    return np.asarray(picture, dtype=np.uint8)


def view_camera(camera: Camera, *, scale: float = 2.0) -> Camera:
    """A distortion-free copy of ``camera`` at the identity pose, ``scale`` times larger: the
    first camera's view of clouds and meshes in its own frame, for report renders."""
    return camera.replace(dist=np.zeros(5), R=np.eye(3), t=np.zeros(3)).scaled(scale)


def format_seconds(seconds: float) -> dict[str, Any]:
    """A duration as a quantity in seconds, rounded to milliseconds."""
    if not math.isfinite(seconds):
        raise ValidationError(f"duration must be finite, got {seconds}")
    return quantity(round(float(seconds), 3), "s")


def describe_failure(exc: MeshwrightError) -> dict[str, str]:
    """A metrics entry for a step that failed without stopping the run."""
    return {"failed": f"{type(exc).__name__}: {exc}"}


# -- measures ---------------------------------------------------------------------------------
def grey_statistics(image: np.ndarray) -> dict[str, float]:
    """Mean and standard deviation of an (h, w[, 3]) uint8 image's grey values (eq. 4-5),
    digital numbers."""
    g = image.mean(axis=2) if image.ndim == 3 else image.astype(np.float64)
    return {"mean": float(g.mean()), "std": float(g.std())}


def distortion_shift(camera: Camera) -> float:
    """Largest shift, px, that removing ``camera``'s lens distortion makes on the image border
    (seed 003 b found it small for its lens)."""
    w, h = camera.width, camera.height
    u = np.linspace(0, w - 1, 33)
    v = np.linspace(0, h - 1, 25)
    border = np.concatenate(
        [
            np.column_stack([u, np.zeros_like(u)]),
            np.column_stack([u, np.full_like(u, h - 1)]),
            np.column_stack([np.zeros_like(v), v]),
            np.column_stack([np.full_like(v, w - 1), v]),
        ]
    )
    ideal = camera.undistort_points(border)
    ok = np.isfinite(ideal).all(axis=1)
    return float(np.linalg.norm(ideal[ok] - border[ok], axis=1).max()) if ok.any() else 0.0


def point_spacing(cloud: Any, *, sample: int = 5000) -> float:
    """Median nearest-neighbour distance of (a seeded sample of) a PointCloud, its unit."""
    from scipy.spatial import cKDTree

    pts = cloud.points
    if len(pts) < 2:
        raise ValidationError("a point spacing needs at least 2 points")
    idx = np.random.default_rng(0).choice(len(pts), size=min(sample, len(pts)), replace=False)
    d, _ = cKDTree(pts).query(pts[idx], k=2)
    return float(np.median(d[:, 1]))


def calibration_against_truth(
    cameras: Sequence[Camera], truth: StereoGroundTruth, unit: str
) -> dict[str, Any]:
    """Per pair (k, k + 1): baseline error (``unit``), relative rotation error (deg) and the
    left camera's focal length error (px) of the calibrated rig against the true one."""
    out: dict[str, Any] = {}
    for k in range(len(cameras) - 1):
        R_t, T_t = truth.relative_pose(k, k + 1)
        R_e = cameras[k + 1].R @ cameras[k].R.T
        T_e = cameras[k + 1].t - R_e @ cameras[k].t
        cos = np.clip((np.trace(R_e @ R_t.T) - 1.0) / 2.0, -1.0, 1.0)
        out[f"pair{k}"] = {
            "baseline_error": quantity(float(np.linalg.norm(T_e) - np.linalg.norm(T_t)), unit),
            "rotation_error": quantity(math.degrees(math.acos(cos)), "deg"),
            "fx_error_left": quantity(cameras[k].fx - truth.cameras[k].fx, "px"),
        }
    return out


# -- pictures and files of one pair -----------------------------------------------------------
def write_disparities(
    run: RunOutput, name: str, disparity: np.ndarray, checked: np.ndarray, *, refine: str
) -> None:
    """Write a pair's refined and checked disparities (float32 PFM, +inf = invalid) and their
    colour pictures (one colour scale), and add the pictures to the report.

    Args:
        run: the run folder.
        name: pair name (``pair0``).
        disparity: (h, w) float32 refined left-view disparity, px, NaN = none.
        checked: (h, w) float32 SGBM disparity after the reliability tests, px, NaN = rejected.
        refine: the refinement method's name, for the caption.
    """
    from meshwright.io.pfm import write_disparity_pfm
    from meshwright.report.images import render_disparity, save_image

    write_disparity_pfm(run.path(f"disparity/{name}.pfm"), disparity)
    write_disparity_pfm(run.path(f"disparity/{name}_checked.pfm"), checked)
    finite = disparity[np.isfinite(disparity)]
    lo, hi = np.percentile(finite, [1, 99]) if finite.size else (0.0, 1.0)
    for suffix, d, caption in (
        ("_checked", checked, "SGBM after the reliability tests (grey = rejected)"),
        ("", disparity, f"after refinement ({refine})"),
    ):
        png = run.path(f"disparity/{name}{suffix}.png")
        picture = render_disparity(np.nan_to_num(d, nan=-1.0), value_range=(lo, max(hi, lo + 1)))
        save_image(picture, png)
        run.add_image(f"{name}: disparity {caption}", png)


def write_masks(
    run: RunOutput,
    name: str,
    image: np.ndarray,
    masks: Mapping[str, np.ndarray],
    truth: np.ndarray | None,
) -> dict[str, Any]:
    """Write a pair's masks (PNG, 255 = foreground) and their overlay picture; score them.

    Args:
        run: the run folder.
        name: pair name.
        image: (h, w, 3) uint8 rectified left image.
        masks: method -> (h, w) bool foreground mask.
        truth: (h, w) bool true foreground in the rectified left image, or None.

    Returns:
        per method: ``area`` (% of the image) and, with ``truth``, ``iou``, ``precision``,
        ``recall`` (:func:`meshwright.stereo.masks.mask_scores`).
    """
    from meshwright.report.images import save_image
    from meshwright.stereo.masks import mask_scores

    scores: dict[str, Any] = {}
    for method, m in masks.items():
        scores[method] = {"area": quantity(100.0 * float(m.mean()), "%")}
        if truth is not None:
            scores[method].update(mask_scores(m, truth).as_dict())
        save_image(m.astype(np.uint8) * 255, run.path(f"masks/{name}_{method}.png"))
    drawn = dict(masks) if truth is None else {"truth": truth, **masks}
    overlay = run.path(f"masks/{name}_overlay.png")
    save_image(mask_overlay_image(image, drawn), overlay)
    run.add_image(f"{name}: background mask outlines ({', '.join(drawn)})", overlay)
    return scores


# -- the whole run ----------------------------------------------------------------------------
def accuracy_of_outputs(
    cloud: Any, meshes: Mapping[str, Mesh], truth: StereoGroundTruth, unit: str
) -> dict[str, Any]:
    """:func:`accuracy_metrics` of the merged cloud's points and every mesh's vertices, in
    ``unit`` (the true surface is scaled from the ground truth's unit when they differ)."""
    factors = {"m": 1.0, "cm": 100.0, "mm": 1000.0}
    surface = truth.surface
    if unit != truth.unit:
        if unit not in factors or truth.unit not in factors:
            raise ValidationError(
                f"cannot compare a run in {unit!r} with a ground truth in {truth.unit!r}"
            )
        scale = factors[unit] / factors[truth.unit]
        surface = surface.replace(vertices=surface.vertices * scale)
    out = {"merged_cloud": accuracy_metrics(cloud.points, surface, unit=unit)}
    for name, mesh in meshes.items():
        out[f"mesh_{name}"] = accuracy_metrics(mesh.vertices, surface, unit=unit)
    return out


#: render view of clouds and meshes in a camera frame (y down): from the side and above
OBLIQUE_VIEW = "az=200,el=35"


def write_quality_pictures(
    run: RunOutput,
    camera: Camera,
    cloud: Any,
    meshes: Mapping[str, Mesh],
    *,
    primary: str,
    angle_threshold_deg: float,
    render: bool = True,
) -> None:
    """The minimum-angle histogram of the meshes and, with ``render``, pictures of the merged
    cloud (from ``camera``, the first camera, and obliquely) and of each final mesh."""
    from meshwright.report.images import save_image

    hist = run.path("quality_min_angle.png")
    shown = {n: meshes[n] for n in ("delaunay_as_built", "delaunay", "poisson") if n in meshes}
    picture = min_angle_histogram_image(shown, angle_threshold_deg=angle_threshold_deg)
    run.add_image(
        "minimum triangle angle per mesh (reliability threshold marked)", save_image(picture, hist)
    )
    if not render:
        return
    run.render("merged cloud seen from camera 0", cloud, "cloud.png", camera=view_camera(camera))
    run.render("merged cloud, oblique", cloud, "cloud_oblique.png", view=OBLIQUE_VIEW, up="-y")
    for name in ("delaunay", "poisson"):
        if name in meshes:
            file = "mesh.png" if name == primary else f"mesh_{name}.png"
            run.render(f"mesh ({name})", meshes[name], file, view=OBLIQUE_VIEW, up="-y")


def drop_non_manifold_faces(mesh: Any, entry: dict[str, Any]) -> Any:
    """Drop the faces on edges shared by more than two faces (remeshing needs a manifold)."""
    from meshwright.surface.topology import non_manifold_edges
    from meshwright.surface.triangle_filters import keep_faces

    bad = np.asarray(non_manifold_edges(mesh.faces)).reshape(-1, 2)
    entry["non_manifold_faces_removed"] = 0
    if len(bad) == 0:
        return mesh
    f = mesh.faces
    n = np.int64(max(mesh.n_vertices, 1))
    corners = np.stack([f, np.roll(f, -1, axis=1)], axis=2)  # (m, 3, 2) the faces' edges
    face_keys = corners.min(axis=2) * n + corners.max(axis=2)
    hit = np.asarray(np.isin(face_keys, bad.min(axis=1) * n + bad.max(axis=1)).any(axis=1))
    entry["non_manifold_faces_removed"] = int(hit.sum())
    return keep_faces(mesh, ~hit)


def quality_checked(
    mesh: Any,
    name: str,
    config: Any,
    spacing: float,
    entry: dict[str, Any],
    warnings: list[str],
) -> Any:
    """The quality report of a mesh (eq. 14 and seed 003 Table II, into ``entry``), after
    isotropic remeshing when its reliability is below ``config.min_reliability`` (said in
    ``warnings``). Faces on non-manifold edges are dropped first (the remesher needs a
    manifold). ``config`` is the pipeline's StereoConfig; ``spacing`` the cloud's point
    spacing (the remeshing's default edge is twice it).

    Returns:
        the mesh to use: remeshed, or the input without its non-manifold faces.
    """
    from meshwright.surface.quality import mesh_quality
    from meshwright.surface.remesh import isotropic_remesh

    threshold = math.radians(config.angle_threshold_deg)
    mesh = drop_non_manifold_faces(mesh, entry)
    before = mesh_quality(mesh, angle_threshold=threshold).reliability
    entry["reliability_before_remesh"] = before
    entry["remeshed"] = False
    final = mesh
    if before < config.min_reliability:
        rm = isotropic_remesh(
            mesh,
            target_edge=2.0 * spacing
            if config.remesh_edge == "auto"
            else float(config.remesh_edge),
            iterations=config.remesh_iterations,
            angle_threshold=threshold,
            feature_angle_deg=config.remesh_feature_deg,
        )
        final = rm.mesh.replace(unit=config.unit)
        entry["remeshed"] = True
        entry["remesh"] = rm.to_metrics()
        warnings.append(
            f"{name} mesh reliability {before:.3f} < {config.min_reliability}: remeshed "
            f"isotropically (pymeshlab) to {rm.reliability_after:.3f}"
        )
    q = mesh_quality(final, angle_threshold=threshold)
    entry["reliability"] = q.reliability
    entry["faces"] = final.n_faces
    entry["quality"] = q.to_metrics()
    return final


def build_meshes(
    cloud: Any, config: Any, spacing: float
) -> tuple[dict[str, Any], dict[str, Any], list[str]]:
    """Delaunay 2.5D over camera 0's view plane (seed j: resolution sieve, long-edge filter,
    remeshing below the reliability target) and screened Poisson beside it.

    Args:
        cloud: the merged PointCloud in camera 0's frame (z along its optical axis).
        config: the pipeline's StereoConfig (mesh method, sieve, long-edge filter, remeshing,
            Poisson depth).
        spacing: the cloud's point spacing, its unit ("auto" settings scale with it).

    Returns:
        (meshes by name: ``delaunay_as_built``, ``delaunay``, ``poisson`` as built, metrics,
        warnings).
    """
    from meshwright.cloud.downsample import grid_downsample
    from meshwright.surface.delaunay import delaunay_25d
    from meshwright.surface.poisson import poisson_mesh

    meshes: dict[str, Any] = {}
    metrics: dict[str, Any] = {}
    warnings: list[str] = []
    want = {config.mesh_method} | ({"delaunay", "poisson"} if config.poisson_beside else set())
    if "delaunay" in want:
        sieved = cloud
        cell = spacing
        if config.grid_resolution != "none":
            cell = (
                1.5 * spacing if config.grid_resolution == "auto" else float(config.grid_resolution)
            )
            sieved, _ = grid_downsample(cloud, cell, axes="xy")
        max_edge = (
            None
            if config.max_edge == "none"
            else (8.0 * cell if config.max_edge == "auto" else float(config.max_edge))
        )
        mesh = delaunay_25d(sieved, plane=((0.0, 0.0, 0.0), (0.0, 0.0, -1.0)), max_edge=max_edge)
        mesh = mesh.replace(unit=config.unit)
        entry: dict[str, Any] = {
            "grid_resolution": quantity(cell, config.unit),
            "max_edge": None if max_edge is None else quantity(max_edge, config.unit),
            "points": len(sieved),
            "removed_long_edges": int(mesh.meta.get("removed_max_edge", 0)),
        }
        meshes["delaunay_as_built"] = mesh
        final = quality_checked(mesh, "Delaunay", config, spacing, entry, warnings)
        meshes["delaunay"] = final
        metrics["delaunay"] = entry
    if "poisson" in want:
        mesh, pinfo = poisson_mesh(cloud, depth=config.poisson_depth, viewpoint=(0.0, 0.0, 0.0))
        mesh = mesh.replace(unit=config.unit, vertex_attributes={})
        entry = {
            "depth": config.poisson_depth,
            "voxel_size": quantity(pinfo.voxel_size, config.unit),
        }
        meshes["poisson_raw"] = mesh
        mesh = quality_checked(mesh, "Poisson", config, spacing, entry, warnings)
        metrics["poisson"] = entry
        meshes["poisson"] = mesh
    return meshes, metrics, warnings
