"""Visual hull: the solid that projects inside every silhouette, carved on a voxel grid.

- :func:`silhouettes_from_images`: object masks of photos taken against a dark background
  (Otsu's threshold per image, or a given one, with hysteresis near the object; closing, small
  specks removed, small holes filled).
- :func:`frusta_bounds`: the bounding box of the intersection of the silhouettes' viewing
  frusta (each the cone of a silhouette's bounding rectangle, distortion removed), by six
  linear programs (scipy's HiGHS); an unbounded intersection is an error.
- :func:`carve`: every voxel centre is projected with ``Camera.project`` into every view
  (vectorised over the voxels, one view at a time). A view contributes the silhouette's signed
  distance (pixels, from scipy's exact Euclidean distance transform, positive inside, sampled
  bilinearly) times ``depth / f`` (pixels to the mesh unit at the voxel's depth); the field is
  the minimum over the views. Its zero set is the hull's boundary to sub-voxel accuracy (a
  voxel is inside exactly when it projects inside every silhouette that sees it), and the
  field is smooth enough for marching cubes, which a 0/1 occupancy is not.
- Voxels a view does not see (behind the camera, outside its image) are **not carved by that
  view** by default (``outside="keep"``: the view knows nothing about them); ``outside="carve"``
  removes them instead (for objects known to lie in every image). A voxel that no view sees
  is outside either way.
- :func:`visual_hull` runs the carving and extracts the zero level with
  :func:`meshwright.surface.implicit.marching_cubes` (scikit-image), in the cameras' unit.

Hand-written here: the carving (projection, distance sampling, minimum) and the frustum LPs;
distance transforms, LPs, morphology and marching cubes are scipy / scikit-image.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.resources import check_memory
from meshwright.surface.implicit import marching_cubes

Outside = Literal["keep", "carve"]

# voxels projected per block: bounds the temporary arrays of one view to ~100 MB
_BLOCK = 2_000_000
# the field is clipped to +-CLIP voxels: far from the surface its value does not matter
_CLIP = 3.0


def silhouettes_from_images(
    images: Sequence[np.ndarray],
    threshold: float | None = None,
    *,
    low: float = 0.6,
    grow_px: int = 2,
    close_px: int = 2,
    min_area: int = 200,
    max_hole_area: int = 2000,
) -> tuple[np.ndarray, ...]:
    """Object masks of photos of a bright object against a dark background.

    A pixel is the object when its grey level (mean of the channels) is above ``threshold``
    (Otsu's threshold of each image by default), or above ``low * threshold`` and within
    ``grow_px`` pixels of such a pixel (hysteresis: the blurred, darker rim and shadowed parts
    of the object join it, a dim background far from it does not). The bright mask is first
    closed (bridging thin dark cracks) and rid of specks smaller than ``min_area``, so that
    the hysteresis grows from the object only; at the end small enclosed holes (shadows on
    the object) are filled, larger holes (background seen through the object) stay.

    Args:
        images: n (h, w, 3) uint8 RGB (or (h, w) grey) photos.
        threshold: grey level (0..255) of the object; None: Otsu's threshold per image.
        low: fraction (0, 1] of the threshold for the hysteresis; 1: none.
        grow_px: how far (pixels) the hysteresis reaches from the bright object.
        close_px: radius of the morphological closing, pixels; 0: none.
        min_area: connected parts smaller than this (pixels) are dropped.
        max_hole_area: enclosed holes up to this many pixels are filled.

    Returns:
        n (h, w) bool masks.
    """
    import cv2
    from scipy import ndimage

    if not 0 < float(low) <= 1:
        raise ValidationError(f"`low` must be in (0, 1], got {low!r}")
    out = []
    for i, img in enumerate(images):
        arr = np.asarray(img)
        if arr.ndim == 3 and arr.shape[2] in (3, 4):
            grey = arr[:, :, :3].astype(np.float64).mean(axis=2)
        elif arr.ndim == 2:
            grey = arr.astype(np.float64)
        else:
            raise ValidationError(
                f"`images[{i}]` must be an (h, w, 3) or (h, w) image, got shape {arr.shape}"
            )
        if threshold is None:
            level, _ = cv2.threshold(
                np.clip(np.round(grey), 0, 255).astype(np.uint8),
                0,
                255,
                cv2.THRESH_BINARY + cv2.THRESH_OTSU,
            )
        else:
            level = float(threshold)
        mask = _drop_specks(_close(grey > level, close_px), min_area)
        if grow_px > 0 and low < 1:
            near = ndimage.binary_dilation(mask, iterations=int(grow_px))
            mask = _close(mask | (near & (grey > float(low) * level)), close_px)
        holes, count = ndimage.label(~mask)
        if count:
            sizes = np.bincount(holes.ravel(), minlength=count + 1)
            border = np.unique(np.concatenate([holes[0], holes[-1], holes[:, 0], holes[:, -1]]))
            small = sizes <= int(max_hole_area)
            small[0] = False
            small[border] = False
            mask = mask | small[holes]
        out.append(mask)
    return tuple(out)


def _close(mask: np.ndarray, radius: int) -> np.ndarray:
    """Morphological closing with a disc of ``radius`` pixels (the image border stays open)."""
    import cv2

    if radius <= 0:
        return mask
    size = 2 * int(radius) + 1
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    padded = np.pad(mask.astype(np.uint8), size)
    return cv2.morphologyEx(padded, cv2.MORPH_CLOSE, kernel)[size:-size, size:-size].astype(bool)


def _drop_specks(mask: np.ndarray, min_area: int) -> np.ndarray:
    """``mask`` without its connected parts smaller than ``min_area`` pixels."""
    from scipy import ndimage

    labels, count = ndimage.label(mask)
    if not count:
        return mask
    keep = np.bincount(labels.ravel(), minlength=count + 1) >= int(min_area)
    keep[0] = False
    return np.asarray(keep[labels])


def _check_views(
    silhouettes: Sequence[Any], cameras: Sequence[Camera]
) -> tuple[list[np.ndarray], list[Camera]]:
    sils = [np.asarray(s) for s in silhouettes]
    cams = list(cameras)
    if not cams:
        raise ValidationError("`cameras` must hold at least one camera")
    if len(sils) != len(cams):
        raise ValidationError(
            f"got {len(sils)} silhouettes for {len(cams)} cameras: one silhouette per camera"
        )
    out = []
    for i, (s, cam) in enumerate(zip(sils, cams, strict=True)):
        if not isinstance(cam, Camera):
            raise ValidationError(f"`cameras[{i}]` must be a Camera, got {type(cam).__name__}")
        if s.shape != (cam.height, cam.width):
            raise ValidationError(
                f"silhouette {i} is {s.shape[1] if s.ndim > 1 else '?'}x{s.shape[0]} pixels "
                f"but camera {cam.name or i!s} is {cam.width}x{cam.height}"
            )
        mask = s.astype(bool)
        if not mask.any():
            raise ValidationError(
                f"silhouette {i} ({cam.name or 'unnamed camera'}) is empty: the object is not "
                "in that view, so the hull would be empty"
            )
        out.append(mask)
    return out, cams


def frusta_bounds(silhouettes: Sequence[Any], cameras: Sequence[Camera]) -> np.ndarray:
    """Bounding box of the intersection of the silhouettes' viewing frusta.

    Each view contributes four planes through its projection centre bounding the rays of its
    silhouette (its bounding rectangle widened by one pixel, undistorted along the border) and
    the plane just in front of the camera.

    Args:
        silhouettes: n (h, w) bool masks, one per camera.
        cameras: n cameras.

    Returns:
        (2, 3) float64 min and max corner, in the cameras' unit.

    Raises:
        ValidationError: the frusta do not bound a region (e.g. all views from one side): pass
            ``bounds`` instead; or they do not intersect.
    """
    from scipy.optimize import linprog

    sils, cams = _check_views(silhouettes, cameras)
    A, b = [], []
    for mask, cam in zip(sils, cams, strict=True):
        rows = np.flatnonzero(mask.any(axis=1))
        cols = np.flatnonzero(mask.any(axis=0))
        u0, u1 = cols[0] - 1.0, cols[-1] + 1.0
        v0, v1 = rows[0] - 1.0, rows[-1] + 1.0
        us = np.linspace(u0, u1, max(2, int(u1 - u0) + 1))
        vs = np.linspace(v0, v1, max(2, int(v1 - v0) + 1))
        border = np.concatenate(
            [
                np.column_stack([us, np.full_like(us, v0)]),
                np.column_stack([us, np.full_like(us, v1)]),
                np.column_stack([np.full_like(vs, u0), vs]),
                np.column_stack([np.full_like(vs, u1), vs]),
            ]
        )
        xy = cam.pixels_to_normalized(border)
        xy = xy[np.isfinite(xy).all(axis=1)]
        if not len(xy):
            raise ValidationError(f"camera {cam.name!r}: its distortion cannot be inverted")
        (x0, y0), (x1, y1) = xy.min(axis=0), xy.max(axis=0)
        R, t = cam.R, cam.t
        # camera-frame half-spaces a . x_c >= 0 with x_c = R x + t, written as A x <= b
        for a in ((1.0, 0.0, -x0), (-1.0, 0.0, x1), (0.0, 1.0, -y0), (0.0, -1.0, y1)):
            av = np.asarray(a)
            A.append(-(av @ R))
            b.append(float(av @ t))
        A.append(-R[2])
        b.append(float(t[2]))
    A_ub, b_ub = np.asarray(A), np.asarray(b)
    box = np.zeros((2, 3))
    for axis in range(3):
        for side, sign in ((0, 1.0), (1, -1.0)):
            c = np.zeros(3)
            c[axis] = sign
            res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * 3, method="highs")
            if res.status == 3:
                raise ValidationError(
                    "the cameras' viewing frusta do not bound a region (the views do not "
                    "surround the object): give `bounds`"
                )
            if res.status != 0:
                raise ValidationError(
                    "the silhouettes' viewing frusta do not intersect: the cameras do not look "
                    "at a common region"
                )
            box[side, axis] = res.x[axis]
    return box


@dataclass(frozen=True, eq=False)
class VoxelHull:
    """A carved voxel grid.

    Attributes:
        field: (nx, ny, nz) float64 signed distance-like value at the voxel centres, cameras'
            unit, positive inside the hull, clipped to +-3 voxels.
        occupancy: (nx, ny, nz) bool: the voxel centre projects inside every silhouette that
            sees it.
        views: (nx, ny, nz) int64 number of views that see the voxel centre (in front of the
            camera and inside its image).
        origin: (3,) float64 centre of voxel (0, 0, 0), cameras' unit.
        spacing: voxel edge length, cameras' unit.
    """

    field: np.ndarray
    occupancy: np.ndarray
    views: np.ndarray
    origin: np.ndarray
    spacing: float

    def __post_init__(self) -> None:
        for name in ("field", "occupancy", "views", "origin"):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name))))

    def centres(self) -> np.ndarray:
        """(nx * ny * nz, 3) float64 voxel centres, C order of the grid."""
        idx = np.indices(self.field.shape).reshape(3, -1).T
        return np.asarray(self.origin + idx * self.spacing)

    @property
    def volume(self) -> float:
        """Volume of the occupied voxels, cameras' unit cubed."""
        return float(np.count_nonzero(self.occupancy)) * self.spacing**3


def _signed_distance(mask: np.ndarray) -> np.ndarray:
    """(h, w) float64 signed distance to the silhouette border, pixels, positive inside."""
    from scipy import ndimage

    inside = ndimage.distance_transform_edt(mask)
    outside = ndimage.distance_transform_edt(~mask)
    # the border lies half a pixel beyond the last inside pixel centre
    return np.where(mask, inside - 0.5, 0.5 - outside).astype(np.float64)


def _bilinear(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    h, w = image.shape
    x = np.clip(u, 0.0, w - 1.0)
    y = np.clip(v, 0.0, h - 1.0)
    x0 = np.minimum(x.astype(np.int64), w - 2) if w > 1 else np.zeros(len(x), np.int64)
    y0 = np.minimum(y.astype(np.int64), h - 2) if h > 1 else np.zeros(len(y), np.int64)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx = x - x0
    fy = y - y0
    top = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    bottom = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    return np.asarray(top * (1 - fy) + bottom * fy)


def carve(
    silhouettes: Sequence[Any],
    cameras: Sequence[Camera],
    *,
    resolution: int,
    bounds: Any = None,
    outside: Outside = "keep",
) -> VoxelHull:
    """Carve a voxel grid with silhouettes (see the module docstring).

    Args:
        silhouettes: n (h_i, w_i) bool masks (True: the object), matching the cameras' sizes.
        cameras: n calibrated cameras (the unit of their translations is the hull's unit).
        resolution: voxels along the longest side of the bounding box, >= 8.
        bounds: (2, 3) float64 min and max corner; default :func:`frusta_bounds`.
        outside: ``"keep"`` (default): a view does not carve the voxels it does not see
            (behind it or outside its image); ``"carve"``: it carves them. Voxels no view
            sees are carved in both cases.

    Returns:
        VoxelHull over ``bounds`` widened by two voxels on every side.
    """
    sils, cams = _check_views(silhouettes, cameras)
    if isinstance(resolution, bool) or not isinstance(resolution, int | np.integer):
        raise ValidationError(f"`resolution` must be an integer >= 8, got {resolution!r}")
    if resolution < 8:
        raise ValidationError(f"`resolution` must be an integer >= 8, got {resolution!r}")
    if outside not in ("keep", "carve"):
        raise ValidationError(f"`outside` must be 'keep' or 'carve', got {outside!r}")
    box = (
        frusta_bounds(sils, cams)
        if bounds is None
        else check_array(bounds, "bounds", shape=(2, 3), dtype=np.float64)
    )
    extent = box[1] - box[0]
    if np.any(extent <= 0):
        raise ValidationError(f"`bounds` max corner must exceed the min corner, got {box.tolist()}")
    h = float(extent.max()) / int(resolution)
    counts = np.maximum(np.ceil(extent / h - 1e-9).astype(np.int64), 1) + 4
    n_vox = int(np.prod(counts))
    check_memory(
        40.0 * n_vox,
        option=f"resolution {resolution}",
        what=f"the voxel grid of {counts.tolist()} voxels",
        advice=f"use a resolution of at most about {int(resolution * 0.5)}",
    )
    origin = box[0] + 0.5 * (box[1] - box[0]) - 0.5 * h * (counts - 1)
    field = np.full(n_vox, np.inf)
    seen = np.zeros(n_vox, dtype=np.int64)
    sdfs = [_signed_distance(m) for m in sils]
    grid_idx = np.indices(tuple(int(c) for c in counts)).reshape(3, -1)
    for start in range(0, n_vox, _BLOCK):
        sl = slice(start, min(start + _BLOCK, n_vox))
        centres = origin + grid_idx[:, sl].T * h
        block = field[sl]
        block_seen = seen[sl]
        for cam, sdf in zip(cams, sdfs, strict=True):
            uv, z = cam.project(centres, return_depth=True)
            ok = (z > 0) & cam.in_image(uv)
            if ok.any() and np.any(cam.dist):
                # distortion folds over far outside the image: keep pixels that map back
                idx = np.flatnonzero(ok)
                back = cam.pixels_to_normalized(uv[idx])
                xy = cam.world_to_camera(centres[idx])
                ok[idx] = np.all(np.abs(back - xy[:, :2] / xy[:, 2:]) < 1e-9, axis=1)
            idx = np.flatnonzero(ok)
            f = math.sqrt(cam.fx * cam.fy)
            value = _bilinear(sdf, uv[idx, 0], uv[idx, 1]) * z[idx] / f
            block[idx] = np.minimum(block[idx], value)
            block_seen[idx] += 1
            if outside == "carve":
                block[~ok] = np.minimum(block[~ok], -_CLIP * h)
        field[sl] = block
        seen[sl] = block_seen
    # a voxel no view sees is unconstrained: outside, whatever ``outside`` says
    field[seen == 0] = -_CLIP * h
    field = np.clip(np.where(np.isinf(field), _CLIP * h, field), -_CLIP * h, _CLIP * h)
    shape = tuple(int(c) for c in counts)
    grid = field.reshape(shape)
    # the outer voxel layer is outside by construction, so the surface is closed
    grid[0], grid[-1] = -_CLIP * h, -_CLIP * h
    grid[:, 0], grid[:, -1] = -_CLIP * h, -_CLIP * h
    grid[:, :, 0], grid[:, :, -1] = -_CLIP * h, -_CLIP * h
    return VoxelHull(grid, grid > 0, seen.reshape(shape), origin, h)


def visual_hull(
    silhouettes: Sequence[Any],
    cameras: Sequence[Camera],
    *,
    resolution: int,
    bounds: Any = None,
    outside: Outside = "keep",
    unit: str | None = None,
) -> Mesh:
    """The visual hull of silhouettes as a closed triangle mesh.

    Args:
        silhouettes: n (h_i, w_i) bool masks, one per camera (e.g.
            :func:`silhouettes_from_images`).
        cameras: n calibrated cameras.
        resolution: voxels along the longest side of the bounding box.
        bounds: (2, 3) float64 box to carve; default: the frusta intersection's box.
        outside: what a view does with voxels it does not see (see :func:`carve`).
        unit: the cameras' length unit, given to the mesh.

    Returns:
        Mesh (marching cubes of the carved field's zero level): vertices in the cameras' unit,
        faces counter-clockwise from outside, outward vertex normals.

    Raises:
        ValidationError: bad input (see :func:`carve`).
        DegenerateGeometryError: nothing is left after carving.
    """
    hull = carve(silhouettes, cameras, resolution=resolution, bounds=bounds, outside=outside)
    if not hull.occupancy.any():
        raise DegenerateGeometryError(
            "no voxel projects inside every silhouette: the silhouettes and cameras do not "
            "agree (wrong cameras, or a view that misses the object)"
        )
    return marching_cubes(
        hull.field,
        level=0.0,
        origin=hull.origin,
        spacing=hull.spacing,
        inside="above",
        unit=unit,
    )
