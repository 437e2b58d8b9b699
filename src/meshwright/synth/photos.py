"""Photos of a scene from several directions with known cameras, different exposures and
3D control points (seed 002: texture mapping by multi-image blending; seed 000: resection).

Each photo ``i`` is rendered with its own exposure model (:func:`~meshwright.synth.render.expose`):
gain ``gains[i]``, gamma ``gammas[i]`` and white balance ``white_balance[i]`` (per channel), so
the same surface point has different pixel values in different photos while its radiance is the
same (Lambertian light: view-independent). ``linearize(photo, exposure=gains[i], ...)`` undoes it.

Control points are 3D points on the surface: the face's named landmarks (nose tip, eye centres,
mouth corners, ...: 18 of them, as seed 002 marks) when the scene has a face relief, then
random visible surface points. Their projections in every photo are exact (distortion
included), plus optional Gaussian pixel noise; a point a photo does not see (outside the image,
behind the camera or occluded, checked by ray casting) is NaN there, the seed's "null".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import ValidationError
from meshwright.synth.face import FaceRelief
from meshwright.synth.raycast import visible_in_camera
from meshwright.synth.render import DEFAULT_LIGHTING, Lighting, render
from meshwright.synth.scene import Scene
from meshwright.synth.viewpoints import intrinsics, view_from


@dataclass(frozen=True, eq=False)
class PhotoSet:
    """Photos, their cameras and exposures, and control points with their projections.

    Attributes:
        images: n (h_i, w_i, 3) uint8 photos.
        cameras: n posed cameras (true K, distortion, R, t).
        gains: (n,) float64 exposure gains.
        gammas: (n,) float64 gammas.
        white_balance: (n, 3) float64 per-channel gains.
        control_points: (k, 3) float64 control points on the surface, world metres.
        control_names: k names (landmark names, ``point_07`` for random points).
        control_parts: (k,) int64 part label of each control point.
        observations: (n, k, 2) float64 observed pixels (with ``pixel_noise``); NaN where
            photo i does not see point j.
        observations_true: (n, k, 2) float64 exact projections; NaN where not seen.
        pixel_noise: standard deviation of the noise on ``observations``, pixels.
    """

    images: tuple[np.ndarray, ...]
    cameras: tuple[Camera, ...]
    gains: np.ndarray
    gammas: np.ndarray
    white_balance: np.ndarray
    control_points: np.ndarray
    control_names: tuple[str, ...]
    control_parts: np.ndarray
    observations: np.ndarray
    observations_true: np.ndarray
    pixel_noise: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "images", tuple(frozen(np.asarray(a)) for a in self.images))
        for name in (
            "gains",
            "gammas",
            "white_balance",
            "control_points",
            "control_parts",
            "observations",
            "observations_true",
        ):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name))))

    @property
    def visible(self) -> np.ndarray:
        """(n, k) bool: photo i sees control point j."""
        return np.isfinite(self.observations_true[:, :, 0])

    def __len__(self) -> int:
        return len(self.images)


def default_photo_cameras(
    scene: Scene, *, n_photos: int = 5, width: int = 640, height: int = 480, distance: float = 0.6
) -> tuple[Camera, ...]:
    """Cameras around the scene's face (or its objects): one from the front (above), then
    left, right, below (chin side) and above (forehead side) at 40 deg from the front, then
    more around at 55 deg; fx = 1.4 w (a 39 deg lens)."""
    fi = scene.find("face")
    if fi >= 0:
        face = scene.parts[fi]
        assert isinstance(face, FaceRelief)
        target = np.array([face.center[0], face.center[1], face.base + 0.5 * face.height])
        yaw = np.degrees(face.yaw)
    else:
        target, yaw = scene.center(), 0.0
    cam = intrinsics(width, height, fx=1.4 * width, dist=(-0.05, 0.01, 0.0, 0.0, 0.0))
    views = [(0.0, 90.0), (-90.0, 50.0), (90.0, 50.0), (0.0, 50.0), (180.0, 50.0)]
    k = 0
    while len(views) < n_photos:
        views.append((45.0 + 90.0 * k + 30.0 * (k // 4), 35.0))
        k += 1
    return tuple(
        view_from(
            cam,
            target,
            distance=distance,
            azimuth_deg=az + yaw,
            elevation_deg=el,
            name=f"photo_{i:02d}",
        )
        for i, (az, el) in enumerate(views[:n_photos])
    )


def _control_points(
    scene: Scene, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, list[str], np.ndarray]:
    pts, names, parts = [], [], []
    fi = scene.find("face")
    if fi >= 0:
        face = scene.parts[fi]
        assert isinstance(face, FaceRelief)
        for name, p in list(face.landmarks().items())[:count]:
            pts.append(p)
            names.append(name)
            parts.append(fi)
    extra = count - len(pts)
    if extra > 0:
        # Random points on the objects (the face, sphere, box) rather than the wide ground.
        cloud = scene.sample_surface(max(50 * extra, 500), seed=int(rng.integers(2**31)))
        lab = cloud.attributes["part"]
        objects = [i for i, p in enumerate(scene.parts) if p.kind != "ground"] or [0]
        pool = np.flatnonzero(np.isin(lab, objects))
        pick = rng.choice(pool, size=extra, replace=len(pool) < extra)
        for idx in pick:
            pts.append(cloud.points[idx])
            names.append(f"point_{len(names):02d}")
            parts.append(int(lab[idx]))
    return np.array(pts).reshape(-1, 3), names, np.array(parts, dtype=np.int64)


def photo_set(
    scene: Scene,
    cameras: Sequence[Camera] | None = None,
    *,
    n_photos: int = 5,
    gains: Sequence[float] | None = None,
    gammas: Sequence[float] | None = None,
    white_balance: Sequence[Sequence[float]] | None = None,
    n_control: int = 18,
    pixel_noise: float = 0.0,
    image_noise: float = 1.0,
    lighting: Lighting = DEFAULT_LIGHTING,
    supersample: int = 1,
    seed: int = 0,
) -> PhotoSet:
    """Render photos of ``scene`` with per-photo exposure and project control points.

    Args:
        scene: the scene (metres).
        cameras: posed cameras; default :func:`default_photo_cameras` (``n_photos``).
        gains, gammas: (n,) per photo; default: photo 0 at (1, 1), the others drawn from
            U(0.7, 1.3) and U(0.85, 1.15).
        white_balance: (n, 3) per photo; default photo 0 at (1, 1, 1), others U(0.9, 1.1).
        n_control: number of control points (landmarks first, then random surface points).
        pixel_noise: Gaussian noise on the observed control point pixels, pixels.
        image_noise: Gaussian sensor noise of the photos, digital numbers.
        lighting, supersample: see :func:`~meshwright.synth.render.render`.
        seed: seeds exposures, control points and all noise.
    """
    cams = default_photo_cameras(scene, n_photos=n_photos) if cameras is None else tuple(cameras)
    n = len(cams)
    if n == 0:
        raise ValidationError("`cameras` must hold at least one camera")
    if isinstance(n_control, bool) or not isinstance(n_control, int) or n_control < 0:
        raise ValidationError(f"`n_control` must be an integer >= 0, got {n_control!r}")
    rng = np.random.default_rng(seed)
    g = rng.uniform(0.7, 1.3, n)
    gm = rng.uniform(0.85, 1.15, n)
    wb = rng.uniform(0.9, 1.1, (n, 3))
    g[0], gm[0], wb[0] = 1.0, 1.0, 1.0
    g = g if gains is None else check_array(gains, "gains", shape=(n,), dtype=np.float64)
    gm = gm if gammas is None else check_array(gammas, "gammas", shape=(n,), dtype=np.float64)
    wb = (
        wb
        if white_balance is None
        else check_array(white_balance, "white_balance", shape=(n, 3), dtype=np.float64)
    )
    if np.any(np.asarray(g) <= 0) or np.any(np.asarray(gm) <= 0) or np.any(np.asarray(wb) <= 0):
        raise ValidationError("`gains`, `gammas` and `white_balance` must be > 0")
    images = []
    for i, cam in enumerate(cams):
        if not isinstance(cam, Camera):
            raise ValidationError(f"`cameras[{i}]` must be a Camera, got {type(cam).__name__}")
        r = render(
            scene,
            cam,
            lighting=lighting,
            exposure=float(g[i]),
            gamma=float(gm[i]),
            white_balance=tuple(wb[i]),
            noise=image_noise,
            supersample=supersample,
            seed=int(rng.integers(2**31)),
        )
        images.append(r.image)
    pts, names, parts = _control_points(scene, n_control, rng)
    obs_true = np.full((n, len(pts), 2), np.nan)
    for i, cam in enumerate(cams):
        if len(pts):
            seen, uv = visible_in_camera(scene, cam, pts, tol=1e-6)
            obs_true[i, seen] = uv[seen]
    obs = obs_true + (rng.normal(0.0, pixel_noise, obs_true.shape) if pixel_noise else 0.0)
    return PhotoSet(
        tuple(images),
        cams,
        np.asarray(g),
        np.asarray(gm),
        np.asarray(wb),
        pts,
        tuple(names),
        parts,
        obs,
        obs_true,
        float(pixel_noise),
    )
