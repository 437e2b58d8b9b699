"""Software rasteriser: z-buffered triangles and point splats in pure numpy.

The fallback of :mod:`meshwright.report.render` when no OpenGL (EGL) context can be made.
Hand-written because no maintained pure-Python library rasterises with a z-buffer in
vectorised form (matplotlib's mplot3d paints whole polygons in depth order, without per-pixel
depth, and is slow); it follows the OpenGL rules the GL backend uses, so both give the same
picture up to anti-aliasing:

- input is in clip coordinates (after the projection matrix); NDC x, y map to the image with
  row 0 at the top, pixel (i, j) has its centre at (j + 0.5, i + 0.5) in window units;
- a pixel is covered when its centre is inside the triangle (edge functions >= 0);
- depth is NDC z, interpolated linearly in screen space; attributes get perspective-correct
  barycentric weights;
- triangles with a corner outside the near/far planes are dropped rather than clipped (the
  automatically framed views never have any).

Triangles are processed in batches that share a bounding-box size (powers of two per axis),
so each batch is one dense ``(batch, sy, sx)`` array of candidate pixels; 100k triangles at
800x600 take well under a second.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_CANDIDATES_PER_BATCH = 2_000_000


@dataclass(frozen=True)
class Fragments:
    """What the z-buffer kept per pixel.

    Attributes:
        index: (h, w) int64 id of the triangle / point seen at each pixel, -1 where empty.
        weights: (h, w, 3) float64 perspective-correct barycentric weights (triangles only;
            zeros for points and empty pixels).
        depth: (h, w) float64 NDC depth in [-1, 1], +inf where empty.
    """

    index: np.ndarray
    weights: np.ndarray
    depth: np.ndarray


def clip_to_window(clip: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Clip coordinates (..., 4) to window coordinates (..., 3) ``(x, y_down, z_ndc)`` and 1/w.

    ``x`` runs right and ``y_down`` runs down the image, both in pixels (pixel centres at +0.5).
    Points with w <= 0 get NaN.
    """
    w = clip[..., 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_w = np.where(w > 0, 1.0 / w, np.nan)
    ndc = clip[..., :3] * inv_w[..., None]
    x = (ndc[..., 0] + 1.0) * 0.5 * width
    y = (1.0 - ndc[..., 1]) * 0.5 * height
    return np.stack([x, y, ndc[..., 2]], axis=-1), inv_w


class _ZBuffer:
    """Depth test of fragment batches: the nearest fragment per pixel wins."""

    def __init__(self, width: int, height: int) -> None:
        self.depth = np.full(width * height, np.inf)
        self.index = np.full(width * height, -1, dtype=np.int64)
        self.weights = np.zeros((width * height, 3))

    def merge(
        self, pixel: np.ndarray, depth: np.ndarray, index: np.ndarray, weights: np.ndarray | None
    ) -> None:
        if pixel.size == 0:
            return
        order = np.lexsort((depth, pixel))
        pixel, depth = pixel[order], depth[order]
        first = np.ones(pixel.size, dtype=bool)
        first[1:] = pixel[1:] != pixel[:-1]
        pick = order[first]
        pixel, depth = pixel[first], depth[first]
        nearer = depth < self.depth[pixel]
        pixel, pick = pixel[nearer], pick[nearer]
        self.depth[pixel] = depth[nearer]
        self.index[pixel] = index[pick]
        if weights is not None:
            self.weights[pixel] = weights[pick]

    def result(self, width: int, height: int) -> Fragments:
        return Fragments(
            self.index.reshape(height, width),
            self.weights.reshape(height, width, 3),
            self.depth.reshape(height, width),
        )


def _pixel_span(lo: np.ndarray, hi: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """First and last pixel whose centre lies in [lo, hi], clamped to the image."""
    first = np.maximum(np.ceil(lo - 0.5), 0).astype(np.int64)
    last = np.minimum(np.floor(hi - 0.5), size - 1).astype(np.int64)
    return first, last


def rasterize_triangles(clip: np.ndarray, *, width: int, height: int) -> Fragments:
    """Z-buffer triangles given in clip coordinates.

    Args:
        clip: (m, 3, 4) float64 clip coordinates of each triangle's corners.
        width, height: image size in pixels.

    Returns:
        :class:`Fragments` with the triangle id and perspective-correct weights per pixel.
    """
    zbuf = _ZBuffer(width, height)
    if clip.shape[0] == 0:
        return zbuf.result(width, height)
    win, inv_w = clip_to_window(clip, width, height)
    x, y, z = win[..., 0], win[..., 1], win[..., 2]
    area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(inv_w).all(axis=1) & (np.abs(z) <= 1.0).all(axis=1) & (area != 0)
    x0, x1 = _pixel_span(np.where(ok, x.min(axis=1), 0), np.where(ok, x.max(axis=1), -1), width)
    y0, y1 = _pixel_span(np.where(ok, y.min(axis=1), 0), np.where(ok, y.max(axis=1), -1), height)
    ok &= (x1 >= x0) & (y1 >= y0)
    nx = np.where(ok, x1 - x0 + 1, 1)
    ny = np.where(ok, y1 - y0 + 1, 1)
    bx = np.ceil(np.log2(nx)).astype(np.int64)
    by = np.ceil(np.log2(ny)).astype(np.int64)
    keys = bx * 64 + by
    tri = _Screen(x, y, z, area, inv_w, x0, x1, y0, y1)
    for key in np.unique(keys[ok]):
        tris = np.flatnonzero(ok & (keys == key))
        sx, sy = 1 << int(key // 64), 1 << int(key % 64)
        step = max(1, _CANDIDATES_PER_BATCH // (sx * sy))
        rows = max(1, min(sy, _CANDIDATES_PER_BATCH // sx))  # huge triangles: strips of rows
        for start in range(0, tris.size, step):
            for row in range(0, sy, rows):
                _raster_batch(
                    tri, tris[start : start + step], sx, row, min(rows, sy - row), width, zbuf
                )
    return zbuf.result(width, height)


@dataclass(frozen=True)
class _Screen:
    """Window-space triangles: corner x, y, z (m, 3), signed area, 1/w, pixel bounding boxes."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    area: np.ndarray
    inv_w: np.ndarray
    x0: np.ndarray
    x1: np.ndarray
    y0: np.ndarray
    y1: np.ndarray


def _raster_batch(
    tri: _Screen, tris: np.ndarray, sx: int, row: int, n_rows: int, width: int, zbuf: _ZBuffer
) -> None:
    """Test the ``sx`` x ``n_rows`` candidate pixels from bbox row ``row`` of each triangle."""
    px = tri.x0[tris, None, None] + np.arange(sx)[None, None, :]
    py = tri.y0[tris, None, None] + row + np.arange(n_rows)[None, :, None]
    inside_box = (px <= tri.x1[tris, None, None]) & (py <= tri.y1[tris, None, None])
    cx, cy = px + 0.5, py + 0.5
    tx, ty = tri.x[tris], tri.y[tris]
    inv_area = 1.0 / tri.area[tris]
    lam = []
    for k in range(3):  # barycentric weight of corner k = edge function of the opposite edge
        a, b = (k + 1) % 3, (k + 2) % 3
        e = (tx[:, b, None, None] - tx[:, a, None, None]) * (cy - ty[:, a, None, None]) - (
            ty[:, b, None, None] - ty[:, a, None, None]
        ) * (cx - tx[:, a, None, None])
        lam.append(e * inv_area[:, None, None])
    covered = inside_box & (lam[0] >= 0) & (lam[1] >= 0) & (lam[2] >= 0)
    sel = np.nonzero(covered)
    if sel[0].size == 0:
        return
    tri_of = tris[sel[0]]
    l = np.stack([lam[k][sel] for k in range(3)], axis=1)
    depth = np.einsum("ij,ij->i", l, tri.z[tri_of])
    persp = l * tri.inv_w[tri_of]
    persp /= persp.sum(axis=1, keepdims=True)
    pixel = py[sel[0], sel[1], 0] * width + px[sel[0], 0, sel[2]]
    zbuf.merge(pixel, depth, tri_of, persp)


def rasterize_points(clip: np.ndarray, *, width: int, height: int, point_size: float) -> Fragments:
    """Z-buffer round point splats given in clip coordinates.

    Args:
        clip: (n, 4) float64 clip coordinates of the points.
        width, height: image size in pixels.
        point_size: splat diameter in pixels; a pixel is covered when its centre lies within
            ``point_size / 2`` of the projected point (OpenGL round points).

    Returns:
        :class:`Fragments` with the point id per pixel.
    """
    zbuf = _ZBuffer(width, height)
    if clip.shape[0] == 0:
        return zbuf.result(width, height)
    win, inv_w = clip_to_window(clip, width, height)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(inv_w) & (np.abs(win[:, 2]) <= 1.0)
    ids = np.flatnonzero(ok)
    x, y, z = win[ids, 0], win[ids, 1], win[ids, 2]
    radius = max(point_size, 1.0) / 2.0
    reach = int(np.ceil(radius))
    bx, by = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    for dy in range(-reach, reach + 1):
        for dx in range(-reach, reach + 1):
            px, py = bx + dx, by + dy
            near = ((px + 0.5 - x) ** 2 + (py + 0.5 - y) ** 2 <= radius * radius) & (
                (px >= 0) & (px < width) & (py >= 0) & (py < height)
            )
            if dx == 0 and dy == 0:  # the pixel holding the point is always covered
                near |= (px >= 0) & (px < width) & (py >= 0) & (py < height)
            zbuf.merge(py[near] * width + px[near], z[near], ids[near], None)
    return zbuf.result(width, height)
