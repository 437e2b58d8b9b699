"""The calibration report: ``report.html`` and its pictures for a board or DLT calibration.

A report module only presents what the calibration computed (:mod:`meshwright.calib.mono`,
:mod:`meshwright.calib.stereo`, :mod:`meshwright.geometry.dlt_calibration`): per-view
reprojection RMS (a table and a bar chart with the median and the rejection limit), where the
detected corners lay in the image (the coverage map, with the cells of the coverage grid the
board reached shaded), the residual vectors (projected minus detected, arrows scaled up by a
stated factor), the residuals' scatter, the intrinsics with their standard deviations and
the summary (RMS, sigma0, rejected views and why, skipped images). The pictures are drawn by
:mod:`meshwright.report.calibration_pictures`; this module assembles the page.

The report folder follows :mod:`meshwright.report.run` (config.json, metrics.json,
report.html); the pictures are PNGs beside them:

- board calibration: ``view_rms.png``, ``coverage.png``, ``residual_vectors.png`` (all
  views), ``residual_vectors_worst.png`` (the worst view), ``residual_scatter.png``;
- stereo: ``pair_rms.png``, ``coverage_left.png`` / ``coverage_right.png``,
  ``residual_vectors_left.png`` / ``_right.png``, ``residual_scatter.png``;
- DLT: ``camera_rms.png`` and ``residuals_<camera>.png`` per camera (the first 12).
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.calib.mono import (
    COVERAGE_GRID,
    INTRINSIC_NAMES,
    CalibrationResult,
)
from meshwright.calib.selection import RejectedView
from meshwright.calib.stereo import StereoCalibrationResult
from meshwright.core.camera import DISTORTION_NAMES
from meshwright.report.calibration_pictures import (
    GREY,
    LEFT,
    RED,
    RIGHT,
    Colour,
    bar_chart_image,
    coverage_image,
    residual_scatter_image,
    residual_vectors_image,
    view_colours,
)
from meshwright.report.images import save_image
from meshwright.report.metrics import quantity
from meshwright.report.run import RunOutput, open_run

_MAX_DLT_FIGURES = 12


def _safe_name(name: str) -> str:
    text = re.sub(r"[^A-Za-z0-9._-]+", "_", str(name)).strip("._")
    return text or "camera"


def _save(run: RunOutput, name: str, image: np.ndarray, caption: str) -> Path:
    path = save_image(image, run.path(name))
    run.add_image(caption, path)
    return path


def intrinsics_table(result: CalibrationResult) -> dict[str, Any]:
    """fx, fy, cx, cy (px) and k1..k3 with their standard deviations as notes."""
    cam = result.camera
    values = {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy}
    values.update(zip(DISTORTION_NAMES, (float(v) for v in cam.dist), strict=True))
    fixed = set(result.fixed)
    table: dict[str, Any] = {}
    for name in INTRINSIC_NAMES:
        unit = "px" if name in ("fx", "fy", "cx", "cy") else ""
        std = float(result.std.get(name, float("nan")))
        if name in fixed:
            note = "held fixed"
        elif name == "fx" and "fix-aspect-ratio" in result.flags:
            note = f"± {std:.3g} {unit} (fx = fy x fixed aspect ratio)"
        else:
            note = f"± {std:.3g} {unit}".rstrip()
        table[name] = quantity(values[name], unit, note=note)
    return table


def _rejected_table(items: Sequence[RejectedView]) -> dict[str, str] | str:
    if not items:
        return "none"
    return {
        r.name: r.reason + (f" (RMS {r.rms:.3f} px)" if r.rms is not None else "") for r in items
    }


def _limit_lines(
    median: float, reject_factor: float | None, max_rms: float | None
) -> list[tuple[str, float, Colour, bool]]:
    lines: list[tuple[str, float, Colour, bool]] = [("median", median, GREY, True)]
    if reject_factor is not None:
        lines.append((f"limit {reject_factor:g} x median", reject_factor * median, RED, False))
    if max_rms is not None:
        lines.append(("max-rms", float(max_rms), RED, True))
    return lines


def _headline_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics without their per-view lists (those have their own tables)."""
    return {k: v for k, v in metrics.items() if k not in ("views", "rejected", "skipped")}


