"""Global colour normalisation of a set of images to a reference (seed 003 c, eq. 4-6).

Seed 003 (``method="meanstd"``), per image ``i`` and, here, per colour channel::

    mean_i = (1/N) sum Im_i                                  (4)
    std_i  = sqrt((1/N) sum (Im_i - mean_i)²)                (5)
    J_i    = (referenceStd / std_i) (Im_i - mean_i) + referenceMean   (6)

with N the number of pixels (inside the mask when one is given) and the middle image as the
reference (the seed's ``Im_middle``; :func:`normalize_colours` takes its index). ``J_i`` is
rounded and clipped to uint8. ``per_channel=False`` uses one mean and std over all channels
(the literal reading of "N = total number of pixels").

The seed's mapping is weak where the statistics are not those of the gain: a saturated
(clipped) image has a smaller std, and two views that see different parts of a scene have
different means whatever the exposure. Beside it:

- ``method="histogram"``: per-channel histogram (CDF) matching inside the masks: any
  monotonic tone curve (gain, offset, gamma) is undone; hand-written in numpy (a 256-entry
  look-up table per channel) because scikit-image's ``match_histograms`` takes no masks.
- ``method="quantile"``: a robust linear gain/offset per channel, fitted by least squares
  to the 2nd..98th percentiles of both images, leaving out percentiles at 0 or 255 (clipped).

:func:`normalization_error` measures a result against the truth (RMS in digital numbers).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from meshwright.core.errors import ValidationError
from meshwright.stereo.rectify import check_image

METHODS = ("meanstd", "histogram", "quantile")


def _check_mask(mask: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    m = np.asarray(mask)
    if m.shape != shape[:2]:
        raise ValidationError(f"`{name}` must have the image's shape {shape[:2]}, got {m.shape}")
    if m.dtype != bool:
        raise ValidationError(f"`{name}` must be a boolean array, got dtype {m.dtype}")
    if not m.any():
        raise ValidationError(
            f"`{name}` is empty (no True pixel): there are no pixels to take statistics from"
        )
    return m


def _channels(image: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """(n, c) float64 values of the pixels inside ``mask`` (all pixels without one)."""
    img = image if image.ndim == 3 else image[:, :, None]
    px = img.reshape(-1, img.shape[2]) if mask is None else img[mask]
    return px.astype(np.float64)


def colour_statistics(
    image: Any, mask: Any = None, *, per_channel: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation of an image (seed 003 eq. 4-5), in digital numbers.

    Args:
        image: (h, w) or (h, w, 3) uint8.
        mask: optional (h, w) bool: statistics over the True pixels only.
        per_channel: one mean/std per channel (c,) or one over all channels (1,).

    Returns:
        mean (c,) float64 and std (c,) float64 (population std, ``1/N``).
    """
    img = check_image(image, "image")
    m = None if mask is None else _check_mask(mask, img.shape, "mask")
    px = _channels(img, m)
    if not per_channel:
        px = px.reshape(-1, 1)
    return px.mean(axis=0), px.std(axis=0)


def _lut_meanstd(src: np.ndarray, ref: np.ndarray, per_channel: bool) -> np.ndarray:
    if not per_channel:
        src, ref = src.reshape(-1, 1), ref.reshape(-1, 1)
    mean_s, std_s = src.mean(axis=0), src.std(axis=0)
    mean_r, std_r = ref.mean(axis=0), ref.std(axis=0)
    if np.any(std_s == 0):
        raise ValidationError(
            "an image (or one of its channels) is constant inside its mask (std = 0): "
            "mean/std normalisation divides by it; use a mask with texture or the "
            "'histogram' normalisation"
        )
    levels = np.arange(256, dtype=np.float64)[:, None]
    return (std_r / std_s) * (levels - mean_s) + mean_r  # (256, c) or (256, 1)


def _lut_histogram(src: np.ndarray, ref: np.ndarray) -> np.ndarray:
    luts = []
    levels = np.arange(256, dtype=np.float64)
    for c in range(src.shape[1]):
        hs = np.bincount(src[:, c].astype(np.int64), minlength=256).astype(np.float64)
        hr = np.bincount(ref[:, c].astype(np.int64), minlength=256).astype(np.float64)
        # mid-point CDFs: a level maps to the reference level at the same rank
        cs = (np.cumsum(hs) - 0.5 * hs) / hs.sum()
        cr = (np.cumsum(hr) - 0.5 * hr) / hr.sum()
        keep = hr > 0
        luts.append(np.interp(cs, cr[keep], levels[keep]))
    return np.stack(luts, axis=1)


