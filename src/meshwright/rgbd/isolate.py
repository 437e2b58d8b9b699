"""Isolating an object from its environment (seed 001, 3.4.1, object mode).

The thesis crops the cloud to a hand-given box ("points which fall between these ranges are
kept"). Here the floor or table the object stands on goes first: the dominant plane is found
by RANSAC (:func:`meshwright.cloud.fitting_ransac.ransac_plane`) and every point within
``plane_distance`` of it, or below it (the side away from the object: floor noise), is
removed. Then either the given box is kept (the thesis' way, via
:func:`meshwright.cloud.selection.crop_box`) or, without a box, the largest Euclidean cluster
(:func:`meshwright.cloud.segmentation.explode`), which needs no coordinates from the user.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meshwright.cloud.fitting import PlaneFit
from meshwright.cloud.fitting_ransac import ransac_plane
from meshwright.cloud.segmentation import explode
from meshwright.cloud.selection import crop_box
from meshwright.cloud.spacing import point_spacing
from meshwright.core.checks import check_array, check_positive
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud

__all__ = ["isolate_object"]

#: Default cluster distance in multiples of the median point spacing.
CLUSTER_SPACINGS = 4.0


def _box_corners(box: Any) -> tuple[np.ndarray, np.ndarray]:
    try:
        lo_in, hi_in = box
    except (TypeError, ValueError):
        raise ValidationError(
            f"`box` must be (min corner, max corner), two (x, y, z) points, got {box!r}"
        ) from None
    lo = check_array(lo_in, "box min corner", shape=(3,), dtype=np.float64)
    hi = check_array(hi_in, "box max corner", shape=(3,), dtype=np.float64)
    return lo, hi


def isolate_object(
    cloud: PointCloud,
    *,
    box: Any = None,
    plane_distance: float = 0.01,
    cluster_distance: float | None = None,
    seed: int = 0,
) -> tuple[PointCloud, dict[str, Any]]:
    """The object standing on the dominant plane: plane removed, then a box or the largest cluster.

    Args:
        cloud: world-frame cloud of the object and its surroundings (metres, or the cloud's
            unit for every length below).
        box: ``(min corner, max corner)`` (3,) each: keep only the points inside (the thesis'
            ranges in x, y and z); None keeps the largest cluster instead.
        plane_distance: RANSAC inlier distance of the dominant plane (> 0); points closer to
            the plane than this, or on its far side from the object, are removed.
        cluster_distance: largest gap inside the object (> 0); default 4 x the median point
            spacing of what is left after the plane removal.
        seed: RANSAC seed.

    Returns:
        (the object's points with all their fields, info): ``n_input``, ``plane`` (``normal``
        (3,) list pointing to the object's side, ``offset``: ``normal . x = offset``, ``rms``),
        ``removed_plane`` (points on or below the plane), then ``removed_box`` or
        ``removed_cluster`` with ``n_clusters`` and ``cluster_distance``, and ``n_output``;
        ``index`` (n_output,) int64: the kept points' indices in ``cloud``.

    Raises:
        TooFewPointsError: an empty cloud, or nothing left after a step (the message names it).
        ValidationError: bad options.
    """
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    dist = check_positive(plane_distance, "plane_distance")
    if cloud.is_empty:
        raise TooFewPointsError("the cloud is empty: there is no object to isolate")
    lo_hi = None if box is None else _box_corners(box)
    if cluster_distance is not None:
        check_positive(cluster_distance, "cluster_distance")
    n = len(cloud)
    if n < 3:
        raise TooFewPointsError(
            f"only {n} point(s) to isolate the object from: finding the floor plane needs at "
            "least 3"
        )
    fit = ransac_plane(cloud, dist, seed=seed, refine="inliers")
    plane = fit.fit
    assert isinstance(plane, PlaneFit)
    normal = np.asarray(plane.normal, dtype=np.float64)
    offset = float(plane.offset)
    height = cloud.points @ normal - offset
    off_plane = np.abs(height) >= dist
    if not off_plane.any():
        raise TooFewPointsError(
            f"all {n:,} points lie on the dominant plane (within {dist:g} of it): there is no "
            "object on it; lower `plane_distance` or check that the scan shows the object"
        )
    # the object stands on the side of the plane that holds most of the other points
    if np.median(height[off_plane]) < 0:
        normal, offset, height = -normal, -offset, -height
    keep = height >= dist
    info: dict[str, Any] = {
        "n_input": n,
        "plane": {"normal": normal.tolist(), "offset": offset, "rms": float(plane.rms)},
        "removed_plane": int(n - keep.sum()),
    }
    index = np.flatnonzero(keep)
    if not len(index):
        raise TooFewPointsError(
            f"no point is left above the dominant plane (within {dist:g} of it or below it): "
            "lower `plane_distance` or check that the scan shows the object"
        )
    rest = cloud.select(index)
    if lo_hi is not None:
        _, inside = crop_box(rest, lo_hi[0], lo_hi[1])
        info["removed_box"] = int(len(rest) - inside.sum())
        if not inside.any():
            raise TooFewPointsError(
                f"no point above the dominant plane lies inside the box {lo_hi[0].tolist()} - "
                f"{lo_hi[1].tolist()} (of {len(rest):,} left): the box misses the object; check "
                "its corners (world frame, unit of the cloud)"
            )
        index = index[inside]
    else:
        gap = cluster_distance
        if gap is None:
            spacing = point_spacing(rest.points)
            if spacing <= 0:
                raise TooFewPointsError(
                    f"only {len(rest)} distinct point(s) left above the dominant plane: too "
                    "few to find the object; lower `plane_distance`"
                )
            gap = CLUSTER_SPACINGS * spacing
        labels = explode(rest, gap)
        largest = labels == 0
        info["n_clusters"] = int(labels.max()) + 1
        info["cluster_distance"] = float(gap)
        info["removed_cluster"] = int(len(rest) - largest.sum())
        index = index[largest]
    info["n_output"] = len(index)
    info["index"] = index
    return cloud.select(index), info
