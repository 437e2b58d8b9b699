"""Disparity to 3D points (seed 003 h, eq. 9-11) and by the Q matrix, with colour per point.

Seed 003's relations on a rectified pair, with Middlebury's ``doffs`` (``cx_right - cx_left``
of the rectified cameras; 0 when both share a principal point)::

    Z = f B / (d + doffs)                        (11)
    X = (x - cx) Z / fx,   Y = (y - cy) Z / fy   (9, 10)

``x`` is the column and ``y`` the row of the left pixel (pixel centres at integers), ``d`` the
left-view disparity ``x_left - x_right`` in px, ``B`` the baseline in the rig's unit. The same
points come from the disparity-to-depth matrix: ``[X Y Z W] = Q [x y d 1]``, point ``(X, Y, Z)
/ W`` (:func:`disparity_to_points_q`, float64; OpenCV's ``reprojectImageTo3D`` gives float32).

Points come out in the rectified left camera frame, in the original left camera frame (``R1``
undone) or in the world frame of the rig's cameras. Invalid disparities are NaN (in memory) or
+inf (as in PFM files) or outside an optional mask; so are pixels with ``d + doffs <= 0``
(at or beyond infinity), which are counted in ``meta["behind"]``.

Hand-written (numpy, a few lines: no library reprojects with ``doffs`` and keeps per-pixel
attributes).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meshwright.core.checks import check_array
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.linalg import rows_times
from meshwright.core.pointcloud import PointCloud
from meshwright.stereo.rectify import RectifiedRig, StereoGeometry

FRAMES = ("rectified", "left", "world")


def _geometry(rig: RectifiedRig | StereoGeometry) -> StereoGeometry:
    if isinstance(rig, RectifiedRig):
        return rig.geometry()
    if isinstance(rig, StereoGeometry):
        return rig
    raise ValidationError(
        f"`rig` must be a RectifiedRig or a StereoGeometry, got {type(rig).__name__}"
    )


def check_disparity(disparity: Any, *, name: str = "disparity") -> np.ndarray:
    """A disparity map as (h, w) float64, invalid pixels (NaN or +inf) as NaN.

    Raises:
        ValidationError: not 2-D, not numeric, or holding -inf (which is no disparity
            convention: invalid pixels must be NaN or +inf).
    """
    arr = np.asarray(disparity)
    if arr.ndim != 2 or min(arr.shape, default=0) < 1:
        raise ValidationError(f"`{name}` must be an (h, w) array, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer) and not np.issubdtype(arr.dtype, np.floating):
        raise ValidationError(f"`{name}` must be a numeric (float) array, got dtype {arr.dtype}")
    d = arr.astype(np.float64)
    if np.any(d == -np.inf):
        raise ValidationError(
            f"`{name}` holds {int(np.count_nonzero(d == -np.inf))} -inf values: mark invalid "
            "pixels as NaN (in memory) or +inf (in files)"
        )
    d[~np.isfinite(d)] = np.nan
    return d


def _valid(d: np.ndarray, mask: Any, doffs: float) -> tuple[np.ndarray, int]:
    ok = np.isfinite(d)
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != d.shape:
            raise ValidationError(
                f"`mask` must have the disparity's shape {d.shape}, got {m.shape}"
            )
        if m.dtype != bool:
            raise ValidationError(f"`mask` must be a boolean array, got dtype {m.dtype}")
        ok &= m
    with np.errstate(invalid="ignore"):
        behind = ok & ~(d + doffs > 0)
    ok &= ~behind
    if not ok.any():
        raise TooFewPointsError(
            "no valid disparity to reproject: every pixel is NaN/+inf, masked out or has "
            f"d + doffs <= 0 (doffs = {doffs} px); check the disparity map and the mask"
        )
    return ok, int(np.count_nonzero(behind))


def _colours(image: Any, shape: tuple[int, int], ok: np.ndarray) -> np.ndarray | None:
    if image is None:
        return None
    img = np.asarray(image)
    if img.shape[:2] != shape or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise ValidationError(
            f"`image` must be the rectified left image, (h, w) or (h, w, 3) with (h, w) = "
            f"{shape}, got shape {img.shape}"
        )
    if img.dtype != np.uint8:
        raise ValidationError(f"`image` must be uint8, got dtype {img.dtype}")
    px = img[ok]
    return px if px.ndim == 2 else np.repeat(px[:, None], 3, axis=1)


def _to_frame(points: np.ndarray, geo: StereoGeometry, frame: str) -> np.ndarray:
    if frame == "rectified":
        return points
    if frame == "left":
        return rows_times(points, geo.R1)  # x_left = R1^T x_rect
    cam = geo.camera
    return rows_times(points - cam.t, cam.R)  # x_w = R^T (x_rect - t)


def _cloud(
    points: np.ndarray,
    d: np.ndarray,
    ok: np.ndarray,
    image: Any,
    geo: StereoGeometry | None,
    frame: str,
    behind: int,
) -> PointCloud:
    rows, cols = np.nonzero(ok)
    return PointCloud(
        points if geo is None else _to_frame(points, geo, frame),
        _colours(image, d.shape, ok),
        attributes={
            "row": rows.astype(np.int64),
            "col": cols.astype(np.int64),
            "disparity": d[ok],
            "pixel_index": (rows * d.shape[1] + cols).astype(np.int64),
        },
        unit=None if geo is None else geo.unit,
        meta={"frame": frame, "image_shape": d.shape, "behind": behind},
    )


def _check_frame(frame: str) -> None:
    if frame not in FRAMES:
        raise ValidationError(f"`frame` must be one of {', '.join(FRAMES)}, got {frame!r}")


def disparity_to_points(
    disparity: Any,
    rig: RectifiedRig | StereoGeometry,
    *,
    image: Any = None,
    mask: Any = None,
    frame: str = "rectified",
) -> PointCloud:
    """Reproject a left-view disparity map by seed 003 eq. 9-11 (with ``doffs``).

    Args:
        disparity: (h, w) float disparities ``x_left - x_right`` of the rectified left image,
            px; invalid pixels NaN or +inf.
        rig: a RectifiedRig or a StereoGeometry (f, cx, cy, baseline, doffs, frames).
        image: the rectified left image, (h, w) or (h, w, 3) uint8, for colour per point.
        mask: optional (h, w) bool: reproject only where True (e.g. a foreground mask).
        frame: ``rectified`` (rectified left camera), ``left`` (original left camera: R1
            undone) or ``world`` (the cameras' world frame).

    Returns:
        PointCloud in the rig's unit, one point per valid pixel in row-major order: colours
        (if ``image``), attributes ``row``, ``col``, ``pixel_index`` (int64) and
        ``disparity`` (float64 px); meta ``frame``, ``image_shape``, ``behind`` (pixels
        dropped for ``d + doffs <= 0``).

    Raises:
        ValidationError: bad shapes, -inf disparities, an unknown frame.
        TooFewPointsError: no valid disparity at all.
    """
    _check_frame(frame)
    geo = _geometry(rig)
    d = check_disparity(disparity)
    ok, behind = _valid(d, mask, geo.doffs)
    K = geo.camera.K
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    rows, cols = np.nonzero(ok)
    z = fx * geo.baseline / (d[ok] + geo.doffs)  # (11)
    x = (cols - cx) * z / fx  # (9)
    y = (rows - cy) * z / fy  # (10)
    return _cloud(np.column_stack([x, y, z]), d, ok, image, geo, frame, behind)


def disparity_to_points_q(
    disparity: Any,
    Q: Any,
    rig: RectifiedRig | StereoGeometry | None = None,
    *,
    image: Any = None,
    mask: Any = None,
    frame: str = "rectified",
) -> PointCloud:
    """Reproject a left-view disparity map by a (4, 4) disparity-to-depth matrix ``Q``.

    ``[X Y Z W]^T = Q [x y d 1]^T`` per valid pixel, point ``(X, Y, Z) / W`` in float64 (the
    same as OpenCV's ``reprojectImageTo3D`` without its float32 rounding).

    Args:
        disparity: (h, w) float disparities, px; invalid pixels NaN or +inf.
        Q: (4, 4) float64, e.g. ``RectifiedRig.Q`` or ``StereoGeometry.Q``.
        rig: needed for ``frame`` other than ``rectified`` (and gives the unit).
        image, mask, frame: as for :func:`disparity_to_points`.

    Returns:
        PointCloud as from :func:`disparity_to_points`.

    Raises:
        ValidationError: bad shapes or values, a frame other than ``rectified`` without rig.
        TooFewPointsError: no valid disparity at all.
    """
    _check_frame(frame)
    q = check_array(Q, "Q", shape=(4, 4), dtype=np.float64)
    if rig is None and frame != "rectified":
        raise ValidationError(f"`frame={frame!r}` needs the `rig` (its R1 and pose)")
    geo = None if rig is None else _geometry(rig)
    d = check_disparity(disparity)
    if not q[3, 2] > 0:
        raise ValidationError(
            f"`Q[3, 2]` must be 1 / baseline > 0, got {q[3, 2]}: not a disparity-to-depth "
            "matrix of a left-right rig"
        )
    # W = Q[3, 2] d + Q[3, 3] > 0  <=>  d + doffs > 0 with doffs = Q[3, 3] / Q[3, 2]
    ok, behind = _valid(d, mask, float(q[3, 3] / q[3, 2]))
    rows, cols = np.nonzero(ok)
    h = rows_times(np.column_stack([cols, rows, d[ok], np.ones(len(rows))]), q.T)
    pts = h[:, :3] / h[:, 3:4]
    return _cloud(pts, d, ok, image, geo, frame, behind)


def depth_from_disparity(disparity: Any, rig: RectifiedRig | StereoGeometry) -> np.ndarray:
    """(h, w) float64 depth ``Z = f B / (d + doffs)`` in the rig's unit; NaN where invalid.

    Args:
        disparity: (h, w) float disparities, px; invalid pixels NaN or +inf.
        rig: a RectifiedRig or a StereoGeometry.
    """
    geo = _geometry(rig)
    d = check_disparity(disparity)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = geo.camera.fx * geo.baseline / (d + geo.doffs)
    z[~(d + geo.doffs > 0)] = np.nan
    return np.asarray(z)


def disparity_from_depth(depth: Any, rig: RectifiedRig | StereoGeometry) -> np.ndarray:
    """(h, w) float64 disparity ``d = f B / Z - doffs``, px; NaN where depth <= 0 or not finite.

    Args:
        depth: (h, w) depth along the rectified optical axis, in the rig's unit.
        rig: a RectifiedRig or a StereoGeometry.
    """
    geo = _geometry(rig)
    z = check_array(depth, "depth", shape=(None, None), dtype=np.float64, finite=False)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = geo.camera.fx * geo.baseline / z - geo.doffs
    d[~(np.isfinite(z) & (z > 0))] = np.nan
    return np.asarray(d)
