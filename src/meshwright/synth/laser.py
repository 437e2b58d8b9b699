"""Laser line scanner images (seed 004): a camera, laser light planes, an object on a stage.

Sensor frame = camera frame (OpenCV: x right, y down, z forward, metres). A laser plane is
``A x + B y + C z + D = 0`` in the camera frame with unit normal ``(A, B, C)``; its source (the
laser diode) lies on the plane. The default sensor follows seed 004 (VISSCAN-3D): an 8.5 mm lens
(fx = 1400 px at 640 x 480, ~6 µm pixels), the laser ``baseline`` metres to the side, its plane
containing the camera's y direction and crossing the optical axis at the ``standoff`` depth, so
the stripe runs down the image (one stripe point per image row).

The object is a :class:`~meshwright.synth.scene.Scene` in its own frame, moved by a stage:
image ``k`` shows it at pose ``motion.pose(k)`` (object to camera): a linear stage translates by
``k * step`` along ``direction``, a turntable turns by ``k * step`` radians about ``axis``
through ``axis_point`` (both in the camera frame) after the initial pose.

Image formation (grey, uint8): each pixel's ray meets the object at X (exact, see ``raycast``);
the sheet of light has a Gaussian profile across the plane, so the pixel gets
``peak * reflectance * cos(incidence of the laser) * exp(-δ² / 2 σ²)`` with δ the distance of
X to the plane, if X is lit (the segment from the laser source to X is free), plus a dim
ambient image of the object and Gaussian noise. The ground-truth stripe points are the first
surface hits of a dense fan of rays from the source inside each plane (so they are lit),
kept where the camera sees them; their pixels are their exact projections.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_positive, frozen
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.synth.parts import as_tuple, rows_times
from meshwright.synth.raycast import cast_rays, visible_from, visible_in_camera
from meshwright.synth.render import camera_rays, pixel_grid
from meshwright.synth.scene import Scene
from meshwright.synth.viewpoints import intrinsics


@dataclass(frozen=True)
class LaserPlane:
    """A sheet of laser light in the camera frame.

    Attributes:
        origin: (3,) laser source position, metres (on the plane).
        normal: (3,) unit plane normal (normalised on construction).
    """

    origin: tuple[float, float, float]
    normal: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", as_tuple(self.origin, "origin", 3))
        n = np.array(as_tuple(self.normal, "normal", 3))
        if np.linalg.norm(n) == 0:
            raise ValidationError("`normal` must not be zero")
        n /= np.linalg.norm(n)
        object.__setattr__(self, "normal", (float(n[0]), float(n[1]), float(n[2])))

    @property
    def coefficients(self) -> np.ndarray:
        """(4,) float64 ``(A, B, C, D)`` with ``A x + B y + C z + D = 0``, unit ``(A, B, C)``."""
        n = np.asarray(self.normal)
        return np.append(n, -n @ np.asarray(self.origin))

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(n,) signed distance of (n, 3) camera-frame points to the plane, metres."""
        c = self.coefficients
        return rows_times(points, c[:3]) + c[3]

    @classmethod
    def through(cls, origin: Any, point: Any, direction: Any = (0.0, 1.0, 0.0)) -> LaserPlane:
        """The plane through ``origin`` and ``point`` that contains ``direction``."""
        o = np.array(as_tuple(origin, "origin", 3))
        n = np.cross(
            np.array(as_tuple(direction, "direction", 3)), np.array(as_tuple(point, "point", 3)) - o
        )
        if np.linalg.norm(n) < 1e-12:
            raise ValidationError("`direction` must not be parallel to `point - origin`")
        return cls(tuple(o), tuple(n / np.linalg.norm(n)))


