"""``meshwright texture``: colour a mesh from photos, measured (seeds 002 and 000).

Steps, each a function of :mod:`meshwright.texture`:

1. cameras: from a cameras file, or by the normalised DLT from control points marked on the
   mesh and in each photo (seed 002 section 2.1; :mod:`.texture_inputs`);
2. visibility of every vertex in every photo: z-buffer or ray casting, back-facing,
   out-of-frame and self-occluded samples get weight zero (seed 000);
3. colours sampled from the photos, radiometric correction between the photos (gain and offset
   per channel, solved jointly on the surface points several photos see, one photo fixed);
4. blending, seed 002 eq. 2.17 ``T(p) = sum k_i C_i / sum k_i``, with the weights of the chosen
   mode: ``angle`` (eq. 2.18, the seed's), ``average``, ``best`` (seed 000's best image), or
   the default ``smooth`` (angle x resolution, feathered to zero at image borders and
   occlusion edges, so no seams where the contributing photo changes);
5. unseen vertices filled from their neighbours on the surface (or a fill colour, as the seed's
   skin colour);
6. a texture atlas: the input's UVs or an xatlas parametrisation, every texel sampled and
   blended the same way, padded against seams;
7. outputs (``textured.obj`` + ``.mtl`` + PNG, ``textured.glb``, ``vertex_colour.ply``),
   coverage, the model re-rendered from each photo's camera beside the photo, and the report.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from meshwright.core.errors import ConfigError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.progress import status, warn
from meshwright.pipelines.texture_inputs import Photos
from meshwright.report.metrics import quantity


class TextureConfig(BaseModel):
    """Settings of the texture pipeline."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    visibility: Literal["zbuffer", "raycast"] = Field(
        "zbuffer", description="Visibility test: z-buffer rasterisation or ray casting."
    )
    depth_tolerance: float | None = Field(
        None,
        gt=0,
        description="Depth test tolerance in the mesh's unit (default: from the mesh "
        "resolution, so noisy flat areas are not speckled).",
    )
    blend: Literal["smooth", "angle", "average", "best"] = Field(
        "smooth",
        description="Blending weights: 'smooth' (angle x resolution, feathered at image "
        "borders and occlusion edges), 'angle' (normal . viewing direction), 'average', "
        "'best' (one photo per surface element).",
    )
    feather_px: float = Field(
        20.0, gt=0, description="Width of the smooth fall-off at borders and occlusion edges, px."
    )
    radiometric: Literal["gain-offset", "gain", "matrix", "gamma", "none"] = Field(
        "gain-offset",
        description="Radiometric correction between photos: gain and offset per channel, gain "
        "only, a 3x3 colour matrix, a per-channel power law (gamma), or none.",
    )
    reference_photo: int = Field(
        0, ge=0, description="Index of the photo whose colours the others are corrected to."
    )
    texture_size: int = Field(
        2048, ge=64, le=16384, description="Texture atlas side, texels (0 = no atlas)."
    )
    atlas: bool = Field(True, description="Bake a texture atlas (textured.obj/.glb).")
    padding: int = Field(4, ge=0, le=64, description="Texels of padding around UV charts.")
    texel_visibility: Literal["auto", "vertices", "exact"] = Field(
        "auto",
        description="Texel colours: 'vertices' interpolates each face's vertex visibility, "
        "weights and pixels (fast; right when triangles are small in the photos), 'exact' "
        "tests every texel's visibility; 'auto' picks 'vertices' when the mesh's median edge "
        "spans at most 4 px in the photos that see it.",
    )
    fill_colour: tuple[int, int, int] | None = Field(
        None,
        description="Colour of surface no photo sees (R,G,B 0-255); default: filled from the "
        "nearest seen surface.",
    )
    render: bool = Field(True, description="Render the model from each photo's camera.")


@dataclass(frozen=True, eq=False)
class TextureResult:
    """What :func:`run_texture` wrote and measured.

    Attributes:
        out_dir, report, metrics_path: the run folder, report.html, metrics.json.
        vertex_colours: (n, 3) uint8 colours of the input mesh's vertices.
        textured: the mesh with UVs and texture (None without an atlas).
        coverage: share of the surface area seen by at least one photo.
        metrics: what metrics.json holds.
    """

    out_dir: Path
    report: Path
    metrics_path: Path
    vertex_colours: np.ndarray
    textured: Mesh | None
    coverage: float
    metrics: dict[str, Any]


def _visibility(mesh: Mesh, samples: Any, photos: Photos, config: TextureConfig) -> Any:
    from meshwright.texture.visibility import visibility

    return visibility(
        mesh,
        photos.cameras,
        samples,
        method=config.visibility,
        depth_tolerance=config.depth_tolerance,
    )


