"""The texture run's report: DLT residuals per photo, radiometric gains, coverage, and the
textured model re-rendered from each photo's camera beside the photo and their difference.

It presents what :func:`meshwright.pipelines.texture.run_texture` computed; the only thing it
computes itself is the photo-consistency of each view (PSNR of the re-rendered model against
the photo, over the pixels where the model is seen), which is a measurement for the report.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.mesh import Mesh
from meshwright.pipelines.texture_inputs import Photos
from meshwright.report.metrics import quantity
from meshwright.report.run import RunOutput


def dlt_metrics(dlt: Any) -> dict[str, Any]:
    """Per-photo DLT residuals (RMS, linear RMS, points, worst point), pixels."""
    out: dict[str, Any] = {"rms": quantity(dlt.rms, "px")}
    for cam in dlt.cameras:
        res = np.linalg.norm(np.asarray(cam.residuals), axis=1)
        worst = int(np.argmax(res)) if len(res) else -1
        out[cam.name] = {
            "rms": quantity(cam.rms, "px"),
            "rms_linear": quantity(cam.rms_linear, "px"),
            "points": len(cam.point_names),
            "worst_point": cam.point_names[worst] if worst >= 0 else None,
            "worst_residual": quantity(float(res[worst]) if worst >= 0 else float("nan"), "px"),
        }
    return out


def add_dlt_section(run: RunOutput, dlt: Any) -> None:
    """A table of each photo's DLT residuals."""
    rows = {
        cam.name: f"RMS {cam.rms:.3f} px (linear {cam.rms_linear:.3f} px), "
        f"{len(cam.point_names)} control points, fx {cam.camera.fx:.1f} px"
        for cam in dlt.cameras
    }
    run.add_section("Camera calibration from control points (normalised DLT)", rows)


def radiometric_metrics(radio: Any, photos: Photos) -> dict[str, Any]:
    """The estimated per-photo corrections and their fit (digital numbers, 0-255)."""
    out: dict[str, Any] = {
        "model": radio.model,
        "reference": photos.paths[radio.reference].stem,
        "shared_samples": int(radio.n_shared),
        "rms_before": quantity(float(radio.rms_before), "DN"),
        "rms_after": quantity(float(radio.rms_after), "DN"),
        "problems": list(radio.problems),
    }
    for k, path in enumerate(photos.paths):
        entry: dict[str, Any] = {
            "gain": np.asarray(radio.gains[k]).tolist(),
            "offset": np.asarray(radio.offsets[k]).tolist(),
            "linked_to_reference": bool(radio.connected[k]),
        }
        if radio.model == "matrix":
            entry["matrix"] = np.asarray(radio.matrices[k]).tolist()
        if radio.model == "gamma":
            entry["exponent"] = np.asarray(radio.exponents[k]).tolist()
        out[path.stem] = entry
    return out


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """PSNR in dB of two uint8 images (over ``mask``), 8-bit peak 255; inf when equal."""
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if mask is not None:
        x, y = x[mask], y[mask]
    if x.size == 0:
        return float("nan")
    mse = float(np.mean((x - y) ** 2))
    return float("inf") if mse == 0 else float(10.0 * np.log10(255.0**2 / mse))