@dataclass(frozen=True, eq=False)
class LaserSensor:
    """Camera plus laser planes (the camera's pose is ignored: its frame is the sensor frame).

    Attributes:
        camera: intrinsics and distortion.
        planes: the laser planes.
        sigma: 1-sigma half thickness of the light sheet, metres.
        peak: stripe brightness at normal incidence on a white surface, digital numbers.
    """

    camera: Camera
    planes: tuple[LaserPlane, ...]
    sigma: float = 3e-4
    peak: float = 230.0

    def __post_init__(self) -> None:
        if not isinstance(self.camera, Camera):
            raise ValidationError("`camera` must be a Camera")
        object.__setattr__(self, "camera", self.camera.replace(R=np.eye(3), t=np.zeros(3)))
        planes = tuple(self.planes)
        if not planes or not all(isinstance(p, LaserPlane) for p in planes):
            raise ValidationError("`planes` must hold at least one LaserPlane")
        object.__setattr__(self, "planes", planes)
        object.__setattr__(self, "sigma", check_positive(self.sigma, "sigma"))
        object.__setattr__(self, "peak", check_positive(self.peak, "peak"))


def laser_sensor(
    *,
    width: int = 640,
    height: int = 480,
    fx: float = 1400.0,
    baseline: float = 0.1,
    standoff: float = 0.3,
    n_planes: int = 1,
    dist: Any = None,
    sigma: float = 3e-4,
) -> LaserSensor:
    """Seed 004's sensor: one (or two, at +-baseline) laser planes crossing the optical axis
    at ``standoff`` metres; vertical stripes."""
    if n_planes not in (1, 2):
        raise ValidationError(f"`n_planes` must be 1 or 2, got {n_planes!r}")
    cam = intrinsics(width, height, fx=fx, dist=dist, name="laser_camera")
    target = (0.0, 0.0, check_positive(standoff, "standoff"))
    b = check_positive(baseline, "baseline")
    planes = [LaserPlane.through((b, 0.0, 0.0), target)]
    if n_planes == 2:
        planes.append(LaserPlane.through((-b, 0.0, 0.0), target))
    return LaserSensor(cam, tuple(planes), sigma=sigma)


@dataclass(frozen=True, eq=False)
class StageMotion:
    """How the object moves between images (camera frame).

    Attributes:
        initial: object-to-camera pose of image 0.
        kind: "linear" (translate ``step`` metres along ``direction`` per image) or
            "turntable" (turn ``step`` radians about ``axis`` through ``axis_point``).
        step: metres or radians per image.
        direction: (3,) unit direction of a linear stage.
        axis: (3,) unit rotation axis of a turntable.
        axis_point: (3,) a point on the turntable axis, metres.
    """

    initial: RigidTransform
    kind: Literal["linear", "turntable"] = "linear"
    step: float = 1e-3
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, -1.0, 0.0)
    axis_point: tuple[float, float, float] = (0.0, 0.0, 0.3)

    def __post_init__(self) -> None:
        if self.kind not in ("linear", "turntable"):
            raise ValidationError(f"`kind` must be 'linear' or 'turntable', got {self.kind!r}")
        for name in ("direction", "axis"):
            v = np.array(as_tuple(getattr(self, name), name, 3))
            if np.linalg.norm(v) == 0:
                raise ValidationError(f"`{name}` must not be zero")
            v /= np.linalg.norm(v)
            object.__setattr__(self, name, (float(v[0]), float(v[1]), float(v[2])))
        object.__setattr__(self, "axis_point", as_tuple(self.axis_point, "axis_point", 3))
        object.__setattr__(self, "step", as_tuple(self.step, "step", 1)[0])

    def pose(self, k: int) -> RigidTransform:
        """Object-to-camera pose of image ``k``."""
        if self.kind == "linear":
            move = RigidTransform(t=k * self.step * np.asarray(self.direction))
        else:
            c = np.asarray(self.axis_point)
            spin = RigidTransform.from_rotvec(k * self.step * np.asarray(self.axis))
            move = RigidTransform(spin.R, c - spin.R @ c)
        return move @ self.initial