def _lut_quantile(src: np.ndarray, ref: np.ndarray) -> np.ndarray:
    q = np.linspace(2.0, 98.0, 49)
    levels = np.arange(256, dtype=np.float64)[:, None]
    gains, offsets = [], []
    for c in range(src.shape[1]):
        # quantiles of the whole sets keep ranks aligned; pairs at a clipped level are dropped
        qs, qr = np.percentile(src[:, c], q), np.percentile(ref[:, c], q)
        keep = (qs > 0) & (qs < 255) & (qr > 0) & (qr < 255)
        if keep.sum() < 2 or np.ptp(qs[keep]) == 0:
            raise ValidationError(
                "an image channel is constant or saturated (0 or 255) nearly everywhere inside "
                "its mask: no tone levels to fit a gain to"
            )
        qs, qr = qs[keep], qr[keep]
        gain, offset = np.polyfit(qs, qr, 1)
        gains.append(gain)
        offsets.append(offset)
    return np.asarray(gains) * levels + np.asarray(offsets)


def _apply_lut(image: np.ndarray, lut: np.ndarray) -> np.ndarray:
    table = np.clip(np.round(lut), 0, 255).astype(np.uint8)  # (256, c) or (256, 1)
    if image.ndim == 2:
        return table[image, 0]
    if table.shape[1] == 1:
        return table[image, 0]
    return np.stack([table[image[:, :, c], c] for c in range(image.shape[2])], axis=2)


def normalize_colours(
    images: Sequence[Any],
    *,
    reference: int | None = None,
    masks: Sequence[Any] | None = None,
    method: str = "meanstd",
    per_channel: bool = True,
) -> list[np.ndarray]:
    """Normalise every image of a set to the reference image's colour statistics.

    Args:
        images: images of one kind, each (h, w) grey or (h, w, 3) RGB uint8 (sizes may
            differ).
        reference: index of the reference image; default the middle one (``len // 2``), the
            seed's ``Im_middle``. The reference comes back unchanged.
        masks: optional (h, w) bool per image: statistics inside the masks only (e.g. the
            foreground), the mapping applied to the whole image.
        method: ``meanstd`` (seed 003 eq. 4-6), ``histogram`` (CDF matching) or ``quantile``
            (robust linear fit ignoring clipped levels); see the module docstring.
        per_channel: ``meanstd`` only: one mean/std per channel (default) or one over all.

    Returns:
        list of uint8 images, shapes as the inputs.

    Raises:
        ValidationError: no images, mixed grey and colour images, a bad reference index,
            masks of the wrong shape or empty, an image that is constant inside its mask.
    """
    if method not in METHODS:
        raise ValidationError(f"`method` must be one of {', '.join(METHODS)}, got {method!r}")
    imgs = [check_image(img, f"images[{i}]") for i, img in enumerate(images)]
    if not imgs:
        raise ValidationError("`images` is empty: give at least one image")
    if len({img.ndim for img in imgs}) != 1:
        raise ValidationError("`images` mixes grey and colour images: convert them to one kind")
    ref_i = len(imgs) // 2 if reference is None else reference
    if isinstance(ref_i, bool) or not isinstance(ref_i, int) or not 0 <= ref_i < len(imgs):
        raise ValidationError(
            f"`reference` must be an image index in [0, {len(imgs) - 1}], got {reference!r}"
        )
    if masks is not None and len(masks) != len(imgs):
        raise ValidationError(f"`masks` holds {len(masks)} masks for {len(imgs)} images")
    ms = [
        None if masks is None else _check_mask(masks[i], img.shape, f"masks[{i}]")
        for i, img in enumerate(imgs)
    ]
    ref = _channels(imgs[ref_i], ms[ref_i])
    out = []
    for i, img in enumerate(imgs):
        if i == ref_i:
            out.append(img.copy())
            continue
        src = _channels(img, ms[i])
        if method == "meanstd":
            lut = _lut_meanstd(src, ref, per_channel)
        elif method == "histogram":
            lut = _lut_histogram(src, ref)
        else:
            lut = _lut_quantile(src, ref)
        out.append(_apply_lut(img, lut))
    return out


def normalization_error(image: Any, truth: Any, mask: Any = None) -> float:
    """RMS difference between a normalised image and the truth, digital numbers (0..255).

    Args:
        image, truth: (h, w[, 3]) uint8 of one shape.
        mask: optional (h, w) bool: compare only there.
    """
    a, b = check_image(image, "image"), check_image(truth, "truth")
    if a.shape != b.shape:
        raise ValidationError(f"`image` {a.shape} and `truth` {b.shape} differ in shape")
    m = None if mask is None else _check_mask(mask, a.shape, "mask")
    diff = _channels(a, m) - _channels(b, m)
    return float(np.sqrt(np.mean(diff**2)))
