"""Z-buffer rasterisation: triangles (one numba loop) and point splats (numpy).

One rasteriser serves two callers:

- :func:`rasterize_triangles` / :func:`rasterize_points`: the software fallback of
  :mod:`meshwright.report.render` when no OpenGL (EGL) context can be made. They follow the
  OpenGL rules the GL backend uses, so both give the same picture up to anti-aliasing:

  - input is in clip coordinates (after the projection matrix); NDC x, y map to the image with
    row 0 at the top, pixel (i, j) has its centre at (j + 0.5, i + 0.5) in window units;
  - a pixel is covered when its centre is inside the triangle (edge functions >= 0);
  - depth is NDC z, interpolated linearly in screen space; attributes get perspective-correct
    barycentric weights;
  - triangles with a corner outside the near/far planes are dropped rather than clipped (the
    automatically framed views never have any).

- :func:`depth_buffer`: the depth image of a mesh seen by a :class:`~meshwright.core.camera.Camera`,
  for visibility tests (:mod:`meshwright.texture.visibility`). The caller projects the vertices
  with ``Camera.project`` (lens distortion included) and the triangles are rasterised between
  the projected corners in pixel space, with ``1 / depth`` interpolated linearly (exact for a
  pinhole; under distortion a triangle's edges are straightened between its corners, an error
  that vanishes with the triangle's size in pixels).

Hand-written because no maintained Python library rasterises a z-buffer without an OpenGL
context (Open3D's offscreen renderer needs EGL/OSMesa, pyrender/moderngl need a GL context,
matplotlib paints whole polygons in depth order). The triangle loop is compiled with numba:
one pass over the triangles, each testing the pixel centres of its bounding box; ~485k
triangles into a 1162 x 778 image take ~30 ms, where the former vectorised numpy version
(batches of equal bounding-box size) took ~1.2 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from meshwright.core.checks import check_array

__all__ = [
    "DepthImage",
    "Fragments",
    "clip_to_window",
    "depth_buffer",
    "rasterize_points",
    "rasterize_triangles",
]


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


@dataclass(frozen=True, eq=False)
class DepthImage:
    """A camera's depth image of a mesh.

    Attributes:
        depth: (h, w) float64 camera z (the mesh unit) of the nearest surface at each pixel
            centre, +inf where no triangle covers the pixel.
        face: (h, w) int64 index of the face seen at each pixel, -1 where empty.
    """

    depth: np.ndarray
    face: np.ndarray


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


@numba.njit(cache=True, nogil=True, inline="always")
def _edge(px: float, py: float, qx: float, qy: float, cx: float, cy: float) -> float:
    """Edge function of the directed edge p -> q at c, evaluated with p, q in lexicographic
    order so that a shared edge gives exactly opposite values in its two triangles (a pixel
    centre on it is covered by at least one: no pinholes between triangles)."""
    if px < qx or (px == qx and py < qy):
        return (qx - px) * (cy - py) - (qy - py) * (cx - px)
    return -((px - qx) * (cy - qy) - (py - qy) * (cx - qx))


@numba.njit(cache=True, nogil=True)
def _raster_kernel(
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    inv_w: np.ndarray,
    faces: np.ndarray,
    width: int,
    height: int,
    depth: np.ndarray,
    index: np.ndarray,
    weights: np.ndarray,
    with_weights: bool,
) -> None:  # pragma: no cover - compiled; covered through the public functions
    """Z-buffer the triangles ``faces`` (m, 3) over window-space vertices ``x, y, z`` (n,).

    A pixel is covered when its centre is inside or on the triangle; ``z`` is interpolated
    linearly in screen space and the smallest wins (ties: the earlier triangle). Triangles
    with a non-finite corner are skipped. With ``with_weights`` the perspective-correct
    barycentric weights (``inv_w`` = 1/w per vertex) are stored in ``weights`` (h * w, 3).
    """
    for t in range(faces.shape[0]):
        a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
        x0, x1, x2 = x[a], x[b], x[c]
        y0, y1, y2 = y[a], y[b], y[c]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if not (area != 0.0 and np.isfinite(area)):
            continue
        c0 = max(np.ceil(min(x0, x1, x2) - 0.5), 0.0)
        c1 = min(np.floor(max(x0, x1, x2) - 0.5), width - 1.0)
        if c1 < c0:
            continue
        r0 = max(np.ceil(min(y0, y1, y2) - 0.5), 0.0)
        r1 = min(np.floor(max(y0, y1, y2) - 0.5), height - 1.0)
        if r1 < r0:
            continue
        z0, z1, z2 = z[a], z[b], z[c]
        if not (np.isfinite(z0) and np.isfinite(z1) and np.isfinite(z2)):
            continue
        inv_area = 1.0 / area
        positive = area > 0.0
        for row in range(int(r0), int(r1) + 1):
            cy = row + 0.5
            for col in range(int(c0), int(c1) + 1):
                cx = col + 0.5
                # barycentric weight of corner k = edge function of the opposite edge / area
                e0 = _edge(x1, y1, x2, y2, cx, cy)
                e1 = _edge(x2, y2, x0, y0, cx, cy)
                e2 = _edge(x0, y0, x1, y1, cx, cy)
                if positive:
                    if e0 < 0.0 or e1 < 0.0 or e2 < 0.0:
                        continue
                elif e0 > 0.0 or e1 > 0.0 or e2 > 0.0:
                    continue
                l0, l1, l2 = e0 * inv_area, e1 * inv_area, e2 * inv_area
                d = l0 * z0 + l1 * z1 + l2 * z2
                p = row * width + col
                if d < depth[p]:
                    depth[p] = d
                    index[p] = t
                    if with_weights:
                        w0 = l0 * inv_w[a]
                        w1 = l1 * inv_w[b]
                        w2 = l2 * inv_w[c]
                        s = w0 + w1 + w2
                        weights[p, 0] = w0 / s
                        weights[p, 1] = w1 / s
                        weights[p, 2] = w2 / s


def _run_kernel(
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    inv_w: np.ndarray,
    faces: np.ndarray,
    width: int,
    height: int,
    with_weights: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the kernel on per-vertex (n,) arrays (NaN marks unusable vertices) and (m, 3) faces."""
    depth = np.full(width * height, np.inf)
    index = np.full(width * height, -1, dtype=np.int64)
    weights = np.zeros((width * height if with_weights else 1, 3))
    if faces.shape[0]:
        _raster_kernel(
            np.ascontiguousarray(x, dtype=np.float64),
            np.ascontiguousarray(y, dtype=np.float64),
            np.ascontiguousarray(z, dtype=np.float64),
            np.ascontiguousarray(inv_w, dtype=np.float64),
            np.ascontiguousarray(faces, dtype=np.int64),
            int(width),
            int(height),
            depth,
            index,
            weights,
            with_weights,
        )
    return depth, index, weights


