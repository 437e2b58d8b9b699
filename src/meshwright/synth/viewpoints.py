"""Camera placement for synthetic views: intrinsics, look-at poses, orbits, stereo rigs.

All cameras are :class:`meshwright.core.camera.Camera` (OpenCV convention: x right, y down,
z forward, world to camera ``x_c = R x_w + t``). The world is z up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.transform import RigidTransform
from meshwright.synth.parts import as_tuple


def intrinsics(
    width: int = 640,
    height: int = 480,
    *,
    fx: float | None = None,
    fy: float | None = None,
    cx: float | None = None,
    cy: float | None = None,
    hfov_deg: float = 60.0,
    dist: Sequence[float] | None = None,
    name: str = "",
) -> Camera:
    """A camera at the world origin (identity pose) with the given intrinsics.

    ``fx`` defaults to the focal length (pixels) giving ``hfov_deg`` horizontally; ``fy`` to
    ``fx``; the principal point to the image centre ``((w - 1) / 2, (h - 1) / 2)``.
    """
    if fx is None:
        fx = 0.5 * width / math.tan(math.radians(check_positive(hfov_deg, "hfov_deg")) / 2.0)
    fy = fx if fy is None else fy
    cx = (width - 1) / 2.0 if cx is None else cx
    cy = (height - 1) / 2.0 if cy is None else cy
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    d = np.zeros(5) if dist is None else np.asarray(dist, dtype=np.float64)
    return Camera(width, height, K, d, name=name)


def look_at_rotation(eye: Any, target: Any, up: Any = (0.0, 0.0, 1.0)) -> np.ndarray:
    """(3, 3) world-to-camera rotation of an OpenCV camera at ``eye`` looking at ``target``.

    Image "up" (-y) is as close to ``up`` as possible; when the view is parallel to ``up``
    (looking straight down or up) world +y is used instead.
    """
    e = np.array(as_tuple(eye, "eye", 3))
    z = np.array(as_tuple(target, "target", 3)) - e
    if np.linalg.norm(z) == 0:
        raise ValidationError("`eye` and `target` must differ")
    z /= np.linalg.norm(z)
    u = np.array(as_tuple(up, "up", 3))
    x = np.cross(z, u)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])


def look_at(
    camera: Camera, eye: Any, target: Any, *, up: Any = (0.0, 0.0, 1.0), name: str | None = None
) -> Camera:
    """``camera``'s intrinsics placed at ``eye`` (metres) looking at ``target``."""
    R = look_at_rotation(eye, target, up)
    t = -R @ np.asarray(eye, dtype=np.float64)
    return camera.replace(R=R, t=t, name=camera.name if name is None else name)


def view_from(
    camera: Camera,
    target: Any,
    *,
    distance: float,
    azimuth_deg: float = 0.0,
    elevation_deg: float = 45.0,
    name: str | None = None,
) -> Camera:
    """Place ``camera`` on a sphere around ``target`` and look at it.

    Azimuth is measured in the xy plane from -y towards +x (0: the camera stands on the -y
    side, looking towards +y); elevation above the xy plane (90: straight down).
    """
    d = check_positive(distance, "distance")
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    tgt = np.array(as_tuple(target, "target", 3))
    offset = d * np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
    up = (0.0, 0.0, 1.0) if abs(math.cos(el)) > 1e-6 else (0.0, 1.0, 0.0)
    return look_at(camera, tgt + offset, tgt, up=up, name=name)


def orbit_cameras(
    camera: Camera,
    target: Any,
    *,
    n: int,
    distance: float,
    elevation_deg: float = 35.0,
    start_deg: float = 0.0,
    sweep_deg: float = 360.0,
    name_format: str = "frame_{:04d}",
) -> tuple[Camera, ...]:
    """``n`` cameras on a horizontal circle around ``target``, all looking at it.

    Azimuths run from ``start_deg`` over ``sweep_deg`` (the last one excluded when the sweep is
    a full turn); see :func:`view_from` for the angles.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValidationError(f"`n` must be an integer >= 1, got {n!r}")
    full = math.isclose(abs(sweep_deg) % 360.0, 0.0) and sweep_deg != 0
    steps = n if full else max(n - 1, 1)
    return tuple(
        view_from(
            camera,
            target,
            distance=distance,
            azimuth_deg=start_deg + sweep_deg * k / steps,
            elevation_deg=elevation_deg,
            name=name_format.format(k),
        )
        for k in range(n)
    )


@dataclass(frozen=True, eq=False)
class StereoRig:
    """Two posed cameras. ``R``, ``T`` follow OpenCV's ``stereoCalibrate``: ``x_r = R x_l + T``.

    Attributes:
        left, right: the cameras (world poses; intrinsics and distortion may differ).
    """

    left: Camera
    right: Camera

    def __post_init__(self) -> None:
        for side in ("left", "right"):
            if not isinstance(getattr(self, side), Camera):
                raise ValidationError(f"`{side}` must be a Camera")

    @property
    def R(self) -> np.ndarray:
        """(3, 3) rotation from the left to the right camera frame."""
        return self.right.R @ self.left.R.T

    @property
    def T(self) -> np.ndarray:
        """(3,) translation from the left to the right camera frame, metres.

        OpenCV's ``stereoRectify`` wants it as ``T.reshape(3, 1)``.
        """
        return self.right.t - self.R @ self.left.t

    @property
    def baseline(self) -> float:
        """Distance between the projection centres, metres."""
        return float(np.linalg.norm(self.right.center - self.left.center))

    @property
    def left_to_right(self) -> RigidTransform:
        """Left camera frame to right camera frame."""
        return RigidTransform(self.R, self.T)

    def moved(self, left: Camera) -> StereoRig:
        """The same rig (same R, T, intrinsics) with its left camera posed like ``left``."""
        R = self.R @ left.R
        t = self.R @ left.t + self.T
        return StereoRig(self.left.replace(R=left.R, t=left.t), self.right.replace(R=R, t=t))


def stereo_rig(
    left: Camera,
    *,
    baseline: float = 0.12,
    toe_in_deg: float = 0.0,
    right: Camera | None = None,
) -> StereoRig:
    """A rig whose right camera stands ``baseline`` metres along the left camera's +x axis.

    Args:
        left: the left camera (its pose places the rig in the world).
        baseline: metres.
        toe_in_deg: the right camera turns by this angle about its y axis towards the left
            camera's optical axis (converging rig); 0 gives parallel optical axes.
        right: intrinsics and distortion of the right camera (pose ignored); default: the left's.

    Returns:
        StereoRig with ``T = R @ (-baseline, 0, 0)``.
    """
    b = check_positive(baseline, "baseline")
    a = math.radians(float(toe_in_deg))
    R_rel = np.array(
        [[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]]
    )
    intr = left if right is None else right
    R = R_rel @ left.R
    centre = left.center + b * left.R[0]
    return StereoRig(left, intr.replace(R=R, t=-R @ centre, name=intr.name or "right"))
