"""Organised-grid meshing of a depth frame: neighbouring pixels become triangles.

Each 2 x 2 block of valid pixels gives two triangles; a triangle is dropped when the depths of
its corners differ by more than ``max_jump`` (a depth discontinuity: an occluding edge, not a
surface). This is the classic range-image triangulation (the "grid meshing" of seeds 001/004);
written by hand because it is ten lines of numpy and no library does exactly this on a
meshwright ``RGBDFrame``.
"""

from __future__ import annotations

import numpy as np

from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.frames import RGBDFrame
from meshwright.core.mesh import Mesh


def depth_frame_to_mesh(
    frame: RGBDFrame, *, max_jump: float = 0.02, relative_jump: float = 0.03
) -> Mesh:
    """Triangulate the valid pixels of a depth frame in world coordinates.

    Args:
        frame: depth (h, w) metres (0 = missing), optional colour, posed camera.
        max_jump: a triangle is kept only if its corner depths differ by at most
            ``max(max_jump, relative_jump * z)``; metres.
        relative_jump: depth-proportional part of the threshold (unitless).

    Returns:
        Mesh in metres with vertex colours (if the frame has colour) and the vertex attribute
        ``pixel_index`` (int64, ``v * w + u``). Unused pixels are not included.

    Raises:
        TooFewPointsError: no 2 x 2 block of valid, continuous pixels.
    """
    if max_jump <= 0 or relative_jump < 0:
        raise ValidationError("`max_jump` must be > 0 m and `relative_jump` >= 0")
    depth = np.asarray(frame.depth)
    h, w = depth.shape
    idx = np.arange(h * w).reshape(h, w)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.column_stack([a, c, b]), np.column_stack([b, c, d])])
    z = depth.ravel()[tris]
    valid = (z > 0).all(axis=1)
    spread = z.max(axis=1) - z.min(axis=1)
    keep = valid & (spread <= np.maximum(max_jump, relative_jump * z.max(axis=1)))
    tris = tris[keep]
    if len(tris) == 0:
        raise TooFewPointsError("the depth frame has no 2 x 2 block of valid, continuous pixels")
    used, inverse = np.unique(tris, return_inverse=True)
    v, u = np.divmod(used, w)
    vertices = frame.camera.backproject(
        np.column_stack([u, v]).astype(np.float64), z_of(depth, used)
    )
    colors = None if frame.color is None else frame.color.reshape(-1, 3)[used]
    return Mesh(
        vertices,
        inverse.reshape(-1, 3),
        vertex_colors=colors,
        vertex_attributes={"pixel_index": used.astype(np.int64)},
        unit="m",
    )


def z_of(depth: np.ndarray, flat_index: np.ndarray) -> np.ndarray:
    """Depth values (metres) at flat pixel indices of a (h, w) depth image."""
    return np.asarray(depth).ravel()[flat_index]
