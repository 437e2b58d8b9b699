"""Exact ray casting against a :class:`~meshwright.synth.scene.Scene`, and visibility tests.

Every part is intersected in float64 by its own closed form (plane, sphere, box slabs); face
reliefs by a float32 Open3D ``RaycastingScene`` on a fine triangulation refined by Newton's
method on the analytic height field. The nearest hit over all parts wins. Hit distances are
exact to ~1e-12 m (the render tests check the sphere against the closed form to 1e-6 m).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, check_positive, frozen
from meshwright.synth.scene import Scene


@dataclass(frozen=True, eq=False)
class RayHits:
    """First hits of n rays.

    Attributes:
        t: (n,) float64 distance along the unit ray direction, metres; inf where nothing is hit.
        part: (n,) int64 label of the part hit (index into ``scene.parts``), -1 where none.
        points: (n, 3) float64 hit points, metres; NaN where nothing is hit.
        normals: (n, 3) float64 outward unit normals at the hits; NaN where nothing is hit.
    """

    t: np.ndarray
    part: np.ndarray
    points: np.ndarray
    normals: np.ndarray

    def __post_init__(self) -> None:
        for name in ("t", "part", "points", "normals"):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name))))

    @property
    def hit(self) -> np.ndarray:
        """(n,) bool: the ray hit a surface."""
        return self.part >= 0


def cast_rays(scene: Scene, origins: Any, directions: Any) -> RayHits:
    """Cast rays and return their first hits.

    Args:
        scene: the scene.
        origins: (n, 3) float64 ray origins, metres.
        directions: (n, 3) float64 directions (normalised here; zero rows hit nothing).

    Returns:
        RayHits with (n,) distances along the normalised directions.
    """
    o = np.array(check_array(origins, "origins", shape=(None, 3), dtype=np.float64))
    d = np.array(
        check_array(directions, "directions", shape=(len(o), 3), dtype=np.float64, finite=False)
    )
    length = np.linalg.norm(d, axis=1)
    good = np.isfinite(length) & (length > 0)
    d[good] /= length[good, None]
    d[~good] = 0.0
    n = len(o)
    best_t = np.full(n, np.inf)
    best_part = np.full(n, -1, dtype=np.int64)
    best_n = np.full((n, 3), np.nan)
    idx = np.flatnonzero(good)
    for i, part in enumerate(scene.parts):
        if not len(idx):
            break
        t, nrm = part.intersect(o[idx], d[idx])
        closer = t < best_t[idx]
        sel = idx[closer]
        best_t[sel] = t[closer]
        best_part[sel] = i
        best_n[sel] = nrm[closer]
    pts = np.where(
        best_part[:, None] >= 0, o + np.where(np.isfinite(best_t), best_t, 0)[:, None] * d, np.nan
    )
    return RayHits(best_t, best_part, pts, best_n)


def visible_from(scene: Scene, origin: Any, points: Any, *, tol: float = 1e-6) -> np.ndarray:
    """(n,) bool: the segment from ``origin`` to each point is not blocked by the scene.

    Args:
        origin: (3,) or (n, 3) float64 viewpoints (camera centre, laser source), metres.
        points: (n, 3) float64 points on the scene's surface, metres.
        tol: how much nearer than the point (metres) a hit may be and still count as the point.
    """
    pts = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    org = np.broadcast_to(np.asarray(origin, dtype=np.float64), pts.shape)
    tol = check_positive(tol, "tol")
    d = pts - org
    dist = np.linalg.norm(d, axis=1)
    hits = cast_rays(scene, org, d)
    return hits.t >= dist - tol


def visible_in_camera(
    scene: Scene, camera: Camera, points: Any, *, tol: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """Which surface points a camera sees: in front, inside the image and not occluded.

    Args:
        camera: the camera (distortion included).
        points: (n, 3) float64 points on the scene's surface, metres.
        tol: occlusion tolerance, metres (points must lie on the analytic surface to ~tol).

    Returns:
        (n,) bool visibility and (n, 2) float64 projected pixels (NaN behind the camera).
    """
    pts = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    uv, z = camera.project(pts, return_depth=True)
    ok = (z > 0) & camera.in_image(uv)
    # Distortion models fold over far outside the image: keep only pixels that map back.
    if ok.any() and np.any(camera.dist):
        back = camera.pixels_to_normalized(uv[ok])
        pc = camera.world_to_camera(pts[ok])
        ok[np.flatnonzero(ok)] = np.all(np.abs(back - pc[:, :2] / pc[:, 2:]) < 1e-9, axis=1)
    if ok.any():
        ok[np.flatnonzero(ok)] = visible_from(scene, camera.center, pts[ok], tol=tol)
    return ok, uv
