"""Synthetic control-point scenes shared by the DLT, refinement, resection and CLI tests.

The reference configuration (the tolerances in the tests are stated for it): 60 control points
uniform in a 0.4 m cube at the origin, 5 cameras at 0.6 m from it (azimuths 0, +-60, 150, -140
deg, elevations 30-45 deg) looking at its centre, 640 x 480 px, fx = 500 px (a 65 deg lens),
fy = 502.5 px, principal point (322, 236) px.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from meshwright.core.camera import Camera
from meshwright.core.observations import ControlPoints, Observations
from meshwright.synth import intrinsics, look_at

VIEWS = ((0.0, 30.0), (60.0, 40.0), (-60.0, 40.0), (150.0, 35.0), (-140.0, 45.0))
DISTORTION = (-0.1, 0.05, 0.001, -0.001, 0.0)


def scene_cameras(
    *,
    distance: float = 0.6,
    fx: float = 500.0,
    dist: Sequence[float] | None = None,
    views: Sequence[tuple[float, float]] = VIEWS,
) -> list[Camera]:
    """The reference cameras (``dist`` = Brown coefficients, default none)."""
    base = intrinsics(640, 480, fx=fx, fy=1.005 * fx, cx=322.0, cy=236.0, dist=dist)
    cams = []
    for i, (az, el) in enumerate(views):
        a, e = np.radians(az), np.radians(el)
        eye = distance * np.array([np.sin(a) * np.cos(e), -np.cos(a) * np.cos(e), np.sin(e)])
        cams.append(look_at(base, eye, (0.0, 0.0, 0.0), name=f"cam{i}"))
    return cams


def scene_points(n: int = 60, *, side: float = 0.4, seed: int = 0) -> np.ndarray:
    """(n, 3) control points uniform in a cube of ``side`` metres centred at the origin."""
    return np.random.default_rng(seed).uniform(-side / 2, side / 2, (n, 3))


def observe(
    cameras: Sequence[Camera], points: np.ndarray, *, noise: float = 0.0, seed: int = 1
) -> tuple[ControlPoints, Observations]:
    """Control points and their projections in every camera plus Gaussian noise (pixels)."""
    rng = np.random.default_rng(seed)
    uv = np.stack([c.project(points) for c in cameras])
    if noise:
        uv = uv + rng.normal(0.0, noise, uv.shape)
    obs = Observations.from_arrays(uv, camera_names=[c.name for c in cameras])
    return ControlPoints(obs.point_names, points, unit="m"), obs


def rotation_error_deg(R: np.ndarray, R_true: np.ndarray) -> float:
    """Angle of ``R R_trueᵀ`` in degrees."""
    return float(np.degrees(Rotation.from_matrix(R @ R_true.T).magnitude()))
