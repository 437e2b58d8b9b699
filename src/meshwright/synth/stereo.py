"""Stereo pairs of a scene with ground-truth depth, correspondences and disparity (seed 003).

:func:`stereo_pair` renders both cameras of any :class:`~meshwright.synth.viewpoints.StereoRig`
(distortion, toe-in, different intrinsics allowed: the input of a calibrate / rectify / match
pipeline) and gives, for every left pixel, the exact right pixel of the same surface point and
whether the right camera sees it. :func:`rectified_stereo_pair` renders an ideal rectified rig
(no distortion, same K, right camera ``baseline`` metres along +x of the left) and adds the
ground-truth disparity ``d = u_left - u_right = fx * B / Z``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import frozen
from meshwright.core.errors import ValidationError
from meshwright.synth.raycast import visible_in_camera
from meshwright.synth.render import DEFAULT_LIGHTING, Lighting, Rendering, render
from meshwright.synth.scene import Scene
from meshwright.synth.viewpoints import StereoRig, intrinsics, stereo_rig, view_from


@dataclass(frozen=True, eq=False)
class StereoPair:
    """Left and right renderings with ground truth.

    Attributes:
        left, right: renderings (each with depth, points, normals, labels).
        rig: the rig.
        left_to_right: (h, w, 2) float64 pixel in the right image of the surface point seen at
            each left pixel; NaN where the left pixel sees nothing or the right camera does not
            see the point (occluded or outside the image).
        visible_in_right: (h, w) bool, where ``left_to_right`` is defined.
        disparity: (h, w) float64 ``u_left - u_right = fx B / Z`` of the left image for a
            rectified pair (defined wherever the left pixel sees a surface, occluded or not;
            0 where it sees nothing); None for a general rig.
    """

    left: Rendering
    right: Rendering
    rig: StereoRig
    left_to_right: np.ndarray
    visible_in_right: np.ndarray
    disparity: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "left_to_right", frozen(np.asarray(self.left_to_right)))
        object.__setattr__(self, "visible_in_right", frozen(np.asarray(self.visible_in_right)))
        if self.disparity is not None:
            object.__setattr__(self, "disparity", frozen(np.asarray(self.disparity)))


def default_stereo_view(
    scene: Scene,
    *,
    width: int = 640,
    height: int = 480,
    hfov_deg: float = 45.0,
    distance: float = 0.7,
    azimuth_deg: float = 0.0,
    elevation_deg: float = 60.0,
    dist: Any = None,
) -> Camera:
    """A left camera looking at ``scene.center()`` from ``distance`` metres (see ``view_from``)."""
    cam = intrinsics(width, height, hfov_deg=hfov_deg, dist=dist, name="left")
    return view_from(
        cam,
        scene.center(),
        distance=distance,
        azimuth_deg=azimuth_deg,
        elevation_deg=elevation_deg,
        name="left",
    )


def _correspondences(
    scene: Scene, left: Rendering, right_camera: Camera
) -> tuple[np.ndarray, np.ndarray]:
    h, w = left.depth.shape
    m = left.mask.ravel()
    pts = left.points.reshape(-1, 3)[m]
    seen, uv = visible_in_camera(scene, right_camera, pts, tol=1e-6)
    out = np.full((h * w, 2), np.nan)
    vis = np.zeros(h * w, dtype=bool)
    idx = np.flatnonzero(m)
    out[idx[seen]] = uv[seen]
    vis[idx[seen]] = True
    return out.reshape(h, w, 2), vis.reshape(h, w)


def stereo_pair(
    scene: Scene,
    rig: StereoRig,
    *,
    lighting: Lighting = DEFAULT_LIGHTING,
    exposure: tuple[float, float] = (1.0, 1.0),
    noise: float = 1.0,
    supersample: int = 1,
    seed: int = 0,
) -> StereoPair:
    """Render ``scene`` by both cameras of ``rig`` (world poses), with GT correspondences.

    Args:
        exposure: per-camera exposure (global colour differences, as seed 003 normalises).
        noise: Gaussian sensor noise, digital numbers.
        supersample: anti-aliasing, see :func:`~meshwright.synth.render.render`.
        seed: seeds the noise (left uses ``seed``, right ``seed + 1``).
    """
    if not isinstance(rig, StereoRig):
        raise ValidationError(f"`rig` must be a StereoRig, got {type(rig).__name__}")
    left = render(
        scene,
        rig.left,
        lighting=lighting,
        exposure=exposure[0],
        noise=noise,
        supersample=supersample,
        seed=seed,
    )
    right = render(
        scene,
        rig.right,
        lighting=lighting,
        exposure=exposure[1],
        noise=noise,
        supersample=supersample,
        seed=seed + 1,
    )
    l2r, vis = _correspondences(scene, left, rig.right)
    return StereoPair(left, right, rig, l2r, vis)


def rectified_rig(left: Camera, *, baseline: float = 0.1) -> StereoRig:
    """An ideal rectified rig: the right camera is ``left`` moved ``baseline`` m along its +x.

    ``left`` must have no distortion and no skew (rectified images have neither).
    """
    if np.any(left.dist):
        raise ValidationError("a rectified rig needs a camera without distortion (`dist` = 0)")
    if left.K[0, 1] != 0:
        raise ValidationError("a rectified rig needs a camera without skew (K[0, 1] = 0)")
    return stereo_rig(left, baseline=baseline)


def rectified_stereo_pair(
    scene: Scene,
    left: Camera | None = None,
    *,
    baseline: float = 0.1,
    lighting: Lighting = DEFAULT_LIGHTING,
    exposure: tuple[float, float] = (1.0, 1.0),
    noise: float = 1.0,
    supersample: int = 1,
    seed: int = 0,
) -> StereoPair:
    """A rectified pair with ground-truth disparity ``fx * baseline / Z`` (left image).

    Args:
        scene: the scene.
        left: the left camera (no distortion); default :func:`default_stereo_view`.
        baseline: metres.
        Other arguments: see :func:`stereo_pair`.
    """
    cam = default_stereo_view(scene) if left is None else left
    rig = rectified_rig(cam, baseline=baseline)
    pair = stereo_pair(
        scene,
        rig,
        lighting=lighting,
        exposure=exposure,
        noise=noise,
        supersample=supersample,
        seed=seed,
    )
    z = pair.left.depth
    with np.errstate(divide="ignore"):
        disparity = np.where(z > 0, cam.fx * rig.baseline / np.where(z > 0, z, 1.0), 0.0)
    return StereoPair(
        pair.left, pair.right, rig, pair.left_to_right, pair.visible_in_right, disparity
    )
