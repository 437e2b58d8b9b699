"""Texture baking: texel colours into an image, unseen texels filled, charts padded.

:func:`bake_texture` takes the colours computed at the texel samples of
:func:`meshwright.texture.atlas.texel_samples` (e.g. blended from photos) and makes the
texture image:

1. each texel gets the mean colour of its seen samples whose face contains the texel centre
   (the one texel of a face too small for a texel centre counts only where no such sample is);
2. chart texels without a seen sample are filled, unless a constant fill colour is given: ring
   by ring from their seen neighbours of the same chart (averaging 3 x 3 dilation restricted to
   the chart, so touching charts of hand-made atlases do not bleed into each other), and charts
   that nothing saw from the nearest seen texel on the surface (3D), so the colour continues
   across chart seams;
3. the charts are dilated ``padding`` texels into the background by the same averaging
   dilation, so bilinear lookups and mip-map levels at a chart border read chart colours, not
   the background (seams);
4. the rest of the image gets a background colour (the mean chart colour by default: what coarse
   mip levels average in stays close to the surface's colour).

The dilation is a numba loop over the growing front (no library dilates with averaging inside
labelled regions); the nearest-texel fill uses SciPy's KD-tree.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numba
import numpy as np

from meshwright.core.errors import ValidationError

if TYPE_CHECKING:  # pragma: no cover
    from meshwright.texture.atlas import TexelSamples

__all__ = ["bake_texture", "dilate_colours"]

#: colour of chart texels when nothing at all was seen and no fill colour is given
_GREY = (128.0, 128.0, 128.0)
#: the labels argument of the dilation when labels are not used
_NO_LABELS = np.zeros((1, 1), dtype=np.int64)


def _colour(value: Sequence[int] | None, name: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.isfinite(arr).all() or (arr < 0).any() or (arr > 255).any():
        raise ValidationError(f"`{name}` must be three values in 0..255, got {value!r}")
    return arr


@numba.njit(cache=True, nogil=True)
def _dilate_kernel(
    img: np.ndarray,
    known: np.ndarray,
    labels: np.ndarray,
    allowed: np.ndarray,
    steps: int,
    match_labels: bool,
) -> None:  # pragma: no cover - compiled; covered through dilate_colours
    """Grow ``known`` into ``allowed`` pixels in place, ``steps`` rings (all when < 0).

    ``img`` (h, w, 3) float64, ``known`` / ``allowed`` (h, w) bool, ``labels`` (h, w) int64.
    """
    h, w = known.shape
    queued = np.zeros((h, w), dtype=np.bool_)
    frontier = np.empty(h * w, dtype=np.int32)  # flat pixel indices, each queued once
    count = 0
    for r in range(h):
        for c in range(w):
            if known[r, c] or not allowed[r, c]:
                continue
            hit = False
            for rr in range(max(r - 1, 0), min(r + 2, h)):
                for cc in range(max(c - 1, 0), min(c + 2, w)):
                    if known[rr, cc] and (not match_labels or labels[rr, cc] == labels[r, c]):
                        hit = True
                        break
                if hit:
                    break
            if hit:
                queued[r, c] = True
                frontier[count] = r * w + c
                count += 1
    step = 0
    while count > 0 and (steps < 0 or step < steps):
        values = np.empty((count, 3), dtype=img.dtype)
        for k in range(count):
            r, c = frontier[k] // w, frontier[k] % w
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            n = 0
            for rr in range(max(r - 1, 0), min(r + 2, h)):
                for cc in range(max(c - 1, 0), min(c + 2, w)):
                    if known[rr, cc] and (not match_labels or labels[rr, cc] == labels[r, c]):
                        s0 += img[rr, cc, 0]
                        s1 += img[rr, cc, 1]
                        s2 += img[rr, cc, 2]
                        n += 1
            values[k, 0] = s0 / n
            values[k, 1] = s1 / n
            values[k, 2] = s2 / n
        for k in range(count):
            r, c = frontier[k] // w, frontier[k] % w
            img[r, c, 0] = values[k, 0]
            img[r, c, 1] = values[k, 1]
            img[r, c, 2] = values[k, 2]
            known[r, c] = True
        step += 1
        if steps >= 0 and step >= steps:
            break
        # the next ring: allowed unknown neighbours (same label) of the pixels just filled
        fresh = 0
        for k in range(count):
            r, c = frontier[k] // w, frontier[k] % w
            for rr in range(max(r - 1, 0), min(r + 2, h)):
                for cc in range(max(c - 1, 0), min(c + 2, w)):
                    if known[rr, cc] or queued[rr, cc] or not allowed[rr, cc]:
                        continue
                    if match_labels and labels[rr, cc] != labels[r, c]:
                        continue
                    queued[rr, cc] = True
                    frontier[count + fresh] = rr * w + cc
                    fresh += 1
        for k in range(fresh):  # forward copy: safe although the ranges may overlap
            frontier[k] = frontier[count + k]
        count = fresh


def dilate_colours(
    image: np.ndarray,
    known: np.ndarray,
    steps: int | None,
    *,
    allowed: np.ndarray | None = None,
    labels: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Grow known colours into unknown pixels ring by ring (averaging 3 x 3 dilation).

    Each step, every unknown pixel (inside ``allowed``) with at least one known 8-neighbour
    (of the same label, with ``labels``) gets the mean of those neighbours and becomes known.

    Args:
        image: (h, w, 3) colours (values at unknown pixels are ignored).
        known: (h, w) bool pixels whose colour is known.
        steps: number of rings grown; None: until nothing more can be reached.
        allowed: (h, w) bool pixels that may be filled (default: all).
        labels: (h, w) int64 chart label per pixel: colours spread only between pixels of
            the same label (so touching charts do not bleed into each other).

    Returns:
        ((h, w, 3) float32 image, (h, w) bool known) after the dilation (new arrays).
    """
    img = np.array(image, dtype=np.float32)  # values at unknown pixels are never read
    done = np.array(known, dtype=bool)
    ok = np.ones(done.shape, bool) if allowed is None else np.asarray(allowed, dtype=bool)
    lab = _NO_LABELS if labels is None else np.asarray(labels, np.int64)
    if labels is not None and lab.shape != done.shape:
        raise ValidationError(f"`labels` must have shape {done.shape}, got {lab.shape}")
    _dilate_kernel(img, done, lab, ok, -1 if steps is None else int(steps), labels is not None)
    return img, done