def _open(
    folder: str | os.PathLike[str],
    pipeline: str,
    title: str,
    config: Mapping[str, Any] | None,
    command: Sequence[str] | None,
    inputs: Mapping[str, Any] | None,
    warnings: Sequence[str],
) -> RunOutput:
    run = open_run(
        folder, pipeline=pipeline, config=dict(config or {}), command=command, title=title
    )
    for key, value in (inputs or {}).items():
        run.add_input(key, value)
    for text in warnings:
        run.add_warning(text)
    return run


def _mono_content(
    run: RunOutput,
    result: CalibrationResult,
    *,
    prefix: str = "",
    label: str = "",
    reject_factor: float | None = None,
    max_rms: float | None = None,
) -> None:
    """The figures and tables of one camera's calibration."""
    cam = result.camera
    size = (cam.width, cam.height)
    views = result.views
    names = [v.name for v in views]
    rms = [v.rms for v in views]
    rejected_rms = [r for r in result.rejected if r.rms is not None]
    labels = names + [f"{r.name} (rejected)" for r in rejected_rms]
    chart = bar_chart_image(
        labels,
        [("RMS", rms + [float(r.rms or 0.0) for r in rejected_rms], LEFT)],
        title=f"{label}reprojection RMS per view",
        lines=_limit_lines(float(np.median(rms)), reject_factor, max_rms),
        highlight=[False] * len(names) + [True] * len(rejected_rms),
    )
    _save(run, f"{prefix}view_rms.png", chart, f"{label}reprojection RMS per view (px)")
    points = [v.image_points for v in views]
    cells = result.coverage
    cover = coverage_image(
        size,
        points,
        title=f"{label}detected corners ({len(views)} views)",
        pattern=result.board.pattern if result.board.kind != "acircles" else None,
        cells=cells,
    )
    _save(
        run,
        f"{prefix}coverage.png",
        cover,
        f"{label}corner coverage: every detected corner over the image; shaded: the "
        f"{cells.mean():.0%} of the {COVERAGE_GRID[0]}x{COVERAGE_GRID[1]} cells the board "
        "reached (distortion is only known there)",
    )
    colours = view_colours(len(views))
    vectors, k = residual_vectors_image(
        size, points, [v.residuals for v in views], title=f"{label}residuals", colours=colours
    )
    _save(
        run,
        f"{prefix}residual_vectors.png",
        vectors,
        f"{label}residual vectors (projected minus detected) of all views, x{k:g}",
    )
    worst = int(np.argmax(rms))
    wv = views[worst]
    vectors, k = residual_vectors_image(
        size,
        [wv.image_points],
        [wv.residuals],
        title=f"{label}worst view {wv.name}",
        colours=[colours[worst]],
    )
    _save(
        run,
        f"{prefix}residual_vectors_worst.png",
        vectors,
        f"{label}residual vectors of the worst view, {wv.name} (RMS {wv.rms:.3f} px), x{k:g}",
    )
    scatter = residual_scatter_image(
        [v.residuals for v in views],
        title=f"{label}residuals dx, dy (px)",
        colours=colours,
        rms=result.rms,
    )
    _save(
        run,
        f"{prefix}residual_scatter.png",
        scatter,
        f"{label}residuals of all corners (dx, dy), one colour per view; circle: RMS",
    )
    run.add_section(f"{label}Intrinsics (± standard deviation)", intrinsics_table(result))
    run.add_section(
        f"{label}Per-view residuals",
        {
            v.name: quantity(
                v.rms,
                "px",
                note=f"max {v.max_error:.3f} px, {len(v.residuals)} corners, board at "
                f"{float(np.linalg.norm(v.pose.t)):.3f} m",
            )
            for v in views
        },
    )
    run.add_section(f"{label}Rejected views", _rejected_table(result.rejected))
    if result.skipped:
        run.add_section(f"{label}Skipped images (other size)", _rejected_table(result.skipped))