def _rendered_view(model: Mesh, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """The model's colours as ``camera`` sees them, unlit, with the camera's distortion:
    ((h, w, 3) uint8, (h, w) bool mask of pixels that see the model)."""
    from meshwright.synth.mesh_photos import render_mesh_colours

    return render_mesh_colours(model, camera)


def add_pictures(
    run: RunOutput,
    coloured: Mesh,
    textured: Mesh | None,
    photos: Photos,
    seen_by: np.ndarray,
    metrics: dict[str, Any],
    *,
    radio: Any = None,
    render: bool = True,
    vertex_blend: tuple[np.ndarray, np.ndarray] | None = None,
) -> None:
    """Coverage picture, and per photo: the photo (brought into the reference photo's
    radiometry when a correction was estimated), the re-rendered model, their difference; the
    photo-consistency (PSNR) of each view goes into ``metrics["views"]``.

    Each photo contributes to the texture it is compared with, which flatters that figure;
    with ``vertex_blend`` ((n, k, 3) corrected vertex colours, (n, k) weights) each view is also
    compared with the per-vertex colours blended from the *other* photos only
    (``psnr_leave_one_out``): the honest photo-consistency of geometry, cameras and blend."""
    from meshwright.core.errors import MeshwrightError
    from meshwright.report.images import save_image
    from meshwright.texture.radiometric import correct_image

    views = coloured.replace(
        vertex_attributes={**coloured.vertex_attributes, "views": seen_by.astype(np.int64)}
    )
    try:
        run.render(
            "coverage: photos that see each part of the surface (0 = filled)",
            views,
            "coverage.png",
            color_by="views",
            colormap="categorical",
            up="auto",
        )
    except MeshwrightError as exc:
        run.add_warning(f"no coverage picture: {exc}")
    if not render:
        return
    model = textured if textured is not None else coloured
    per_view: dict[str, Any] = {}
    for k, (path, image, camera) in enumerate(
        zip(photos.paths, photos.images, photos.cameras, strict=True)
    ):
        raw_psnr = None
        if radio is not None:
            raw = image
            image = correct_image(image, radio, k)
        try:
            picture, mask = _rendered_view(model, camera)
        except MeshwrightError as exc:
            run.add_warning(f"{path.name}: no re-rendered view: {exc}")
            continue
        diff = np.abs(picture.astype(np.int16) - image.astype(np.int16)).astype(np.uint8)
        diff[~mask] = 0
        value = psnr(picture, image, mask)
        if radio is not None:
            raw_psnr = psnr(picture, raw, mask)
        loo = None
        if vertex_blend is not None and len(photos) > 1:
            loo = _leave_one_out_psnr(coloured, vertex_blend, k, camera, image)
        per_view[path.stem] = {
            "psnr": quantity(
                value,
                "dB",
                note="re-rendered model vs the photo (radiometrically corrected), model pixels",
            ),
            "psnr_uncorrected_photo": None if raw_psnr is None else quantity(raw_psnr, "dB"),
            "psnr_leave_one_out": None
            if loo is None
            else quantity(loo, "dB", note="vertex colours from the other photos, model pixels"),
            "model_pixels": int(mask.sum()),
        }
        strip = np.concatenate(
            [image, picture, np.clip(diff.astype(np.int32) * 4, 0, 255).astype(np.uint8)], axis=1
        )
        run.add_image(
            f"{path.name}: photo{' (corrected)' if radio is not None else ''} | textured model "
            "from its camera | difference x4 "
            f"(PSNR {value:.1f} dB over {int(mask.sum()):,} model pixels)",
            save_image(strip, run.path(f"views/{path.stem}.png")),
        )
    metrics["views"] = per_view


def _leave_one_out_psnr(
    coloured: Mesh,
    vertex_blend: tuple[np.ndarray, np.ndarray],
    k: int,
    camera: Camera,
    image: np.ndarray,
) -> float | None:
    """PSNR of view ``k`` against the vertex colours blended without photo ``k`` (unseen
    vertices filled from neighbours), over the pixels where the model is seen."""
    from meshwright.synth.mesh_photos import render_mesh_colours
    from meshwright.texture.blend import blend
    from meshwright.texture.fill import fill_unseen

    colours, weights = vertex_blend
    w = np.array(weights, dtype=np.float64)
    w[:, k] = 0.0
    if not w.any():
        return None
    blended, seen = blend(colours, w)
    filled, _ = fill_unseen(coloured, blended, seen)
    mesh = coloured.replace(vertex_colors=np.clip(np.rint(filled), 0, 255).astype(np.uint8))
    picture, mask = render_mesh_colours(mesh, camera)
    return psnr(picture, image, mask)


def add_summary(run: RunOutput, metrics: dict[str, Any]) -> None:
    """The headline figures of the report."""
    cov = metrics["coverage"]
    run.add_summary(
        "surface area seen by at least one photo", f"{100 * cov['share_of_area_seen']:.1f} %"
    )
    run.add_summary("vertices filled from neighbours / fill colour", cov["vertices_filled"])
    if "radiometric" in metrics:
        r = metrics["radiometric"]
        run.add_summary("colour difference between photos before correction", r["rms_before"])
        run.add_summary("after correction", r["rms_after"])
    views = metrics.get("views", {})
    values = [v["psnr"]["value"] for v in views.values() if np.isfinite(v["psnr"]["value"])]
    if values:
        run.add_summary(
            "photo-consistency: median PSNR over the views",
            quantity(float(np.median(values)), "dB"),
        )
    if "dlt" in metrics:
        run.add_summary("DLT residual RMS over the photos", metrics["dlt"]["rms"])