def _nearest_on_surface(
    points: np.ndarray, image: np.ndarray, known: np.ndarray, chart: np.ndarray, todo: np.ndarray
) -> None:
    """Fill ``todo`` pixels in place from the nearest known texel in 3D (KD-tree).

    ``points`` (h * w, 3): a surface point per pixel (rows of non-chart pixels are unused).
    """
    import cv2
    from scipy.spatial import cKDTree

    # the nearest known point to an unknown one lies on the known region's border: known
    # texels next to an unknown or an off-chart texel
    ring = np.ones((3, 3), np.uint8)
    border = known & cv2.dilate((~known).astype(np.uint8), ring).astype(bool)
    border |= known & ~cv2.erode(chart.astype(np.uint8), ring).astype(bool)
    src = np.flatnonzero(border.ravel())
    dst = np.flatnonzero(todo.ravel())
    _, nearest = cKDTree(points[src]).query(points[dst], workers=2)
    flat = image.reshape(-1, 3)
    flat[dst] = flat[src[nearest]]


def _label_image(texels: TexelSamples, flat: np.ndarray, chart: np.ndarray) -> np.ndarray:
    """(h, w) int64 chart label per texel (-1 off the charts)."""
    height, width = texels.size
    labels = np.full(height * width, -1, dtype=np.int64)
    if texels.face_chart is not None:
        labels[flat] = texels.face_chart[texels.samples.face]
        return labels.reshape(height, width)
    import cv2

    _, comp = cv2.connectedComponents(chart.astype(np.uint8), connectivity=8)
    out = comp.astype(np.int64) - 1
    return np.asarray(out)