def sweep_motion(
    scene: Scene, sensor: LaserSensor, *, n_images: int, overscan: float = 0.15
) -> StageMotion:
    """A linear stage along camera +x that sweeps the first plane's stripe across the object.

    The object is turned to face the camera (its +z towards the camera, +y up in the image:
    a 180 deg turn about x), its bounds centre placed on the optical axis at the depth where
    the first plane crosses it, then displaced along -x so that the stripe crosses its whole
    x extent (plus ``overscan``) over ``n_images`` images.
    """
    lo, hi = scene.bounds()
    centre = 0.5 * (lo + hi)
    half = 0.5 * (hi[0] - lo[0]) * (1.0 + overscan)
    c = sensor.planes[0].coefficients
    z = -c[3] / c[2] if abs(c[2]) > 1e-12 else 0.3
    R0 = np.diag([1.0, -1.0, -1.0])
    start = np.array([-half, 0.0, z]) - R0 @ centre
    step = 2.0 * half / max(n_images - 1, 1)
    return StageMotion(RigidTransform(R0, start), "linear", step, (1.0, 0.0, 0.0))


@dataclass(frozen=True, eq=False)
class LaserScan:
    """Stripe images and their ground truth.

    Attributes:
        images: (n, h, w) uint8 grey images.
        sensor: camera and planes.
        motion: the stage motion.
        poses: n object-to-camera poses (``motion.pose(k)``).
        points: per image, (m_k, 3) float64 true stripe points in the camera frame, metres.
        pixels: per image, (m_k, 2) float64 their exact pixels (distortion included).
        plane_index: per image, (m_k,) int64 index of the plane that lit each point.
    """

    images: np.ndarray
    sensor: LaserSensor
    motion: StageMotion
    poses: tuple[RigidTransform, ...]
    points: tuple[np.ndarray, ...]
    pixels: tuple[np.ndarray, ...]
    plane_index: tuple[np.ndarray, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "images", frozen(np.asarray(self.images)))
        for name in ("points", "pixels", "plane_index"):
            object.__setattr__(
                self, name, tuple(frozen(np.asarray(a)) for a in getattr(self, name))
            )

    def cloud(self, *, frame: Literal["object", "camera"] = "object") -> PointCloud:
        """All stripe points as one cloud, in the object frame (a full scan) or camera frame.

        Attributes ``frame`` (image index, int64) and ``plane`` (int64).
        """
        if frame not in ("object", "camera"):
            raise ValidationError(f"`frame` must be 'object' or 'camera', got {frame!r}")
        pts = [
            p if frame == "camera" else pose.inverse().apply(p)
            for p, pose in zip(self.points, self.poses, strict=True)
        ]
        ids = [np.full(len(p), k, np.int64) for k, p in enumerate(self.points)]
        return PointCloud(
            np.concatenate(pts) if pts else np.zeros((0, 3)),
            attributes={
                "frame": np.concatenate(ids) if ids else np.zeros(0, np.int64),
                "plane": np.concatenate(self.plane_index) if ids else np.zeros(0, np.int64),
            },
            unit="m",
        )