def write_calibration_report(
    result: CalibrationResult,
    folder: str | os.PathLike[str],
    *,
    config: Mapping[str, Any] | None = None,
    command: Sequence[str] | None = None,
    inputs: Mapping[str, Any] | None = None,
    warnings: Sequence[str] = (),
    reject_factor: float | None = None,
    max_rms: float | None = None,
) -> Path:
    """Write the report of a single-camera board calibration into ``folder``.

    Args:
        result: the calibration.
        folder: the report folder (created; config.json, metrics.json, report.html, PNGs).
        config: the options the calibration ran with.
        command: the command line.
        inputs: lines of the report's input table (images, cameras file, ...).
        warnings: warnings of the run (skipped images, ...).
        reject_factor, max_rms: the rejection limits used (drawn in the RMS chart).

    Returns:
        the path of ``report.html``.
    """
    run = _open(
        folder,
        "calibrate chessboard",
        "Camera calibration (Zhang's method)",
        config,
        command,
        inputs,
        warnings,
    )
    cam = result.camera
    run.add_summary("reprojection RMS", result.rms, unit="px")
    run.add_summary("sigma0", result.sigma0, unit="px")
    run.add_summary("views used", len(result.views))
    run.add_summary("views rejected", len(result.rejected))
    if result.skipped:
        run.add_summary("images skipped (other size)", len(result.skipped))
    run.add_summary("board coverage", round(100.0 * float(result.coverage.mean()), 1), unit="%")
    run.add_summary("image size", f"{cam.width}x{cam.height} px")
    for name in ("fx", "fy", "cx", "cy"):
        run.add_summary(name, getattr(cam, name), unit="px")
    _mono_content(run, result, reject_factor=reject_factor, max_rms=max_rms)
    run.add_metrics({"calibration": _headline_metrics(result.metrics())})
    return run.finish()


