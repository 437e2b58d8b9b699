"""Depth frames to world point clouds: every valid pixel back-projected through its camera.

Seed 001 ("frames to clouds"): a depth pixel (u, v) with depth z (metres, along the optical
axis) is the camera point ``z * K^-1 (u, v, 1)`` (after removing lens distortion), moved to the
world by the frame's pose. Vectorised over all pixels of a frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.frames import RGBDFrame
from meshwright.core.pointcloud import PointCloud
from meshwright.core.progress import track


def frame_to_pointcloud(
    frame: RGBDFrame,
    *,
    stride: int = 1,
    min_depth: float = 0.0,
    max_depth: float = np.inf,
    frame_index: int = 0,
) -> PointCloud:
    """Back-project the valid pixels of one frame to world points.

    Args:
        frame: depth (h, w) in metres (0 = no measurement), optional colour, camera with pose.
        stride: use every ``stride``-th pixel in u and v (1 = all pixels).
        min_depth, max_depth: keep depths in (min_depth, max_depth], metres.
        frame_index: stored in the ``frame`` attribute of every point.

    Returns:
        PointCloud in metres with colours (if the frame has them) and attributes ``frame``
        (int64), ``pixel_index`` (int64, ``v * w + u``) and ``depth`` (float64, metres).
    """
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ValidationError(f"`stride` must be an integer >= 1, got {stride!r}")
    h, w = frame.shape
    v, u = np.mgrid[0:h:stride, 0:w:stride]
    depth = frame.depth[v, u]
    keep = (depth > max(min_depth, 0.0)) & (depth <= max_depth)
    u, v, z = u[keep].astype(np.float64), v[keep].astype(np.float64), depth[keep]
    points = frame.camera.backproject(np.column_stack([u, v]), z)
    colors = None if frame.color is None else frame.color[v.astype(int), u.astype(int)]
    pixel = (v * w + u).astype(np.int64)
    return PointCloud(
        points,
        colors,
        attributes={
            "frame": np.full(len(z), frame_index, dtype=np.int64),
            "pixel_index": pixel,
            "depth": z,
        },
        unit="m",
    )


def frames_to_pointcloud(
    frames: Sequence[RGBDFrame], *, stride: int = 1, max_depth: float = np.inf
) -> PointCloud:
    """Back-project and stack several frames (each in its own pose) into one world cloud.

    Raises:
        TooFewPointsError: no frame holds a valid depth pixel.
    """
    if not frames:
        raise ValidationError("`frames` must hold at least one RGB-D frame")
    clouds = [
        frame_to_pointcloud(f, stride=stride, max_depth=max_depth, frame_index=i)
        for i, f in enumerate(track(frames, "back-projecting frames"))
    ]
    if all(c.is_empty for c in clouds):
        raise TooFewPointsError("no frame holds a valid depth measurement (all depths are 0)")
    return PointCloud.concatenate(clouds)
