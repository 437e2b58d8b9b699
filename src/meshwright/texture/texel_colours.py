"""Texel colours from the vertices' visibility: the fast path of texture baking.

Testing visibility at every texel of a 4096 x 4096 atlas (13 million samples x every photo)
costs tens of seconds. Where the mesh's triangles are small next to the photos' resolution of
the surface (a laser or stereo scan), the per-vertex visibility and blending weights vary
little across a triangle, so each texel takes them from its face's corners:

- its projected pixel in photo ``i`` is the barycentric interpolation of the corners' pixels
  (the perspective error over a triangle a few pixels wide is far below a pixel);
- its weight for photo ``i`` is the barycentric interpolation of the corners' weights when all
  three corners see the photo (one occluded or out-of-frame corner: weight 0, so no colour is
  pulled across an occlusion edge); for ``best`` (one photo per vertex) the texel takes the
  photo of the largest interpolated weight;
- its colour is the photos' bilinear samples, radiometrically corrected per photo, blended by
  seed 002 eq. 2.17 ``T = sum w_i C_i / sum w_i``.

One fused numba loop (parallel over texels) does all of it: no (texels x photos x 3) arrays.
:func:`meshwright.texture.visibility.visibility` on the texel samples is the exact path (for
coarse meshes whose triangles cover many pixels).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numba
import numpy as np

from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh


def _radiometric_arrays(radio: Any, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(k, 3, 3) matrices, (k, 3) offsets, (k, 3) exponents and the model code (0 affine,
    1 power law) of a :class:`~meshwright.texture.radiometric.Radiometric`, or identities."""
    if radio is None:
        return (
            np.repeat(np.eye(3)[None], k, axis=0),
            np.zeros((k, 3)),
            np.ones((k, 3)),
            0,
        )
    matrices = np.ascontiguousarray(radio.matrices, dtype=np.float64)
    offsets = np.ascontiguousarray(radio.offsets, dtype=np.float64)
    exponents = np.ascontiguousarray(radio.exponents, dtype=np.float64)
    if matrices.shape != (k, 3, 3):
        raise ValidationError(f"the radiometric correction is for {len(matrices)} photos, not {k}")
    gains = np.ascontiguousarray(radio.gains, dtype=np.float64)
    if radio.model == "gamma":
        return np.repeat(np.eye(3)[None], k, axis=0) * gains[:, None, :], offsets, exponents, 1
    return matrices, offsets, exponents, 0