def bake_texture(
    texels: TexelSamples,
    colours: np.ndarray,
    seen: np.ndarray,
    *,
    padding: int = 4,
    fill_colour: Sequence[int] | None = None,
    background: Sequence[int] | None = None,
) -> np.ndarray:
    """Write texel colours into a texture image, fill what no photo saw, pad the charts.

    Args:
        texels: the texel samples the colours belong to (:func:`~.atlas.texel_samples`).
        colours: (n, 3) RGB in [0, 255] per texel sample (float or uint8); NaN rows count as
            unseen.
        seen: (n,) bool: whether the sample's colour is known.
        padding: texels the charts are dilated into the background (>= 0); 4 keeps bilinear
            lookups and the first mip levels at chart borders free of background.
        fill_colour: RGB for unseen chart texels; default: filled from their neighbours in the
            same chart (ring by ring), and charts seen nowhere from the nearest seen texel on
            the surface (3D).
        background: RGB beyond the padding; default the mean chart colour.

    Returns:
        (h, w, 3) uint8 RGB texture, row 0 at the top (``texels.size``).

    Raises:
        ValidationError: shapes that do not match the texels, a bad colour or padding.
    """
    height, width = texels.size
    n = len(texels)
    cols = np.asarray(colours, dtype=np.float64)
    if cols.shape != (n, 3):
        raise ValidationError(f"`colours` must have shape ({n}, 3), got {cols.shape}")
    ok = np.asarray(seen, dtype=bool)
    if ok.shape != (n,):
        raise ValidationError(f"`seen` must have shape ({n},), got {ok.shape}")
    if isinstance(padding, bool) or not isinstance(padding, (int, np.integer)) or padding < 0:
        raise ValidationError(f"`padding` must be an integer >= 0, got {padding!r}")
    fill = _colour(fill_colour, "fill_colour")
    back = _colour(background, "background")
    covered = np.ones(n, bool) if texels.covered is None else np.asarray(texels.covered)
    flat = texels.ij[:, 0] * width + texels.ij[:, 1]
    image, known, chart = _accumulate(flat, cols, ok, covered, height, width)

    hole = chart & ~known
    if hole.any():
        if fill is None and not known.any():
            warnings.warn("no texel has a colour: the texture is filled with grey", stacklevel=2)
            fill = np.asarray(_GREY)
        if fill is not None:
            image[hole] = fill
        else:
            labels = _label_image(texels, flat, chart)
            _dilate_kernel(image, known, labels, chart, -1, True)
            rest = chart & ~known
            if rest.any():  # charts that nothing saw
                points = np.zeros((height * width, 3), dtype=np.float32)
                points[flat] = texels.samples.points
                _nearest_on_surface(points, image, known, chart, rest)
    if back is None:
        back = _masked_mean(image, chart)
    known = chart.copy()
    if padding:
        _dilate_kernel(image, known, _NO_LABELS, ~chart, int(padding), False)
    return _to_uint8(image, known, back)


@numba.njit(cache=True, nogil=True)
def _accumulate(
    flat: np.ndarray, cols: np.ndarray, ok: np.ndarray, covered: np.ndarray, h: int, w: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Texel colours: the mean of the seen (finite) covered samples of each texel, else of the
    seen samples of faces too small for a texel centre. Returns (image, known, chart)."""
    size = h * w
    sums = np.zeros((size, 3), dtype=np.float32)
    # > 0: covered samples seen; < 0: only samples of tiny faces seen
    count = np.zeros(size, dtype=np.int32)
    chart = np.zeros(size, dtype=np.bool_)
    for second in (False, True):
        for k in range(flat.shape[0]):
            p = flat[k]
            chart[p] = True
            if not ok[k] or covered[k] == second:
                continue
            if second and count[p] > 0:
                continue
            c0, c1, c2 = cols[k, 0], cols[k, 1], cols[k, 2]
            if not (np.isfinite(c0) and np.isfinite(c1) and np.isfinite(c2)):
                continue
            sums[p, 0] += min(max(c0, 0.0), 255.0)
            sums[p, 1] += min(max(c1, 0.0), 255.0)
            sums[p, 2] += min(max(c2, 0.0), 255.0)
            count[p] += -1 if second else 1
    known = count != 0
    for p in range(size):
        if count[p] != 0:
            n = abs(count[p])
            for c in range(3):
                sums[p, c] /= n
    return sums.reshape(h, w, 3), known.reshape(h, w), chart.reshape(h, w)


@numba.njit(cache=True, nogil=True)
def _masked_mean(image: np.ndarray, mask: np.ndarray) -> np.ndarray:  # pragma: no cover
    total = np.zeros(3)
    n = 0
    for r in range(mask.shape[0]):
        for c in range(mask.shape[1]):
            if mask[r, c]:
                for d in range(3):
                    total[d] += image[r, c, d]
                n += 1
    return total / max(n, 1)


@numba.njit(cache=True, nogil=True)
def _to_uint8(image: np.ndarray, known: np.ndarray, back: np.ndarray) -> np.ndarray:
    """(h, w, 3) uint8: rounded ``image`` where ``known``, ``back`` elsewhere."""
    h, w = known.shape
    out = np.empty((h, w, 3), dtype=np.uint8)
    for r in range(h):
        for c in range(w):
            for d in range(3):
                v = image[r, c, d] if known[r, c] else back[d]
                out[r, c, d] = np.uint8(min(max(np.floor(v + 0.5), 0.0), 255.0))
    return out
