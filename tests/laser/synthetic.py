"""Shared synthetic laser-plane set-up for tests/laser: seed 004's sensor (synth.laser), a board
at several poses crossed by the light plane, and the exact stripe pixels on it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from meshwright.calib.board import CalibrationBoard
from meshwright.core.camera import Camera
from meshwright.core.transform import RigidTransform
from meshwright.synth.laser import laser_sensor

BOARD = CalibrationBoard((9, 6), 0.02, "chessboard")


@dataclass(frozen=True, eq=False)
class Stripe:
    """Stand-in for ``StripePoints`` (the fields the plane and triangulation read)."""

    uv: np.ndarray
    sigma: np.ndarray
    confidence: np.ndarray
    stripe: np.ndarray


def sensor() -> tuple[Camera, np.ndarray, float]:
    """The camera (with distortion) and the true plane ``n·x + d = 0`` (d < 0), metres."""
    s = laser_sensor(dist=(-0.15, 0.05, 0.0, 0.0, 0.0))
    c = s.planes[0].coefficients
    n, d = c[:3], float(c[3])
    if d > 0:
        n, d = -n, -d
    return s.camera, n, d


def board_poses(n_views: int = 8, *, seed: int = 0) -> list[RigidTransform]:
    """Board-to-camera poses around 0.3 m depth, tilted up to ~35 deg, the grid centred on the
    optical axis (so the laser plane crosses it)."""
    rng = np.random.default_rng(seed)
    centre = np.array([4 * 0.02, 2.5 * 0.02, 0.0])
    out = []
    for _ in range(n_views):
        R = Rotation.from_rotvec(rng.uniform(-0.6, 0.6, 3) * [1, 1, 0.3]).as_matrix()
        c_cam = np.array(
            [rng.uniform(-0.02, 0.02), rng.uniform(-0.03, 0.03), rng.uniform(0.26, 0.34)]
        )
        out.append(RigidTransform(R, c_cam - R @ centre))
    return out


def stripe_on_board(
    camera: Camera,
    n: np.ndarray,
    d: float,
    pose: RigidTransform,
    *,
    sigma: float = 0.0,
    rng: np.random.Generator | None = None,
) -> tuple[Stripe, np.ndarray]:
    """The laser line on the board, one point per image row (a vertical stripe scanned by rows,
    error along u): exact 3D points (camera frame) and their pixels plus N(0, sigma) on u."""
    nb = pose.R[:, 2]
    db = -float(nb @ pose.t)
    direction = np.cross(n, nb)
    direction /= np.linalg.norm(direction)
    A = np.stack([n, nb, direction])
    p0 = np.linalg.solve(A, [-d, -db, 0.0])
    s = np.linspace(-0.2, 0.2, 4001)
    X = p0 + s[:, None] * direction
    Xb = (X - pose.t) @ pose.R
    obj = BOARD.object_points()
    inside = np.all((Xb[:, :2] >= obj[:, :2].min(0)) & (Xb[:, :2] <= obj[:, :2].max(0)), axis=1)
    X = X[inside]
    uv = camera.project(X)
    X = X[camera.in_image(uv)]
    uv = uv[camera.in_image(uv)]
    # one point per row: resample at integer rows along the line
    order = np.argsort(uv[:, 1])
    uv, X = uv[order], X[order]
    rows = np.arange(np.ceil(uv[0, 1]), np.floor(uv[-1, 1]) + 1)
    t = np.interp(rows, uv[:, 1], np.arange(len(uv)))
    k = np.clip(np.floor(t).astype(int), 0, len(uv) - 2)
    f = (t - k)[:, None]
    X = X[k] * (1 - f) + X[k + 1] * f
    uv = camera.project(X)  # exact pixels of the resampled points (rows to ~1e-6 px)
    if sigma > 0:
        assert rng is not None
        uv = uv + np.column_stack([rng.normal(0.0, sigma, len(uv)), np.zeros(len(uv))])
    m = len(uv)
    return Stripe(uv, np.full(m, sigma), np.ones(m), np.zeros(m, np.int64)), X


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = abs(float(a @ b)) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(min(c, 1.0))))
