"""``meshwright demo``: the built-in synthetic scene, measured end to end and reported.

Steps: build the ground-truth scene (face relief, sphere, box, ground plane; metres) ->
simulate a Kinect-like RGB-D sequence around it (known poses, depth noise ``sigma = k z²``,
disparity quantisation, holes at grazing angles) -> back-project all frames into one world
point cloud -> triangulate the first depth frame into a mesh -> measure both against the
ground-truth surface -> write the artifacts, ``metrics.json`` and ``report.html``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from meshwright.core.progress import info, status
from meshwright.evaluate import distance_statistics, point_to_mesh_distances
from meshwright.io import save
from meshwright.io.depth import write_depth_image
from meshwright.report.images import render_depth_colormap, save_image
from meshwright.report.metrics import quantity
from meshwright.report.run import open_run
from meshwright.rgbd import frames_to_pointcloud
from meshwright.surface import depth_frame_to_mesh
from meshwright.synth import KinectNoise, default_rgbd_cameras, default_scene, rgbd_sequence


class DemoConfig(BaseModel):
    """Settings of the demo run (all lengths in metres)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    seed: int = Field(0, description="Seed of the scene texture and of all sensor noise.")
    n_frames: int = Field(8, ge=2, le=60, description="RGB-D frames on the orbit.")
    width: int = Field(320, ge=32, le=1280, description="Frame width, pixels.")
    height: int = Field(240, ge=24, le=960, description="Frame height, pixels.")
    sigma_coeff: float = Field(
        1.425e-3, ge=0.0, description="Kinect depth noise k in sigma_z = k z^2, 1/m."
    )
    max_jump: float = Field(
        0.02, gt=0.0, description="Depth discontinuity that breaks the frame mesh, metres."
    )
    unit: str = Field("m", description="Length unit of every output (the scene is in metres).")


@dataclass(frozen=True)
class DemoResult:
    """Where the demo wrote its outputs."""

    out_dir: Path
    report: Path
    metrics_path: Path


def _mm(stats: dict[str, float]) -> dict[str, object]:
    return {k: (int(v) if k == "count" else quantity(1000.0 * v, "mm")) for k, v in stats.items()}


def run_demo(config: DemoConfig, out_dir: str | Path) -> DemoResult:
    """Run the demo into ``out_dir`` (created; files of an earlier run are replaced)."""
    out = Path(out_dir)
    with open_run(
        out,
        pipeline="demo",
        config=config,
        command=sys.argv,
        title="meshwright demo: synthetic RGB-D scan of a known scene",
    ) as run:
        with status("building the ground-truth scene"):
            scene = default_scene(texture_seed=config.seed)
            truth = scene.mesh()
        save(truth, run.path("ground_truth.ply"))
        save(truth, run.path("ground_truth.glb"))
        run.add_input("scene", "default_scene(): face relief, sphere, box, ground plane (m)")

        cams = default_rgbd_cameras(
            scene, n_frames=config.n_frames, width=config.width, height=config.height
        )
        noise = KinectNoise(sigma_coeff=config.sigma_coeff)
        with status(f"simulating {config.n_frames} RGB-D frames"):
            seq = rgbd_sequence(scene, cams, noise=noise, seed=config.seed)
        save(list(cams), run.path("cameras.json"), unit="m")
        save(seq.trajectory, run.path("trajectory.log"))
        first = seq.frames[0]
        write_depth_image(first.depth, run.path("frame_0000_depth.png"), depth_scale=1000.0)
        save_image(np.asarray(first.color), run.path("frame_0000_color.png"))

        cloud = frames_to_pointcloud(seq.frames)
        err = point_to_mesh_distances(cloud.points, truth)
        cloud = cloud.with_attribute("error", err)
        save(cloud, run.path("cloud.ply"))
        mesh = depth_frame_to_mesh(first, max_jump=config.max_jump)
        mesh_err = point_to_mesh_distances(mesh.vertices, truth)
        mesh = mesh.replace(vertex_attributes={**mesh.vertex_attributes, "error": mesh_err})
        save(mesh, run.path("mesh_frame0.ply"))
        save(mesh.replace(vertex_attributes={}), run.path("mesh_frame0.glb"))

        depth_noisy = np.stack([f.depth for f in seq.frames])
        both = (depth_noisy > 0) & (seq.depth_clean > 0)
        resid = (depth_noisy - seq.depth_clean)[both]
        z = seq.depth_clean[both]
        expected = float(np.sqrt(np.mean(noise.expected_std(z) ** 2)))
        seen = seq.depth_clean > 0
        run.add_metrics(
            {
                "scene": {
                    "parts": list(scene.part_names),
                    "ground_truth_faces": truth.n_faces,
                    "unit": config.unit,
                },
                "sensor": {
                    "frames": len(seq),
                    "image": f"{config.width}x{config.height}",
                    "valid_depth_fraction": quantity(
                        100.0 * both.sum() / max(seen.sum(), 1),
                        "%",
                        note="of the pixels that see a surface",
                    ),
                    "depth_noise_measured": quantity(1000.0 * float(resid.std()), "mm"),
                    "depth_noise_model": quantity(
                        1000.0 * expected, "mm", note="sqrt(mean((k z^2)^2 + step^2/12))"
                    ),
                    "mean_depth": quantity(float(z.mean()), "m"),
                },
                "cloud": {"points": len(cloud), "accuracy": _mm(distance_statistics(err))},
                "mesh_frame0": {
                    "vertices": mesh.n_vertices,
                    "faces": mesh.n_faces,
                    "area": quantity(mesh.area(), "m^2"),
                    "accuracy": _mm(distance_statistics(mesh_err)),
                },
            }
        )
        run.add_summary("fused cloud: points", len(cloud))
        run.add_summary("fused cloud: error RMS vs truth", _mm(distance_statistics(err))["rms"])
        run.add_summary("mesh of frame 0: error RMS", _mm(distance_statistics(mesh_err))["rms"])
        run.render("ground truth scene (vertex colours from the albedo)", truth, "truth_iso.png")
        run.render("fused RGB-D point cloud, image colours", cloud, "cloud_iso.png", point_size=2.0)
        run.render(
            "point cloud coloured by distance to the ground truth (0..10 mm)",
            cloud,
            "cloud_error.png",
            color_by="error",
            value_range=(0.0, 0.01),
            colormap="turbo",
            point_size=2.0,
        )
        run.render("mesh of frame 0 (grid triangulation)", mesh, "mesh_frame0.png")
        run.add_image("frame 0 colour", run.path("frame_0000_color.png"))
        depth_png = run.path("frame_0000_depth_colormap.png")
        save_image(render_depth_colormap(first.depth, unit="m"), depth_png)
        run.add_image("frame 0 depth (0 = no measurement)", depth_png)
        run.add_note(
            "Accuracy is the distance from each measured point to the ground-truth surface; it "
            "mixes the simulated Kinect noise with the back-projection, so it should match the "
            "depth noise figures."
        )
    info(f"demo written to {out}")
    return DemoResult(out, out / "report.html", out / "metrics.json")
