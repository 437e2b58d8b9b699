"""``meshwright demo``: the RGB-D pipeline on the built-in synthetic sequence, measured.

Steps: build the ground-truth scene (face relief, sphere, box, ground plane; metres) ->
simulate a Kinect-like RGB-D sequence around it (depth noise ``sigma = k z^2``, disparity
quantisation, holes at grazing angles; the true poses are kept for the evaluation only) ->
:func:`meshwright.pipelines.rgbd.run_rgbd`: the camera tracked frame to model (not given),
the frames fused into a TSDF volume, a coloured mesh by marching cubes -> the trajectory and
the surface measured against the ground truth in the report.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from meshwright.core.camera import Camera
from meshwright.core.frames import RGBDFrame, Trajectory
from meshwright.core.mesh import Mesh
from meshwright.core.progress import info, status
from meshwright.pipelines.rgbd import RGBDConfig, run_rgbd
from meshwright.synth import KinectNoise, default_scene, rgbd_sequence
from meshwright.synth.rgbd import kinect_camera
from meshwright.synth.viewpoints import orbit_cameras


class DemoConfig(BaseModel):
    """Settings of the demo run (all lengths in metres)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    seed: int = Field(0, description="Seed of the scene texture and of all sensor noise.")
    n_frames: int = Field(40, ge=2, le=400, description="RGB-D frames on the orbit.")
    sweep_deg: float = Field(
        100.0, gt=0, le=360, description="Azimuth the camera sweeps around the scene, degrees."
    )
    width: int = Field(320, ge=32, le=1280, description="Frame width, pixels.")
    height: int = Field(240, ge=24, le=960, description="Frame height, pixels.")
    sigma_coeff: float = Field(
        1.425e-3, ge=0.0, description="Kinect depth noise k in sigma_z = k z^2, 1/m."
    )
    voxel: float = Field(0.006, gt=0, description="Voxel size of the fused volume, m.")
    render: bool = Field(True, description="Render the model in the report.")


@dataclass(frozen=True)
class DemoResult:
    """Where the demo wrote its outputs."""

    out_dir: Path
    report: Path
    metrics_path: Path


@dataclass(frozen=True, eq=False)
class MemorySource:
    """Frames held in memory, read like a folder of frames (see ``FrameSource``)."""

    frames: tuple[RGBDFrame, ...]
    camera: Camera
    names: tuple[str, ...]
    poses: Trajectory | None = None
    layout: str = "synthetic"

    def __len__(self) -> int:
        return len(self.frames)

    def read(self, i: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Depth (h, w) float32 metres and colour (h, w, 3) uint8 of frame ``i``."""
        f = self.frames[i]
        return np.asarray(f.depth, dtype=np.float32), f.color


def demo_sequence(config: DemoConfig) -> tuple[MemorySource, Trajectory, Mesh]:
    """The synthetic sequence: frames (no poses given), the true trajectory, the true mesh."""
    scene = default_scene(texture_seed=config.seed)
    cams = orbit_cameras(
        kinect_camera(config.width, config.height),
        scene.center(),
        n=config.n_frames,
        distance=1.2,
        elevation_deg=40.0,
        start_deg=-config.sweep_deg / 2,
        sweep_deg=config.sweep_deg,
    )
    seq = rgbd_sequence(
        scene, cams, noise=KinectNoise(sigma_coeff=config.sigma_coeff), seed=config.seed
    )
    intr = cams[0].replace(R=np.eye(3), t=np.zeros(3), name="kinect")
    names = tuple(f"frame-{i:06d}" for i in range(len(seq)))
    return MemorySource(seq.frames, intr, names), seq.trajectory, scene.mesh()


def run_demo(config: DemoConfig, out_dir: str | Path) -> DemoResult:
    """Run the demo into ``out_dir`` (created; files of an earlier run are replaced)."""
    from meshwright.io import save

    out = Path(out_dir)
    with status(f"simulating {config.n_frames} RGB-D frames of the built-in scene"):
        source, truth_poses, truth = demo_sequence(config)
    rgbd = RGBDConfig(voxel=config.voxel, max_depth=3.0, render=config.render)
    result = run_rgbd(
        rgbd,
        source,
        out,
        reference=truth_poses,
        truth=truth,
        title="meshwright demo: a synthetic Kinect sequence, tracked, fused and measured",
    )
    save(truth, out / "ground_truth.ply")
    save(truth_poses, out / "ground_truth_trajectory.log")
    info(f"demo written to {out}")
    return DemoResult(out, result.report, result.metrics_path)
