"""Raycasting a :class:`~meshwright.rgbd.tsdf.TSDFVolume`: the model maps that frame-to-model
tracking (KinectFusion) aligns each new frame to.

Per pixel (numba, parallel over rows) a ray marches from the nearest allocated block the pixel's
tile sees, jumps over missing blocks, steps ``max(tsdf * trunc, voxel)`` through observed
voxels and stops at the first + to - change of the tsdf; the crossing is refined by the secant of
trilinear values, the normal is the normalised gradient of the trilinear interpolant (pointing
to the free side, towards the camera). Kernels: :mod:`meshwright.rgbd._raycast_kernels`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from meshwright.core.checks import frozen
from meshwright.core.errors import ValidationError
from meshwright.rgbd import _raycast_kernels as rk

if TYPE_CHECKING:  # pragma: no cover
    from meshwright.rgbd.tsdf import TSDFVolume


@dataclass(frozen=True, eq=False)
class RaycastMaps:
    """What a camera sees of the model, in the camera frame of the pose it was rendered from.

    Attributes:
        depth: (h, w) float32 depth along the optical axis, metres; 0 where the ray missed.
        vertex: (h, w, 3) float32 surface points in the camera frame, metres; NaN where missed.
        normal: (h, w, 3) float32 unit normals in the camera frame (towards the camera);
            NaN where missed.
        color: (h, w, 3) uint8 RGB of the surface (0 where missed), or None (no colour kept).
        valid: (h, w) bool, True where the ray hit the surface.
    """

    depth: np.ndarray
    vertex: np.ndarray
    normal: np.ndarray
    color: np.ndarray | None
    valid: np.ndarray

    def __post_init__(self) -> None:
        for name in ("depth", "vertex", "normal", "color", "valid"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, frozen(np.asarray(value)))

    @property
    def shape(self) -> tuple[int, int]:
        """(h, w)."""
        return (int(self.depth.shape[0]), int(self.depth.shape[1]))


def _size(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < 1:
        raise ValidationError(f"`{name}` must be an integer >= 1 pixels, got {value!r}")
    return int(value)


def raycast_volume(
    volume: TSDFVolume,
    fxyc: tuple[float, float, float, float],
    cam_to_world: np.ndarray,
    width: int,
    height: int,
    *,
    min_depth: float = 0.2,
    max_depth: float = 4.0,
) -> RaycastMaps:
    """Raycast ``volume`` (checked intrinsics ``fxyc``, checked camera-to-world pose)."""
    w, h = _size(width, "width"), _size(height, "height")
    lo, hi = float(min_depth), float(max_depth)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ValidationError(
            f"`min_depth` and `max_depth` must satisfy 0 < min_depth < max_depth, got "
            f"{min_depth!r}, {max_depth!r}"
        )
    fx, fy, cx, cy = fxyc
    depth = np.zeros((h, w), dtype=np.float32)
    vertex = np.full((h, w, 3), np.nan, dtype=np.float32)
    normal = np.full((h, w, 3), np.nan, dtype=np.float32)
    rgb = np.zeros((h, w, 3), dtype=np.uint8)
    valid = np.zeros((h, w), dtype=np.bool_)
    grid, origin, tsdf, weight, color, coords = volume._state()
    minval = volume._minval
    if len(coords):
        Rcw = np.ascontiguousarray(cam_to_world[:3, :3])
        C = cam_to_world[:3, 3].copy()
        Rwc = np.ascontiguousarray(Rcw.T)
        twc = -Rwc @ C
        zmin, zmax = rk.depth_ranges(
            coords, minval, len(coords), Rwc, twc, fx, fy, cx, cy, w, h, volume.block_size, lo, hi
        )
        rk.raycast_kernel(
            grid, origin, volume._shift, tsdf, weight, color, minval, volume.color, Rcw, C,
            fx, fy, cx, cy, w, h, volume.voxel, volume.trunc, zmin, zmax, lo, hi,
            depth, vertex, normal, rgb, valid,
        )  # fmt: skip
    return RaycastMaps(depth, vertex, normal, rgb if volume.color else None, valid)