def _fan(plane: LaserPlane, camera: Camera, count: int) -> np.ndarray:
    """(count, 3) unit directions in ``plane`` from its source, covering the camera's view."""
    o = np.asarray(plane.origin)
    n = np.asarray(plane.normal)
    # Central direction: towards the optical axis point on the plane (or +z projected).
    c = plane.coefficients
    z0 = -c[3] / c[2] if abs(c[2]) > 1e-12 else 1.0
    e1 = np.array([0.0, 0.0, z0]) - o
    e1 -= (e1 @ n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    half = math.atan(0.75 * max(camera.width / camera.fx, camera.height / camera.fy))
    a = np.linspace(-half, half, count)
    return np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2


def laser_scan(
    scene: Scene,
    sensor: LaserSensor | None = None,
    motion: StageMotion | None = None,
    *,
    n_images: int = 40,
    ambient: float = 12.0,
    noise: float = 2.0,
    textured: bool = False,
    fan_samples: int | None = None,
    seed: int = 0,
) -> LaserScan:
    """Render laser stripe images of ``scene`` moved by ``motion`` past ``sensor``.

    Args:
        scene: the object, in its own frame (metres).
        sensor: default :func:`laser_sensor` (seed 004).
        motion: default :func:`sweep_motion` (a linear stage across the object).
        n_images: number of images.
        ambient: brightness of a white surface under the dim ambient light, digital numbers.
        noise: Gaussian sensor noise, digital numbers.
        textured: modulate the stripe by the scene albedo (grey); default a uniform matte
            surface (reflectance 0.9), like seed 004's metal ball.
        fan_samples: rays per plane for the ground truth (default 3 per image row).
        seed: seeds the noise.
    """
    sen = laser_sensor() if sensor is None else sensor
    if isinstance(n_images, bool) or not isinstance(n_images, int) or n_images < 1:
        raise ValidationError(f"`n_images` must be an integer >= 1, got {n_images!r}")
    mot = sweep_motion(scene, sen, n_images=n_images) if motion is None else motion
    cam = sen.camera
    h, w = cam.height, cam.width
    count = 3 * h if fan_samples is None else int(fan_samples)
    rng = np.random.default_rng(seed)
    pix = pixel_grid(w, h)
    o_cam, d_cam = camera_rays(cam, pix)
    images, all_pts, all_pix, all_idx, poses = [], [], [], [], []
    for k in range(n_images):
        pose = mot.pose(k)
        inv = pose.inverse()
        poses.append(pose)
        # Camera rays in the object frame.
        hits = cast_rays(scene, rows_times(o_cam, inv.R.T) + inv.t, rows_times(d_cam, inv.R.T))
        value = np.zeros(len(pix))
        hit = hits.hit
        p_obj = hits.points[hit]
        refl = (
            scene.albedo_linear(p_obj, labels=hits.part[hit]).mean(axis=1)
            if textured
            else np.full(len(p_obj), 0.9)
        )
        value[hit] = ambient * refl
        p_cam = rows_times(p_obj, pose.R.T) + pose.t
        n_cam = rows_times(hits.normals[hit], pose.R.T)
        for plane in sen.planes:
            delta = plane.signed_distance(p_cam)
            near = np.flatnonzero(np.abs(delta) < 5.0 * sen.sigma)
            if not len(near):
                continue
            src = np.asarray(plane.origin)
            lit = visible_from(scene, inv.apply(src[None])[0], p_obj[near], tol=1e-6)
            to_src = src - p_cam[near]
            to_src /= np.linalg.norm(to_src, axis=1, keepdims=True)
            cos = np.maximum(np.einsum("ij,ij->i", to_src, n_cam[near]), 0.0)
            stripe = sen.peak * refl[near] * cos * np.exp(-0.5 * (delta[near] / sen.sigma) ** 2)
            idx = np.flatnonzero(hit)[near]
            value[idx] += np.where(lit, stripe, 0.0)
        value += rng.normal(0.0, noise, size=value.shape) if noise else 0.0
        images.append(np.clip(np.round(value), 0, 255).astype(np.uint8).reshape(h, w))
        # Ground truth: the lit points along a dense fan, kept where the camera sees them.
        pts_k, pix_k, idx_k = [], [], []
        cam_obj = cam.replace(R=pose.R, t=pose.t)  # object frame -> camera frame
        for j, plane in enumerate(sen.planes):
            dirs = _fan(plane, cam, count)
            src = np.broadcast_to(np.asarray(plane.origin), dirs.shape)
            fan = cast_rays(scene, inv.apply(src), inv.apply_vectors(dirs))
            lit_pts = fan.points[fan.hit]
            seen, uv = visible_in_camera(scene, cam_obj, lit_pts, tol=1e-6)
            pts_k.append(pose.apply(lit_pts[seen]))
            pix_k.append(uv[seen])
            idx_k.append(np.full(int(seen.sum()), j, np.int64))
        all_pts.append(np.concatenate(pts_k))
        all_pix.append(np.concatenate(pix_k))
        all_idx.append(np.concatenate(idx_k))
    return LaserScan(
        np.stack(images), sen, mot, tuple(poses), tuple(all_pts), tuple(all_pix), tuple(all_idx)
    )
