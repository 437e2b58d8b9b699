"""Render a :class:`~meshwright.synth.scene.Scene` through a camera, with exact ground truth.

Each pixel centre ``(u, v)`` of the *distorted* image is undistorted with
``Camera.pixels_to_normalized`` (Newton, ~1e-12) and cast as a ray, so images are rendered
through the lens distortion exactly. Per pixel the rendering returns the colour image and the
ground truth of the surface seen at the pixel centre: depth (camera z), world point, normal,
part label and albedo. ``camera.project(rendering.points[v, u])`` gives back ``(u, v)``.

Radiometry (linear, view-independent, so all cameras see the same radiance)::

    radiance = albedo * (ambient + diffuse * max(0, n . l) * [not in shadow])
    value    = 255 * clip(exposure * white_balance * radiance, 0, 1) ** (1 / gamma) + N(0, noise²)

rounded to uint8 (see :func:`expose` and its inverse :func:`linearize`). ``supersample = s``
averages s x s radiance samples per pixel (box filter) before exposure; the geometry stays that
of the pixel centre.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, check_positive, frozen
from meshwright.core.errors import ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.synth.parts import as_tuple, rows_times
from meshwright.synth.raycast import RayHits, cast_rays
from meshwright.synth.scene import Scene


@dataclass(frozen=True)
class Lighting:
    """A directional light plus ambient light.

    Attributes:
        direction: (3,) towards the light, world frame (normalised on construction).
        ambient: ambient term (fraction of the albedo).
        diffuse: Lambertian term at normal incidence.
        shadows: cast shadow rays (one more ray per pixel).
    """

    direction: tuple[float, float, float] = (0.35, -0.45, 0.82)
    ambient: float = 0.35
    diffuse: float = 0.65
    shadows: bool = False

    def __post_init__(self) -> None:
        d = np.array(as_tuple(self.direction, "direction", 3))
        if np.linalg.norm(d) == 0:
            raise ValidationError("`direction` must not be zero")
        d /= np.linalg.norm(d)
        object.__setattr__(self, "direction", (float(d[0]), float(d[1]), float(d[2])))
        for name in ("ambient", "diffuse"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise ValidationError(f"`{name}` must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, v)


#: The default light: from above, slightly from -y and +x; ambient 0.35, diffuse 0.65.
DEFAULT_LIGHTING = Lighting()


def shading(
    scene: Scene, points: Any, normals: Any, *, lighting: Lighting = DEFAULT_LIGHTING
) -> np.ndarray:
    """(n,) float64 light factor ``ambient + diffuse * max(0, n . l)`` (shadows if enabled).

    Args:
        points: (n, 3) float64 surface points, metres (used for shadow rays).
        normals: (n, 3) float64 unit normals.
    """
    pts = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    nrm = check_array(normals, "normals", shape=(len(pts), 3), dtype=np.float64)
    light = np.asarray(lighting.direction)
    cos = np.maximum(rows_times(nrm, light), 0.0)
    if lighting.shadows and len(pts):
        lit = np.flatnonzero(cos > 0)
        origin = pts[lit] + 1e-6 * nrm[lit]
        blocked = cast_rays(scene, origin, np.broadcast_to(light, origin.shape)).hit
        cos[lit[blocked]] = 0.0
    return lighting.ambient + lighting.diffuse * cos


def radiance(
    scene: Scene,
    hits: RayHits,
    *,
    lighting: Lighting = DEFAULT_LIGHTING,
    background: Any = (0, 0, 0),
) -> tuple[np.ndarray, np.ndarray]:
    """Linear radiance of ray hits (``background`` where nothing is hit) and the albedo.

    Returns:
        (n, 3) float64 radiance and (n, 3) float64 linear albedo (0 where nothing is hit).
    """
    out = np.tile(np.asarray(as_tuple(background, "background", 3)), (len(hits.t), 1))
    alb = np.zeros((len(hits.t), 3))
    hit = hits.hit
    if hit.any():
        alb[hit] = scene.albedo_linear(hits.points[hit], labels=hits.part[hit])
        light = shading(scene, hits.points[hit], hits.normals[hit], lighting=lighting)
        out[hit] = alb[hit] * light[:, None]
    return out, alb


def expose(
    radiance: np.ndarray,
    *,
    exposure: float = 1.0,
    gamma: float = 1.0,
    white_balance: Any = (1.0, 1.0, 1.0),
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Linear radiance (..., 3) to uint8 pixel values (see the module docstring).

    ``noise`` is the standard deviation of additive Gaussian sensor noise in digital numbers
    (0..255), drawn from ``rng``.
    """
    gain = check_positive(exposure, "exposure") * np.asarray(
        as_tuple(white_balance, "white_balance", 3)
    )
    g = check_positive(gamma, "gamma")
    value = 255.0 * np.clip(radiance * gain, 0.0, 1.0) ** (1.0 / g)
    if noise:
        if rng is None:
            raise ValidationError("`rng` is needed when `noise` > 0")
        value = value + rng.normal(0.0, float(noise), size=value.shape)
    return np.clip(np.round(value), 0, 255).astype(np.uint8)


def linearize(
    values: Any, *, exposure: float = 1.0, gamma: float = 1.0, white_balance: Any = (1.0, 1.0, 1.0)
) -> np.ndarray:
    """Invert :func:`expose` (noise and clipping aside): uint8 (..., 3) to linear radiance."""
    v = np.asarray(values, dtype=np.float64) / 255.0
    gain = check_positive(exposure, "exposure") * np.asarray(
        as_tuple(white_balance, "white_balance", 3)
    )
    return v ** check_positive(gamma, "gamma") / gain