def write_stereo_calibration_report(
    result: StereoCalibrationResult,
    folder: str | os.PathLike[str],
    *,
    config: Mapping[str, Any] | None = None,
    command: Sequence[str] | None = None,
    inputs: Mapping[str, Any] | None = None,
    warnings: Sequence[str] = (),
    reject_factor: float | None = None,
    max_rms: float | None = None,
) -> Path:
    """Write the report of a stereo rig calibration into ``folder`` (see
    :func:`write_calibration_report` for the arguments).

    Returns:
        the path of ``report.html``.
    """
    run = _open(
        folder, "calibrate stereo", "Stereo rig calibration", config, command, inputs, warnings
    )
    cam_l, cam_r = result.left_camera, result.right_camera
    run.add_summary("stereo reprojection RMS", result.rms, unit="px")
    run.add_summary("sigma0", result.sigma0, unit="px")
    run.add_summary("baseline", result.baseline, unit="m")
    run.add_summary("baseline std", result.baseline_std, unit="m")
    run.add_summary("baseline in squares", result.baseline_squares)
    run.add_summary("rotation between the cameras", result.rotation_angle, unit="deg")
    run.add_summary("pairs used", len(result.pairs))
    run.add_summary("pairs rejected", len(result.rejected))
    if result.skipped:
        run.add_summary("pairs skipped (other size)", len(result.skipped))
    run.add_summary("left RMS (single camera)", result.left.rms, unit="px")
    run.add_summary("right RMS (single camera)", result.right.rms, unit="px")
    pairs = result.pairs
    rejected_rms = [r for r in result.rejected if r.rms is not None]
    labels = [p.name for p in pairs] + [f"{r.name} (rejected)" for r in rejected_rms]
    nan = [float("nan")] * len(rejected_rms)
    chart = bar_chart_image(
        labels,
        [
            ("left", [p.rms_left for p in pairs] + nan, LEFT),
            ("right", [p.rms_right for p in pairs] + nan, RIGHT),
            *(
                [
                    (
                        "both (rejected)",
                        [float("nan")] * len(pairs) + [float(r.rms or 0) for r in rejected_rms],
                        RED,
                    )
                ]
                if rejected_rms
                else []
            ),
        ],
        title="stereo reprojection RMS per pair",
        lines=_limit_lines(float(np.median(result.per_pair_rms)), reject_factor, max_rms),
        highlight=[False] * len(pairs) + [True] * len(rejected_rms),
    )
    _save(run, "pair_rms.png", chart, "stereo reprojection RMS per pair and camera (px)")
    colours = view_colours(len(pairs))
    pattern = result.board.pattern if result.board.kind != "acircles" else None
    scatter_sets = []
    for side, cam, mono in (("left", cam_l, result.left), ("right", cam_r, result.right)):
        size = (cam.width, cam.height)
        points = result.image_points(side)
        residuals = [p.residuals_left if side == "left" else p.residuals_right for p in pairs]
        cells = result.coverage(side)
        cover = coverage_image(
            size, points, title=f"{side} camera: detected corners", pattern=pattern, cells=cells
        )
        _save(
            run,
            f"coverage_{side}.png",
            cover,
            f"{side} camera: corners of the used pairs over the image; shaded: the "
            f"{cells.mean():.0%} of the {COVERAGE_GRID[0]}x{COVERAGE_GRID[1]} cells reached",
        )
        vectors, k = residual_vectors_image(
            size, points, residuals, title=f"{side} camera: stereo residuals", colours=colours
        )
        _save(
            run,
            f"residual_vectors_{side}.png",
            vectors,
            f"{side} camera: residual vectors of the stereo fit (projected minus detected), x{k:g}",
        )
        scatter_sets.append(np.concatenate([np.asarray(r).reshape(-1, 2) for r in residuals]))
        run.add_section(
            f"{side} camera: intrinsics (± standard deviation of its own calibration)",
            _stereo_intrinsics(cam, mono, result.refine_intrinsics),
        )
    scatter = residual_scatter_image(
        scatter_sets,
        title="stereo residuals dx, dy (px)",
        colours=[LEFT, RIGHT],
        names=["left", "right"],
        rms=result.rms,
    )
    _save(run, "residual_scatter.png", scatter, "stereo residuals (dx, dy) of both cameras")
    rvec = result.rotation_vector
    run.add_section(
        "Rig: left to right camera (x_r = R x_l + T)",
        {
            "baseline": quantity(result.baseline, "m", note=f"± {result.baseline_std:.3g} m"),
            **{
                f"T{a}": quantity(
                    float(result.T[i]), "m", note=f"± {result.translation_std[i]:.3g} m"
                )
                for i, a in enumerate("xyz")
            },
            **{
                f"rotation vector {a}": quantity(
                    float(rvec[i]), "rad", note=f"± {result.rotation_std[i]:.3g} rad"
                )
                for i, a in enumerate("xyz")
            },
            "rotation angle": quantity(result.rotation_angle, "deg"),
        },
    )
    run.add_section(
        "Per-pair residuals",
        {
            p.name: quantity(
                p.rms, "px", note=f"left {p.rms_left:.3f} px, right {p.rms_right:.3f} px"
            )
            for p in pairs
        },
    )
    run.add_section("Rejected pairs", _rejected_table(result.rejected))
    if result.skipped:
        run.add_section("Skipped pairs (other image size)", _rejected_table(result.skipped))
    if result.renumbered:
        run.add_note(
            "right images renumbered to match the left numbering (board turned by about "
            f"90 deg): {', '.join(result.renumbered)}"
        )
    metrics = result.metrics()
    run.add_metrics(
        {
            "left": _headline_metrics(metrics["left"]),
            "right": _headline_metrics(metrics["right"]),
            "stereo": {
                k: v
                for k, v in metrics["stereo"].items()
                if k not in ("pairs", "R", "rejected", "skipped")
            },
        }
    )
    return run.finish()


def _stereo_intrinsics(cam: Any, mono: CalibrationResult, refined: bool) -> dict[str, Any]:
    table = intrinsics_table(mono)
    if not refined:
        return table
    values = {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy}
    values.update(zip(DISTORTION_NAMES, (float(v) for v in cam.dist), strict=True))
    out = {}
    for name, q in table.items():
        note = f"{q.get('note', '')}; refined in the stereo fit from {q['value']:.6g}"
        out[name] = quantity(values[name], q["unit"], note=note.strip("; "))
    return out