def _blended(
    vis: Any, photos: Photos, config: TextureConfig, radio: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Colours sampled at the visible samples, corrected, weighted and blended (eq. 2.17):
    ((n, 3) float64 colour, (n,) bool seen)."""
    from meshwright.texture.blend import blend, blend_weights
    from meshwright.texture.colours import sample_colours
    from meshwright.texture.radiometric import apply_radiometric

    colours = sample_colours(photos.images, vis)
    if radio is not None:
        colours = apply_radiometric(colours, radio)
    return blend(colours, blend_weights(vis, config.blend, feather_px=config.feather_px))


def edge_pixels(mesh: Mesh, vis: Any) -> float:
    """Median length of the mesh's edges in the photos that see them, px (median edge length
    times the median footprint of the visible vertex samples)."""
    edges = mesh.vertices[mesh.faces[:, [1, 2, 0]]] - mesh.vertices[mesh.faces]
    length = float(np.median(np.linalg.norm(edges, axis=2)))
    footprint = vis.footprint[vis.visible]
    return length * float(np.median(footprint)) if footprint.size else float("inf")


#: Median photo-consistency of the views below which the result fails its check, dB.
MIN_MEDIAN_PSNR_DB = 15.0


def result_checks(metrics: dict[str, Any]) -> dict[str, Any]:
    """The result's own checks: the re-rendered model must resemble its photos (median PSNR
    over the views >= :data:`MIN_MEDIAN_PSNR_DB`: wrong cameras, a wrong unit or frame give
    far less), and the radiometric correction must not make the photos disagree more."""
    reasons = []
    views = metrics.get("views", {})
    values = sorted(v["psnr"]["value"] for v in views.values() if v["psnr"]["value"] is not None)
    if values:
        median = values[len(values) // 2]
        if median < MIN_MEDIAN_PSNR_DB:
            reasons.append(
                f"the textured model does not match its photos: median photo-consistency "
                f"{median:.1f} dB (below {MIN_MEDIAN_PSNR_DB:g} dB); check the cameras and the "
                "mesh's unit and frame"
            )
    radio = metrics.get("radiometric")
    if (
        radio
        and radio.get("applied", True)
        and radio["rms_after"]["value"] > radio["rms_before"]["value"] * 1.001
    ):
        reasons.append(
            f"the radiometric correction made the photos disagree more (RMS "
            f"{radio['rms_before']['value']:.2f} -> {radio['rms_after']['value']:.2f} DN); try "
            "--radiometric none or another model"
        )
    return {"ok": not reasons, "reasons": reasons}


def run_texture(
    config: TextureConfig, mesh: Mesh, photos: Photos, out_dir: str | Path, *, source: Any = None
) -> TextureResult:
    """Texture ``mesh`` from ``photos`` into the run folder ``out_dir``.

    Args:
        config: the settings.
        mesh: the triangle mesh, in the cameras' unit and world frame.
        photos: the photos with one camera each (:mod:`.texture_inputs`).
        out_dir: the run folder (created).
        source: the mesh's file, for the report.

    Returns:
        TextureResult.

    Raises:
        ConfigError: bad settings. ValidationError: a reference photo that does not exist, no
        photo sees the mesh.
    """
    from meshwright.io import save
    from meshwright.pipelines import texture_report as rep
    from meshwright.report.run import open_run
    from meshwright.texture.blend import blend, blend_weights
    from meshwright.texture.colours import sample_colours
    from meshwright.texture.fill import fill_unseen
    from meshwright.texture.radiometric import apply_radiometric, radiometric_gains
    from meshwright.texture.samples import vertex_samples

    if not isinstance(config, TextureConfig):
        raise ConfigError(f"`config` must be a TextureConfig, got {type(config).__name__}")
    if config.reference_photo >= len(photos):
        raise ValidationError(
            f"`reference_photo` {config.reference_photo} does not exist: there are "
            f"{len(photos)} photos"
        )
    unit = photos.unit or mesh.unit or ""
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    samples = vertex_samples(mesh)
    with status("visibility of the vertices"):
        vis = _visibility(mesh, samples, photos, config)
    timings["visibility"] = time.perf_counter() - t0
    if not vis.visible.any():  # checked before the run folder is made
        raise ValidationError("no photo sees any part of the mesh: check the cameras")
    seen_by = vis.visible.sum(axis=1)
    per_photo = vis.visible.mean(axis=0)
    blind = [photos.paths[k].name for k in np.flatnonzero(per_photo == 0)]
    out = Path(out_dir)
    with open_run(
        out,
        pipeline="texture",
        config=config,
        command=sys.argv,
        title="meshwright texture: colour from photos, blended and measured",
    ) as run:
        run.add_input("mesh", str(source) if source is not None else "(in memory)")
        run.add_input("photos", [str(p) for p in photos.paths])
        run.add_input("cameras", photos.matched_by)
        metrics: dict[str, Any] = {
            "unit": unit,
            "mesh": {"vertices": mesh.n_vertices, "faces": mesh.n_faces},
            "photos": len(photos),
            "cameras_matched_by": photos.matched_by,
        }
        if photos.dlt is not None:
            metrics["dlt"] = rep.dlt_metrics(photos.dlt)
            rep.add_dlt_section(run, photos.dlt)

        for name in blind:
            warn(f"{name} sees nothing of the mesh")
            run.add_warning(f"{name} sees nothing of the mesh")
        t0 = time.perf_counter()
        raw = sample_colours(photos.images, vis)
        weights = blend_weights(vis, config.blend, feather_px=config.feather_px)
        radio = None
        if config.radiometric != "none" and len(photos) > 1:
            # fitted on the smooth weights whatever the blend: 'best' shares no sample
            fit_weights = (
                weights
                if config.blend == "smooth"
                else blend_weights(vis, "smooth", feather_px=config.feather_px)
            )
            with status("radiometric correction"):
                radio = radiometric_gains(
                    raw, fit_weights, model=config.radiometric, reference=config.reference_photo
                )
            metrics["radiometric"] = rep.radiometric_metrics(radio, photos)
            for problem in radio.problems:
                warn(f"radiometric correction: {problem}")
                run.add_warning(f"radiometric correction: {problem}")
            if radio.problems:  # an implausible correction is worse than none
                metrics["radiometric"]["applied"] = False
                warn("the radiometric correction is not applied: it failed its checks")
                run.add_warning("the radiometric correction is not applied: it failed its checks")
                radio = None
            else:
                metrics["radiometric"]["applied"] = True
        timings["radiometric"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        with status("blending vertex colours"):
            corrected = raw if radio is None else apply_radiometric(raw, radio)
            blended, seen = blend(corrected, weights)
            filled, n_filled = fill_unseen(mesh, blended, seen, fill_colour=config.fill_colour)
        timings["vertex_colours"] = time.perf_counter() - t0
        vertex_colours = np.clip(np.rint(filled), 0, 255).astype(np.uint8)
        coloured = mesh.replace(vertex_colors=vertex_colours)
        save(coloured, run.path("vertex_colour.ply"))

        area = samples.area
        coverage = float(area[seen].sum() / area.sum()) if area.sum() > 0 else 0.0
        metrics["coverage"] = {
            "share_of_area_seen": coverage,
            "vertices_seen": int(seen.sum()),
            "vertices_filled": int(n_filled),
            "fill": "colour" if config.fill_colour is not None else "neighbours",
            "views_per_vertex": {
                str(v): int(c) for v, c in zip(*np.unique(seen_by, return_counts=True), strict=True)
            },
            "per_photo_visible_share": {
                p.stem: float(s) for p, s in zip(photos.paths, per_photo, strict=True)
            },
        }

        textured = None
        if config.atlas:
            from meshwright.texture.atlas import bake_texture, ensure_uvs, texel_samples

            t0 = time.perf_counter()
            with status("texture atlas"):
                with_uvs, uv_source = ensure_uvs(mesh, texture_size=config.texture_size)
                texels = texel_samples(with_uvs, config.texture_size)
            timings["atlas"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            mode = config.texel_visibility
            if mode == "auto":
                mode = "vertices" if edge_pixels(mesh, vis) <= 4.0 else "exact"
            metrics["atlas_texel_visibility"] = mode
            with status(f"baking the texture ({mode} visibility)"):
                if mode == "vertices":
                    from meshwright.texture.texel_colours import texel_colours_from_vertices

                    colours_t, seen_t = texel_colours_from_vertices(
                        with_uvs,
                        texels,
                        vis.pixels,
                        weights,
                        photos.images,
                        radio=radio,
                        best=config.blend == "best",
                    )
                else:
                    vis_t = _visibility(with_uvs, texels.samples, photos, config)
                    colours_t, seen_t = _blended(vis_t, photos, config, radio)
                image = bake_texture(
                    texels,
                    colours_t,
                    seen_t,
                    padding=config.padding,
                    fill_colour=config.fill_colour,
                )
            timings["bake"] = time.perf_counter() - t0
            textured = with_uvs.replace(texture=image, vertex_colors=None)
            save(textured, run.path("textured.obj"))
            save(textured, run.path("textured.glb"))
            t_area = texels.samples.area
            metrics["atlas"] = {
                "uvs": uv_source,
                "texture_size": config.texture_size,
                "texels_on_surface": len(t_area),
                "texels_seen": int(seen_t.sum()),
                "share_of_area_seen": float(t_area[seen_t].sum() / max(t_area.sum(), 1e-300)),
            }

        metrics["timings"] = {k: quantity(round(v, 3), "s") for k, v in timings.items()}
        with status("report"):
            rep.add_pictures(
                run,
                coloured,
                textured,
                photos,
                seen_by,
                metrics,
                radio=radio,
                render=config.render,
                vertex_blend=(corrected, weights),
            )
        metrics["checks"] = result_checks(metrics)
        for reason in metrics["checks"]["reasons"]:
            run.add_warning(f"check failed: {reason}")
        run.add_metrics(metrics)
        rep.add_summary(run, metrics)
    return TextureResult(
        out,
        out / "report.html",
        out / "metrics.json",
        vertex_colours,
        textured,
        coverage,
        metrics,
    )