def pixel_grid(width: int, height: int) -> np.ndarray:
    """(h * w, 2) float64 pixel centres (u, v), row by row (index ``v * w + u``)."""
    v, u = np.mgrid[0:height, 0:width]
    return np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)


def camera_rays(camera: Camera, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rays (origins, unit directions), (n, 3) each, through (n, 2) distorted pixels.

    Pixels where the distortion cannot be inverted get zero directions (they hit nothing).
    """
    xy = camera.pixels_to_normalized(pixels)
    d_cam = np.column_stack([xy, np.ones(len(xy))])
    bad = ~np.isfinite(d_cam).all(axis=1)
    d_cam[bad] = 0.0
    d = rows_times(d_cam, camera.R)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    d = np.divide(d, norm, out=np.zeros_like(d), where=norm > 0)
    return np.broadcast_to(camera.center, d.shape).copy(), d


@dataclass(frozen=True, eq=False)
class Rendering:
    """An image and the ground truth behind every pixel centre.

    Attributes:
        image: (h, w, 3) uint8 RGB.
        depth: (h, w) float64 camera z of the surface, metres; 0 where no surface.
        points: (h, w, 3) float64 world points; NaN where no surface.
        normals: (h, w, 3) float64 outward unit normals (world); NaN where no surface.
        labels: (h, w) int64 part index; -1 where no surface.
        albedo: (h, w, 3) uint8 albedo of the surface at the pixel centre.
        camera: the camera that took it.
        meta: exposure settings.
    """

    image: np.ndarray
    depth: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    labels: np.ndarray
    albedo: np.ndarray
    camera: Camera
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("image", "depth", "points", "normals", "labels", "albedo"):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name))))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    @property
    def mask(self) -> np.ndarray:
        """(h, w) bool: a surface is seen at the pixel centre."""
        return self.labels >= 0

    def to_pointcloud(self) -> PointCloud:
        """The seen surface points (world, metres) with image colours, normals, ``part`` and
        ``pixel_index`` (flat index ``v * w + u``) attributes."""
        m = self.mask.ravel()
        return PointCloud(
            self.points.reshape(-1, 3)[m],
            self.image.reshape(-1, 3)[m],
            self.normals.reshape(-1, 3)[m],
            {"part": self.labels.ravel()[m], "pixel_index": np.flatnonzero(m).astype(np.int64)},
            unit="m",
        )


def render(
    scene: Scene,
    camera: Camera,
    *,
    lighting: Lighting = DEFAULT_LIGHTING,
    exposure: float = 1.0,
    gamma: float = 1.0,
    white_balance: Any = (1.0, 1.0, 1.0),
    noise: float = 0.0,
    supersample: int = 1,
    background: Any = (0.0, 0.0, 0.0),
    seed: int = 0,
) -> Rendering:
    """Ray-cast ``scene`` through ``camera`` (see the module docstring for the model).

    Args:
        scene: the scene (world frame, metres).
        camera: intrinsics, distortion and pose; the image is ``camera.height x camera.width``.
        lighting: light direction, ambient/diffuse terms, shadows.
        exposure, gamma, white_balance: the exposure model of :func:`expose`.
        noise: Gaussian sensor noise, standard deviation in digital numbers.
        supersample: s x s radiance samples per pixel (anti-aliasing); 1 = pixel centre only.
        background: linear radiance where rays hit nothing.
        seed: seed of the sensor noise.

    Returns:
        Rendering with the image and per-pixel ground truth.
    """
    if not isinstance(camera, Camera):
        raise ValidationError(f"`camera` must be a Camera, got {type(camera).__name__}")
    if isinstance(supersample, bool) or not isinstance(supersample, int) or supersample < 1:
        raise ValidationError(f"`supersample` must be an integer >= 1, got {supersample!r}")
    w, h = camera.width, camera.height
    pix = pixel_grid(w, h)
    o, d = camera_rays(camera, pix)
    hits = cast_rays(scene, o, d)
    rad, alb = radiance(scene, hits, lighting=lighting, background=background)
    if supersample > 1:
        s = supersample
        offsets = (np.arange(s) + 0.5) / s - 0.5
        rad = np.zeros((len(pix), 3))
        for dv in offsets:
            for du in offsets:
                o2, d2 = camera_rays(camera, pix + np.array([du, dv]))
                sub, _ = radiance(
                    scene, cast_rays(scene, o2, d2), lighting=lighting, background=background
                )
                rad += sub
        rad /= s * s
    rng = np.random.default_rng(seed)
    image = expose(
        rad, exposure=exposure, gamma=gamma, white_balance=white_balance, noise=noise, rng=rng
    )
    hit = hits.hit
    depth = np.zeros(len(pix))
    if hit.any():
        depth[hit] = rows_times(hits.points[hit] - camera.center, camera.R[2])
    albedo = np.round(255.0 * alb).astype(np.uint8)
    return Rendering(
        image=image.reshape(h, w, 3),
        depth=depth.reshape(h, w),
        points=hits.points.reshape(h, w, 3),
        normals=hits.normals.reshape(h, w, 3),
        labels=hits.part.reshape(h, w),
        albedo=albedo.reshape(h, w, 3),
        camera=camera,
        meta={
            "exposure": float(exposure),
            "gamma": float(gamma),
            "white_balance": tuple(float(x) for x in as_tuple(white_balance, "white_balance", 3)),
            "noise": float(noise),
            "supersample": supersample,
        },
    )