def write_dlt_report(
    result: Any,
    observations: Any,
    folder: str | os.PathLike[str],
    *,
    unit: str | None = None,
    config: Mapping[str, Any] | None = None,
    command: Sequence[str] | None = None,
    inputs: Mapping[str, Any] | None = None,
    warnings: Sequence[str] = (),
) -> Path:
    """Write the report of a DLT calibration from control points into ``folder``.

    Args:
        result: the :class:`meshwright.geometry.dlt_calibration.DLTResult`.
        observations: the :class:`meshwright.core.observations.Observations` it used (the
            measured image points the residuals refer to).
        folder: the report folder.
        unit: the control points' length unit.
        config, command, inputs, warnings: see :func:`write_calibration_report`.

    Returns:
        the path of ``report.html``.
    """
    run = _open(
        folder,
        "calibrate dlt",
        "Camera calibration from control points (DLT)",
        config,
        command,
        inputs,
        warnings,
    )
    u = unit or ""
    cams = result.cameras
    run.add_summary("reprojection RMS", result.rms, unit="px")
    run.add_summary("images", len(cams))
    run.add_summary("control points", len(result.points))
    if result.iterations:
        run.add_summary("iterations (points re-intersected)", result.iterations)
        run.add_summary("converged", bool(result.converged))
    chart = bar_chart_image(
        [c.name for c in cams],
        [
            ("refined", [float(c.rms) for c in cams], LEFT),
            ("linear DLT", [float(c.rms_linear) for c in cams], GREY),
        ],
        title="reprojection RMS per image",
        lines=[("median", float(np.median([c.rms for c in cams])), GREY, True)],
    )
    _save(run, "camera_rms.png", chart, "reprojection RMS per image (px), refined and linear")
    for c in cams[:_MAX_DLT_FIGURES]:
        cam = c.camera
        index, uv = observations.for_camera(c.name)
        by_name = {observations.point_names[i]: p for i, p in zip(index, uv, strict=True)}
        points = np.array([by_name.get(n, (np.nan, np.nan)) for n in c.point_names], np.float64)
        img, k = residual_vectors_image(
            (cam.width, cam.height),
            [points.reshape(-1, 2)],
            [np.asarray(c.residuals)],
            title=f"{c.name}: control points",
            colours=[LEFT],
            mark_points=True,
        )
        _save(
            run,
            f"residuals_{_safe_name(c.name)}.png",
            img,
            f"{c.name}: measured control points and residual vectors (projected minus "
            f"measured), x{k:g}; RMS {c.rms:.3f} px",
        )
    if len(cams) > _MAX_DLT_FIGURES:
        run.add_note(f"residual pictures are drawn for the first {_MAX_DLT_FIGURES} images only")
    table: dict[str, Any] = {}
    for c in cams:
        std = c.std
        entry: dict[str, Any] = {
            "rms": quantity(c.rms, "px"),
            "rms_linear": quantity(c.rms_linear, "px"),
            "points": len(c.point_names),
        }
        for name in ("fx", "fy", "cx", "cy"):
            note = f"± {std[name]:.3g} px" if name in std else None
            entry[name] = quantity(getattr(c.camera, name), "px", note=note)
        refined = c.covariance is not None
        for name, value in zip(DISTORTION_NAMES, c.camera.dist, strict=True):
            note = f"± {std[name]:.3g}" if name in std else ("held fixed" if refined else None)
            entry[name] = quantity(float(value), "", note=note)
        entry["skew_linear"] = quantity(c.skew, "px")
        entry["center"] = quantity(c.camera.center.tolist(), u)
        table[c.name] = entry
    run.add_section("Cameras (± standard deviation)", table)
    run.add_section(
        "Worst control points",
        {name: quantity(r, "px") for name, r in result.worst_points(10)},
    )
    if result.ignored_points:
        run.add_note(
            f"{len(result.ignored_points)} observed points are not control points and were "
            f"left out: {', '.join(result.ignored_points[:10])}"
        )
    run.add_metrics(
        {
            "dlt": {
                "rms": quantity(result.rms, "px"),
                "n_cameras": len(cams),
                "n_points": len(result.points),
                "iterations": result.iterations,
                "converged": bool(result.converged),
            }
        }
    )
    return run.finish()