def _stack_images(images: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(k, hmax, wmax, 3) uint8 stack and (k, 2) int64 (h, w) of each photo."""
    sizes = np.array([(im.shape[0], im.shape[1]) for im in images], dtype=np.int64)
    stack = np.zeros((len(images), int(sizes[:, 0].max()), int(sizes[:, 1].max()), 3), np.uint8)
    for i, im in enumerate(images):
        arr = np.asarray(im)
        if arr.ndim == 2:
            arr = np.repeat(arr[:, :, None], 3, axis=2)
        stack[i, : arr.shape[0], : arr.shape[1]] = arr[:, :, :3]
    return stack, sizes


@numba.njit(cache=True, nogil=True, inline="always")
def _sample(
    i: int,
    u: float,
    v: float,
    stack: np.ndarray,
    sizes: np.ndarray,
    matrices: np.ndarray,
    offsets: np.ndarray,
    exponents: np.ndarray,
    power_law: int,
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """Photo i's bilinear colour at pixel (u, v), radiometrically corrected, clipped."""
    h, w = sizes[i, 0], sizes[i, 1]
    u = min(max(u, 0.0), w - 1.0)
    v = min(max(v, 0.0), h - 1.0)
    u0 = min(int(np.floor(u)), max(w - 2, 0))
    v0 = min(int(np.floor(v)), max(h - 2, 0))
    u1 = min(u0 + 1, w - 1)
    v1 = min(v0 + 1, h - 1)
    fu = u - u0
    fv = v - v0
    w00 = (1.0 - fu) * (1.0 - fv)
    w01 = fu * (1.0 - fv)
    w10 = (1.0 - fu) * fv
    w11 = fu * fv
    x0 = (
        w00 * stack[i, v0, u0, 0]
        + w01 * stack[i, v0, u1, 0]
        + w10 * stack[i, v1, u0, 0]
        + w11 * stack[i, v1, u1, 0]
    )
    x1 = (
        w00 * stack[i, v0, u0, 1]
        + w01 * stack[i, v0, u1, 1]
        + w10 * stack[i, v1, u0, 1]
        + w11 * stack[i, v1, u1, 1]
    )
    x2 = (
        w00 * stack[i, v0, u0, 2]
        + w01 * stack[i, v0, u1, 2]
        + w10 * stack[i, v1, u0, 2]
        + w11 * stack[i, v1, u1, 2]
    )
    if power_law == 1:
        y0 = 255.0 * matrices[i, 0, 0] * (max(x0, 0.0) / 255.0) ** exponents[i, 0]
        y1 = 255.0 * matrices[i, 1, 1] * (max(x1, 0.0) / 255.0) ** exponents[i, 1]
        y2 = 255.0 * matrices[i, 2, 2] * (max(x2, 0.0) / 255.0) ** exponents[i, 2]
    else:
        m = matrices[i]
        y0 = m[0, 0] * x0 + m[0, 1] * x1 + m[0, 2] * x2 + offsets[i, 0]
        y1 = m[1, 0] * x0 + m[1, 1] * x1 + m[1, 2] * x2 + offsets[i, 1]
        y2 = m[2, 0] * x0 + m[2, 1] * x1 + m[2, 2] * x2 + offsets[i, 2]
    return min(max(y0, 0.0), 255.0), min(max(y1, 0.0), 255.0), min(max(y2, 0.0), 255.0)


@numba.njit(cache=True, nogil=True, parallel=True)
def _blend_texels(
    faces: np.ndarray,
    face: np.ndarray,
    bary: np.ndarray,
    vweights: np.ndarray,
    vpixels: np.ndarray,
    stack: np.ndarray,
    sizes: np.ndarray,
    matrices: np.ndarray,
    offsets: np.ndarray,
    exponents: np.ndarray,
    power_law: int,
    best: int,
    out: np.ndarray,
    seen: np.ndarray,
) -> None:  # pragma: no cover - compiled
    n = face.shape[0]
    k = vweights.shape[1]
    for t in numba.prange(n):
        f = face[t]
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        ba, bb, bc = bary[t, 0], bary[t, 1], bary[t, 2]
        acc0 = 0.0
        acc1 = 0.0
        acc2 = 0.0
        total = 0.0
        pick = -1
        pick_w = 0.0
        for i in range(k):
            wa, wb, wc = vweights[a, i], vweights[b, i], vweights[c, i]
            w = ba * wa + bb * wb + bc * wc
            if best == 1:
                if w > pick_w:
                    pick_w = w
                    pick = i
                continue
            if wa <= 0.0 or wb <= 0.0 or wc <= 0.0:
                continue
            u = ba * vpixels[a, i, 0] + bb * vpixels[b, i, 0] + bc * vpixels[c, i, 0]
            v = ba * vpixels[a, i, 1] + bb * vpixels[b, i, 1] + bc * vpixels[c, i, 1]
            if not (u == u and v == v):
                continue
            y0, y1, y2 = _sample(i, u, v, stack, sizes, matrices, offsets, exponents, power_law)
            acc0 += w * y0
            acc1 += w * y1
            acc2 += w * y2
            total += w
        if best == 1:
            if pick >= 0:
                u = ba * vpixels[a, pick, 0] + bb * vpixels[b, pick, 0] + bc * vpixels[c, pick, 0]
                v = ba * vpixels[a, pick, 1] + bb * vpixels[b, pick, 1] + bc * vpixels[c, pick, 1]
                if u == u and v == v:
                    y0, y1, y2 = _sample(
                        pick, u, v, stack, sizes, matrices, offsets, exponents, power_law
                    )
                    out[t, 0], out[t, 1], out[t, 2] = y0, y1, y2
                    seen[t] = True
            continue
        if total > 0.0:
            out[t, 0] = acc0 / total
            out[t, 1] = acc1 / total
            out[t, 2] = acc2 / total
            seen[t] = True


def texel_colours_from_vertices(
    mesh: Mesh,
    texels: Any,
    vertex_pixels: np.ndarray,
    vertex_weights: np.ndarray,
    images: Sequence[np.ndarray],
    *,
    radio: Any = None,
    best: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Blended, corrected colours of every texel from the vertices' visibility and weights.

    Args:
        mesh: the mesh whose ``faces`` the texels lie on (vertices as in ``vertex_pixels``).
        texels: :class:`~meshwright.texture.atlas.TexelSamples` with ``barycentric``.
        vertex_pixels: (n_vertices, k, 2) float64 projected pixels of the vertices
            (``Visibility.pixels`` of the vertex samples), NaN behind a camera.
        vertex_weights: (n_vertices, k) float64 blending weights of the vertices (0 where not
            visible), e.g. :func:`meshwright.texture.blend.blend_weights`.
        images: k (h_i, w_i, 3) uint8 photos.
        radio: a :class:`~meshwright.texture.radiometric.Radiometric` to apply, or None.
        best: one photo per texel (the ``best`` blending mode) instead of the weighted mean.

    Returns:
        ((n_texels, 3) float64 colours in digital numbers, NaN where unseen; (n_texels,) bool
        seen).

    Raises:
        ValidationError: shapes that do not fit, texels without barycentric coordinates.
    """
    bary = getattr(texels, "barycentric", None)
    if bary is None:
        raise ValidationError("`texels` need barycentric coordinates (texel_samples gives them)")
    k = len(images)
    nv = mesh.n_vertices
    px = np.ascontiguousarray(vertex_pixels, dtype=np.float64)
    wt = np.ascontiguousarray(vertex_weights, dtype=np.float64)
    if px.shape != (nv, k, 2) or wt.shape != (nv, k):
        raise ValidationError(
            f"vertex pixels {px.shape} and weights {wt.shape} must be ({nv}, {k}, 2) and "
            f"({nv}, {k}) for {nv} vertices and {k} photos"
        )
    stack, sizes = _stack_images(images)
    matrices, offsets, exponents, power_law = _radiometric_arrays(radio, k)
    face = np.ascontiguousarray(texels.samples.face, dtype=np.int64)
    n = len(face)
    out = np.full((n, 3), np.nan)
    seen = np.zeros(n, dtype=np.bool_)
    _blend_texels(
        np.ascontiguousarray(mesh.faces, dtype=np.int64),
        face,
        np.ascontiguousarray(bary, dtype=np.float64),
        wt,
        px,
        stack,
        sizes,
        matrices,
        offsets,
        exponents,
        power_law,
        1 if best else 0,
        out,
        seen,
    )
    return out, seen