def rasterize_triangles(clip: np.ndarray, *, width: int, height: int) -> Fragments:
    """Z-buffer triangles given in clip coordinates.

    Args:
        clip: (m, 3, 4) float64 clip coordinates of each triangle's corners.
        width, height: image size in pixels.

    Returns:
        :class:`Fragments` with the triangle id and perspective-correct weights per pixel.
    """
    corners = np.asarray(clip, dtype=np.float64).reshape(-1, 4)
    win, inv_w = clip_to_window(corners, width, height)
    z = win[:, 2]
    with np.errstate(invalid="ignore"):
        z = np.where(np.isfinite(inv_w) & (np.abs(z) <= 1.0), z, np.nan)  # drop, not clip
    faces = np.arange(len(corners), dtype=np.int64).reshape(-1, 3)
    depth, index, weights = _run_kernel(win[:, 0], win[:, 1], z, inv_w, faces, width, height, True)
    return Fragments(
        index.reshape(height, width),
        weights.reshape(height, width, 3),
        depth.reshape(height, width),
    )


def depth_buffer(
    pixels: np.ndarray, depth: np.ndarray, faces: np.ndarray, *, width: int, height: int
) -> DepthImage:
    """Depth image of a triangle mesh from its projected vertices.

    Args:
        pixels: (n, 2) float64 projected vertex positions ``(u, v)`` in pixels, pixel (0, 0) the
            centre of the top-left pixel (``Camera.project``); NaN for vertices that do not
            project (behind the camera, say).
        depth: (n,) float64 camera z of the vertices, mesh unit.
        faces: (m, 3) int64 vertex indices.
        width, height: image size in pixels.

    Returns:
        :class:`DepthImage`: the nearest surface's camera z per pixel centre and its face.
        Faces with a corner that does not project or lies at or behind the camera (depth <= 0)
        are left out (not clipped).
    """
    uv = check_array(pixels, "pixels", shape=(None, 2), dtype=np.float64, finite=False)
    z = check_array(depth, "depth", shape=(len(uv),), dtype=np.float64, finite=False)
    f = check_array(faces, "faces", shape=(None, 3), dtype=np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        # nearest = largest 1/z = smallest -1/z; 1/z is linear in the image of a plane.
        # NaN (a vertex that does not project or lies behind the camera) drops its faces.
        key = np.where((z > 0) & np.isfinite(uv).all(axis=1), -1.0 / z, np.nan)
    buf, index, _ = _run_kernel(uv[:, 0] + 0.5, uv[:, 1] + 0.5, key, key, f, width, height, False)
    with np.errstate(divide="ignore"):
        out = np.where(index >= 0, -1.0 / buf, np.inf)
    return DepthImage(out.reshape(height, width), index.reshape(height, width))


class _ZBuffer:
    """Depth test of point-splat batches: the nearest fragment per pixel wins."""

    def __init__(self, width: int, height: int) -> None:
        self.depth = np.full(width * height, np.inf)
        self.index = np.full(width * height, -1, dtype=np.int64)

    def merge(self, pixel: np.ndarray, depth: np.ndarray, index: np.ndarray) -> None:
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

    def result(self, width: int, height: int) -> Fragments:
        return Fragments(
            self.index.reshape(height, width),
            np.zeros((height, width, 3)),
            self.depth.reshape(height, width),
        )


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
            zbuf.merge(py[near] * width + px[near], z[near], ids[near])
    return zbuf.result(width, height)
