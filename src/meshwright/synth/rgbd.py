"""RGB-D frame sequences with known poses and Kinect-like depth errors (seed 001).

A Kinect (v1) measures disparity between its IR projector and IR camera; its depth error model
(Khoshelham & Elberink 2012, doi:10.3390/s120201437) has:

- random error growing with the square of the depth: ``sigma_z = k z²`` (``k = 1.425e-3``
  m⁻¹ gives 1.4 mm at 1 m and 3.6 cm at 5 m, their "about 4 cm at the maximum range");
- depth resolution set by the disparity quantisation (1/8 pixel): depths fall on the steps
  ``z = f b / d`` with ``d`` a multiple of 1/8 px (f = 580 px, b = 7.5 cm: a step of 2.9 mm at
  1 m, 7 cm at 5 m), or mm quantisation (the SDK's uint16 millimetres);
- no measurement (depth 0) where the surface is seen at a grazing angle (incidence above
  ~75 deg), outside the capture range (0.8 m - 3.5 m per seed 001), where nothing reflects,
  and in the projector's shadow (surface the IR projector, ``b`` to the side, does not light).

The noise is applied to the exact rendered depth: ``z' = z + N(0, (k z)²)`` then quantised;
for disparity quantisation the expected standard deviation of ``z' - z`` over many pixels is
``sqrt((k z²)² + step(z)² / 12)`` (:meth:`KinectNoise.expected_std`). Colour and depth are
registered (one camera, as the Kinect SDK's mapping gives).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import ValidationError
from meshwright.core.frames import RGBDFrame, Trajectory
from meshwright.synth.raycast import visible_from
from meshwright.synth.render import DEFAULT_LIGHTING, Lighting, render
from meshwright.synth.scene import Scene
from meshwright.synth.viewpoints import intrinsics, orbit_cameras

Quantization = Literal["disparity", "mm", "none"]


@dataclass(frozen=True)
class KinectNoise:
    """Kinect v1 depth error model (see the module docstring).

    Attributes:
        sigma_coeff: ``k`` in ``sigma_z = k z²``, 1/m.
        quantization: "disparity" (1/8 px disparity steps), "mm" or "none".
        focal_px: IR camera focal length for the disparity steps, pixels.
        baseline: projector to IR camera distance, metres (steps and projector shadows).
        disparity_step: disparity resolution, pixels.
        max_incidence_deg: larger incidence angles (normal vs. viewing ray) give no depth.
        min_range, max_range: capture range on the clean depth, metres.
        projector_shadows: drop pixels the projector (at +baseline along camera x) cannot see.
        dropout: fraction of the remaining pixels lost at random.
    """

    sigma_coeff: float = 1.425e-3
    quantization: Quantization = "disparity"
    focal_px: float = 580.0
    baseline: float = 0.075
    disparity_step: float = 0.125
    max_incidence_deg: float = 75.0
    min_range: float = 0.8
    max_range: float = 3.5
    projector_shadows: bool = True
    dropout: float = 0.0

    def __post_init__(self) -> None:
        if self.quantization not in ("disparity", "mm", "none"):
            raise ValidationError(
                f"`quantization` must be 'disparity', 'mm' or 'none', got {self.quantization!r}"
            )
        for name in ("sigma_coeff", "min_range", "dropout"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0:
                raise ValidationError(f"`{name}` must be a finite number >= 0, got {v!r}")
        for name in ("focal_px", "baseline", "disparity_step", "max_range"):
            v = float(getattr(self, name))
            if not v > 0:
                raise ValidationError(f"`{name}` must be > 0, got {v!r}")
        if self.min_range >= self.max_range:
            raise ValidationError(
                f"`min_range` ({self.min_range}) must be below `max_range` ({self.max_range})"
            )
        if not 0 < self.max_incidence_deg <= 90:
            raise ValidationError(
                f"`max_incidence_deg` must be in (0, 90], got {self.max_incidence_deg}"
            )
        if self.dropout >= 1:
            raise ValidationError(f"`dropout` must be below 1, got {self.dropout}")

    def sigma(self, z: Any) -> np.ndarray:
        """Random error ``k z²`` (metres) at depth ``z`` (metres)."""
        return self.sigma_coeff * np.asarray(z, dtype=np.float64) ** 2

    def step(self, z: Any) -> np.ndarray:
        """Quantisation step (metres) at depth ``z``: ``z² s / (f b)``, 1 mm or 0."""
        z = np.asarray(z, dtype=np.float64)
        if self.quantization == "disparity":
            return z * z * self.disparity_step / (self.focal_px * self.baseline)
        return np.full_like(z, 1e-3 if self.quantization == "mm" else 0.0)

    def expected_std(self, z: Any) -> np.ndarray:
        """Expected standard deviation of measured minus true depth at ``z`` (Sheppard)."""
        return np.sqrt(self.sigma(z) ** 2 + self.step(z) ** 2 / 12.0)

    def quantize(self, z: np.ndarray) -> np.ndarray:
        """Snap depths (metres, > 0) to the measurable values."""
        if self.quantization == "disparity":
            fb = self.focal_px * self.baseline
            d = np.round(fb / z / self.disparity_step) * self.disparity_step
            with np.errstate(divide="ignore"):
                return np.where(d > 0, fb / np.where(d > 0, d, 1.0), 0.0)
        if self.quantization == "mm":
            return np.round(z * 1000.0) / 1000.0
        return z


def apply_depth_noise(
    depth: Any,
    *,
    incidence_deg: Any = None,
    noise: KinectNoise = KinectNoise(),
    seed: int = 0,
) -> np.ndarray:
    """Kinect errors on a clean depth map (no scene needed; projector shadows not included).

    Args:
        depth: (h, w) float64 clean depth along the optical axis, metres; 0 = no surface.
        incidence_deg: (h, w) float64 angle between surface normal and viewing ray, degrees,
            or None (no grazing-angle holes).
        noise: the error model.
        seed: numpy ``default_rng`` seed.

    Returns:
        (h, w) float64 measured depth, metres; 0 = no measurement.
    """
    z = np.array(check_array(depth, "depth", shape=(None, None), dtype=np.float64))
    valid = (z >= noise.min_range) & (z <= noise.max_range)
    if incidence_deg is not None:
        inc = check_array(
            incidence_deg, "incidence_deg", shape=z.shape, dtype=np.float64, finite=False
        )
        valid &= np.nan_to_num(inc, nan=90.0) <= noise.max_incidence_deg
    rng = np.random.default_rng(seed)
    if noise.dropout:
        valid &= rng.uniform(size=z.shape) >= noise.dropout
    out = np.zeros_like(z)
    zv = z[valid]
    measured = noise.quantize(np.maximum(zv + rng.normal(size=zv.shape) * noise.sigma(zv), 1e-3))
    measured[(measured < noise.min_range) | (measured > noise.max_range)] = 0.0
    out[valid] = measured
    return out


def kinect_camera(width: int = 640, height: int = 480, *, name: str = "kinect") -> Camera:
    """Kinect v1 colour camera (registered depth): fx = fy = 525 px at 640 x 480, centred."""
    scale = width / 640.0
    return intrinsics(width, height, fx=525.0 * scale, fy=525.0 * scale, name=name)


@dataclass(frozen=True, eq=False)
class RGBDSequence:
    """Frames and their ground truth.

    Attributes:
        frames: RGB-D frames (noisy depth, float64 m, 0 = missing; colour; posed camera;
            timestamps at ``fps``).
        trajectory: camera-to-world poses (``frames[i].camera.pose.inverse()``).
        depth_clean: (n, h, w) float64 exact depth, metres; 0 where no surface.
        incidence_deg: (n, h, w) float64 incidence angle of the surface seen, degrees; NaN
            where no surface.
        labels: (n, h, w) int64 part index seen at each pixel; -1 where none.
        noise: the error model used.
    """

    frames: tuple[RGBDFrame, ...]
    trajectory: Trajectory
    depth_clean: np.ndarray
    incidence_deg: np.ndarray
    labels: np.ndarray
    noise: KinectNoise

    def __post_init__(self) -> None:
        for name in ("depth_clean", "incidence_deg", "labels"):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name))))

    def __len__(self) -> int:
        return len(self.frames)


def default_rgbd_cameras(
    scene: Scene, *, n_frames: int = 8, width: int = 640, height: int = 480
) -> tuple[Camera, ...]:
    """A Kinect orbiting ``scene.center()`` at 1.2 m, 40 deg elevation, over 70 deg of azimuth."""
    return orbit_cameras(
        kinect_camera(width, height),
        scene.center(),
        n=n_frames,
        distance=1.2,
        elevation_deg=40.0,
        start_deg=-35.0,
        sweep_deg=70.0,
    )


def rgbd_sequence(
    scene: Scene,
    cameras: Sequence[Camera] | None = None,
    *,
    n_frames: int = 8,
    noise: KinectNoise = KinectNoise(),
    color_noise: float = 2.0,
    lighting: Lighting = DEFAULT_LIGHTING,
    fps: float = 30.0,
    seed: int = 0,
) -> RGBDSequence:
    """Render an RGB-D sequence of ``scene`` with Kinect-like depth errors.

    Args:
        scene: the scene (metres).
        cameras: posed cameras, one per frame; default :func:`default_rgbd_cameras`
            (``n_frames`` of them, 640 x 480).
        n_frames: frame count when ``cameras`` is None.
        noise: depth error model.
        color_noise: Gaussian noise of the colour images, digital numbers.
        lighting: scene lighting.
        fps: frame rate for the timestamps, Hz.
        seed: seeds depth and colour noise (frame i uses ``[seed, i]``).
    """
    cams = default_rgbd_cameras(scene, n_frames=n_frames) if cameras is None else tuple(cameras)
    if not cams:
        raise ValidationError("`cameras` must hold at least one camera")
    frames, clean, incid, labels = [], [], [], []
    for i, cam in enumerate(cams):
        if not isinstance(cam, Camera):
            raise ValidationError(f"`cameras[{i}]` must be a Camera, got {type(cam).__name__}")
        r = render(
            scene,
            cam,
            lighting=lighting,
            noise=color_noise,
            seed=int(np.random.SeedSequence([seed, i, 0]).generate_state(1)[0]),
        )
        mask = r.mask
        view = cam.center - r.points[mask]
        view /= np.linalg.norm(view, axis=1, keepdims=True)
        inc = np.full(mask.shape, np.nan)
        inc[mask] = np.degrees(
            np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", view, r.normals[mask])), 0.0, 1.0))
        )
        depth = apply_depth_noise(
            r.depth,
            incidence_deg=inc,
            noise=noise,
            seed=int(np.random.SeedSequence([seed, i, 1]).generate_state(1)[0]),
        )
        if noise.projector_shadows:
            lit = depth > 0
            projector = cam.center + noise.baseline * cam.R[0]
            seen = visible_from(scene, projector, r.points[lit], tol=1e-6)
            d = depth[lit]
            d[~seen] = 0.0
            depth[lit] = d
        frames.append(
            RGBDFrame(
                depth, r.image, cam, timestamp=i / float(fps), name=cam.name or f"frame_{i:04d}"
            )
        )
        clean.append(r.depth)
        incid.append(inc)
        labels.append(r.labels)
    traj = Trajectory(
        [c.pose.inverse() for c in cams], timestamps=np.arange(len(cams)) / float(fps)
    )
    return RGBDSequence(
        tuple(frames), traj, np.stack(clean), np.stack(incid), np.stack(labels), noise
    )
