"""Laser stripe extraction: subpixel centres of laser lines in images (seed 004, section 2).

Seed 004 reads the 3D points "directly from the image" of the light stripes; this module gives
the image part: per image column (a line running across the image) or per row (a line running
down it), the subpixel centre of each stripe, its uncertainty and a confidence.

Steps (all vectorised with numpy/OpenCV; no loop over pixels):

1. Signal: one colour channel (``auto`` picks the one whose profiles show the strongest narrow
   peaks relative to their noise: the laser's colour, or grey where the laser saturates the
   white parts of a colour image), minus the same channel of a ``background`` frame (the scene
   without the laser) when one is given.
2. Ambient light and board texture: a morphological top-hat along the profile with a flat
   window longer than a stripe removes everything wider than ``max_width`` (shading, gradients,
   dark circles, the board's edges) and keeps narrow bright peaks.
3. Peaks: per profile the strongest peak (or up to ``max_stripes`` separated local maxima),
   kept when above ``min_peak`` and ``min_snr`` times the image noise (a robust estimate from
   second differences along the line).
4. Centre: ``gaussian`` (log-parabola over 5 samples), ``centroid`` (centre of mass) or
   ``steger`` (Hessian normal and second-order Taylor step), see ``_subpixel``.
5. Several stripes: peaks are ranked across the line in the profiles that show all of them, the
   ranks interpolated along the image, and every peak assigned to the nearest track.

Written by hand (OpenCV has no stripe extractor); top-hat, blurs and resizing are OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import cv2
import numpy as np

from meshwright.core.errors import ValidationError
from meshwright.laser import _subpixel

Channel = Literal["auto", "red", "green", "blue", "grey"]
Method = Literal["gaussian", "centroid", "steger"]
Direction = Literal["auto", "columns", "rows"]
_CHANNELS = ("red", "green", "blue", "grey")
_METHODS = ("gaussian", "centroid", "steger")


@dataclass(frozen=True, eq=False)
class StripePoints:
    """Subpixel stripe centres of one image.

    Attributes:
        uv: (n, 2) float64 centres, pixels (OpenCV convention: (0, 0) = centre of the top-left
            pixel).
        sigma: (n,) float64 1-sigma uncertainty of the centre across the line, pixels.
        confidence: (n,) float64 in [0, 1] (peak contrast against the noise, width plausibility).
        stripe: (n,) int64 stripe index (0.. when several lasers), -1 unassigned.
        channel: the channel used ("red", "green", "blue", "grey").
        direction: "columns" (one centre per image column) or "rows" (per image row).
        noise: the image noise estimate, digital numbers.
    """

    uv: np.ndarray
    sigma: np.ndarray
    confidence: np.ndarray
    stripe: np.ndarray
    channel: str = "grey"
    direction: str = "columns"
    noise: float = 0.0

    def __post_init__(self) -> None:
        for name, dt in (("uv", np.float64), ("sigma", np.float64), ("confidence", np.float64)):
            a = np.array(getattr(self, name), dtype=dt)
            a.flags.writeable = False
            object.__setattr__(self, name, a)
        s = np.array(self.stripe, dtype=np.int64)
        s.flags.writeable = False
        object.__setattr__(self, "stripe", s)
        n = len(self.uv)
        if self.uv.shape != (n, 2) or any(
            len(getattr(self, k)) != n for k in ("sigma", "confidence", "stripe")
        ):
            raise ValidationError("StripePoints arrays must have matching lengths, uv (n, 2)")

    def __len__(self) -> int:
        return len(self.uv)

    def select(self, mask: np.ndarray) -> StripePoints:
        """The points where ``mask`` (boolean (n,) or index array) holds."""
        return StripePoints(
            self.uv[mask], self.sigma[mask], self.confidence[mask], self.stripe[mask],
            self.channel, self.direction, self.noise,
        )  # fmt: skip


def _check_image(image: Any, name: str) -> np.ndarray:
    if isinstance(image, (str, bytes)) or image is None:
        raise ValidationError(
            f"`{name}` must be an image array (h, w) or (h, w, 3), got {type(image).__name__}"
        )
    try:
        a = np.asarray(image)
    except Exception as exc:  # pragma: no cover - exotic array-likes
        raise ValidationError(f"`{name}` is not an image array: {exc}") from None
    if a.dtype.kind not in "uif" or a.dtype == np.bool_:
        raise ValidationError(
            f"`{name}` must have an integer or floating dtype (uint8, uint16, float32...), "
            f"got {a.dtype}"
        )
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)):
        raise ValidationError(
            f"`{name}` must be a grey (h, w) or colour (h, w, 3|4) image, got shape {a.shape}"
        )
    if a.size == 0 or min(a.shape[:2]) < 8:
        raise ValidationError(f"`{name}` is empty or too small (shape {a.shape}, need >= 8 x 8)")
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise ValidationError(f"`{name}` contains NaN or infinite values")
    return a


def _channel(a: np.ndarray, name: str) -> np.ndarray:
    """One channel of an RGB(A) or grey image: uint8 kept (fast OpenCV paths), else float32."""
    if a.dtype != np.uint8:
        a = a.astype(np.float32)
    if a.ndim == 2:
        return a
    if name == "grey":
        return np.asarray(cv2.cvtColor(np.ascontiguousarray(a[:, :, :3]), cv2.COLOR_RGB2GRAY))
    return np.ascontiguousarray(a[:, :, _CHANNELS.index(name)])


def _signal(a: np.ndarray, name: str, bg: np.ndarray | None) -> np.ndarray:
    """The channel, minus the background's (float32 then)."""
    s = _channel(a, name)
    if bg is None:
        return s
    return s.astype(np.float32) - _channel(bg, name).astype(np.float32)


def _tophat(s: np.ndarray, length: int) -> np.ndarray:
    """Top-hat along axis 0 (the profile) with a flat window of ``length`` pixels."""
    kernel = np.ones((length, 1), np.uint8)
    return np.asarray(cv2.morphologyEx(s, cv2.MORPH_TOPHAT, kernel))


def _noise(t: np.ndarray, floor: float) -> float:
    """Robust noise of ``t`` from second differences along axis 1 (along the line)."""
    sub = t[:: max(1, t.shape[0] // 64)]
    d2 = sub[:, 2:] - 2.0 * sub[:, 1:-1] + sub[:, :-2]
    return max(float(1.4826 * np.median(np.abs(d2)) / np.sqrt(6.0)), floor)


def _peak_score(t: np.ndarray, length: int, k: int = 1) -> float:
    """How strongly the profiles (columns) of ``t`` show ``k`` narrow peaks each: the weakest
    of the ``k`` strongest separated peaks' lead over the next peak (beyond ``length`` px of
    them), the upper half of the profiles averaged (a line need not cross every profile)."""
    rows = np.arange(t.shape[0])[:, None]
    cols = np.arange(t.shape[1])
    rest = t.copy()
    weakest = np.full(t.shape[1], np.inf, np.float32)
    for _ in range(k):  # k passes over the image, not a pixel loop
        first = rest.argmax(axis=0)
        weakest = np.minimum(weakest, rest[first, cols])
        rest[np.abs(rows - first[None, :]) <= length] = 0
    lead = np.sort(weakest - rest.max(axis=0))
    return float(np.mean(lead[len(lead) // 2 :]))


def _excess(a: np.ndarray, name: str) -> np.ndarray:
    """How much a colour exceeds the other two (>= 0; uint8 kept): a coloured laser's halo,
    zero on white, grey and black surfaces."""
    i = _CHANNELS.index(name)
    chans = [np.ascontiguousarray(a[:, :, j]) for j in (i, (i + 1) % 3, (i + 2) % 3)]
    if a.dtype != np.uint8:
        chans = [c.astype(np.float32) for c in chans]
    return np.asarray(cv2.subtract(chans[0], cv2.max(chans[1], chans[2])).clip(0))


def _choose(
    a: np.ndarray,
    channel: str,
    direction: str,
    max_width: float,
    bg: np.ndarray | None,
    k: int,
    guide: bool,
) -> tuple[str, str, str | None]:
    """Pick channel, direction and the laser colour (or None) on a downsampled copy: the
    candidates whose profiles show the strongest narrow peaks (lead over the next peak)."""
    names = [channel] if channel != "auto" else (["grey"] if a.ndim == 2 else list(_CHANNELS))
    dirs = [direction] if direction != "auto" else ["columns", "rows"]
    auto = channel == "auto" and guide and a.ndim == 3 and bg is None
    colours = ["red", "green", "blue"] if auto else []
    if len(names) == 1 and len(dirs) == 1 and not colours:
        return names[0], dirs[0], None
    f = max(1, min(a.shape[:2]) // 240)
    length = 2 * int(np.ceil(3.0 * max_width / f)) + 3
    size = (a.shape[1] // f, a.shape[0] // f)
    a_small = cv2.resize(a, size, interpolation=cv2.INTER_AREA)
    bg_small = None if bg is None else cv2.resize(bg, size, interpolation=cv2.INTER_AREA)

    def scores(signals: dict[str, np.ndarray], ds: list[str]) -> dict[tuple[str, str], float]:
        out = {}
        for nm, small in signals.items():
            for d in ds:
                p = small if d == "columns" else np.ascontiguousarray(small.T)
                out[nm, d] = _peak_score(_tophat(p, length), length, k)
        return out

    colour = None
    if colours:
        tinted = scores({c: _excess(a_small, c).astype(np.float32) for c in colours}, dirs)
        (c_best, c_dir), c_score = max(tinted.items(), key=lambda kv: kv[1])
        if c_score >= 4.0:  # a coloured line (digital numbers of lead); else none
            # The laser's colour sets the direction; the channel with the strongest peaks
            # across it gives the centres.
            colour, dirs = c_best, [c_dir]
    signals = {nm: _signal(a_small, nm, bg_small).astype(np.float32) for nm in names}
    plain = scores(signals, dirs)
    (name, dirn), _ = max(plain.items(), key=lambda kv: kv[1])
    return name, dirn, colour


def _guided(
    ts: np.ndarray, a: np.ndarray, colour: str, dirn: str, max_width: float, min_snr: float, k: int
) -> np.ndarray:
    """``ts`` kept only within ``2 max_width`` of the coloured line's peaks (per profile)."""
    e = _excess(a, colour)
    if dirn == "rows":
        e = np.ascontiguousarray(e.T)
    half = int(np.ceil(max_width))
    e = np.asarray(cv2.GaussianBlur(e, (1, 2 * half + 1), 0, sigmaY=0.5 * max_width))
    g = _tophat(e, 2 * int(np.ceil(3.0 * max_width)) + 1).astype(np.float32)
    h, w = g.shape
    noise = _noise(g, 0.3)
    if k == 1:
        rows = np.argmax(g, axis=0)[None, :]
    else:
        dil = cv2.dilate(g, np.ones((6 * half + 1, 1), np.uint8))
        rows = np.argpartition(-np.where(g >= dil, g, 0.0), k - 1, axis=0)[:k]
    cols = np.broadcast_to(np.arange(w), rows.shape)
    val = g[rows, cols]
    top = g.max(axis=0)
    ok = val >= max(min_snr * noise, 0.2 * float(np.percentile(top, 90)))
    mark = np.zeros((h, w), np.uint8)
    mark[rows[ok], cols[ok]] = 1
    band = cv2.dilate(mark, np.ones((4 * half + 1, 1), np.uint8))
    return np.where(band > 0, ts, 0.0).astype(np.float32)


def _continuous(col: np.ndarray, across: np.ndarray, n_profiles: int, reach: int = 4) -> np.ndarray:
    """Peaks that continue a line: at least ``reach`` of the ``2 reach`` neighbouring profiles
    hold a peak within 2 px (isolated texture peaks fail)."""
    pos = np.full(n_profiles + 2 * reach, np.nan)
    pos[col + reach] = across
    support = np.zeros(len(col), np.int64)
    for d in range(-reach, reach + 1):  # loop over 2 reach offsets, not pixels
        if d:
            nb = pos[col + reach + d]
            support += np.abs(nb - across) < 2.0
    return support >= reach


def _assign(along: np.ndarray, across: np.ndarray, k: int, n_profiles: int) -> np.ndarray:
    """Stripe index per peak: ranks in full profiles, interpolated, nearest track."""
    if k == 1 or len(along) == 0:
        return np.zeros(len(along), np.int64)
    col = np.round(along).astype(np.int64)
    counts = np.bincount(col, minlength=n_profiles)
    full = counts == k
    if not full.any():
        return np.full(len(along), -1, np.int64)
    order = np.lexsort((across, col))
    sc, sa = col[order], across[order]
    sel = full[sc]
    fc, fa = sc[sel].reshape(-1, k)[:, 0], sa[sel].reshape(-1, k)
    grid = np.arange(n_profiles)
    tracks = np.stack([np.interp(grid, fc, fa[:, j]) for j in range(k)], axis=1)  # (w, k)
    dist = np.abs(tracks[col] - across[:, None])
    lab = np.argmin(dist, axis=1)
    # Half the local track spacing is the catchment; beyond it a peak stays unassigned.
    gaps = np.diff(np.sort(tracks[col], axis=1), axis=1)
    catch = 0.5 * (gaps.min(axis=1) if k > 1 else np.full(len(col), np.inf))
    lab = np.where(dist[np.arange(len(col)), lab] <= catch, lab, -1)
    # Two peaks of one profile on one track: keep the nearer.
    key = col * (k + 1) + np.where(lab >= 0, lab, k)
    d = dist[np.arange(len(col)), np.maximum(lab, 0)]
    o = np.lexsort((d, key))
    dup = np.zeros(len(col), bool)
    dup[o[1:]] = key[o[1:]] == key[o[:-1]]
    return np.where(dup | (lab < 0), -1, lab).astype(np.int64)


def extract_stripes(
    image: Any,
    *,
    background: Any = None,
    channel: Channel = "auto",
    method: Method = "gaussian",
    max_stripes: int = 1,
    min_peak: float | None = None,
    min_snr: float = 6.0,
    max_width: float = 6.0,
    direction: Direction = "auto",
    min_separation: float | None = None,
    steger_sigma: float | None = None,
    colour_guide: bool = True,
) -> StripePoints:
    """Subpixel laser stripe centres of ``image``.

    Args:
        image: (h, w) grey or (h, w, 3|4) RGB(A) image (uint8, uint16 or float).
        background: the same scene without the laser (same shape), subtracted first.
        channel: "auto" (strongest narrow peaks), "red", "green", "blue" or "grey".
        method: "gaussian" (log-parabola fit), "centroid" (centre of mass) or "steger".
        max_stripes: up to this many stripes per profile (several lasers).
        min_peak: smallest peak contrast above the local background, digital numbers; default
            the larger of ``min_snr`` noise and a fifth of the typical stripe contrast.
        min_snr: smallest peak contrast in units of the image noise.
        max_width: largest plausible stripe half-width (Gaussian 1-sigma), pixels; wider
            features count as background.
        direction: "columns" (one centre per column: a line across the image), "rows" (a line
            down the image) or "auto".
        min_separation: smallest distance between two stripes in a profile, pixels (default
            ``3 * max_width``).
        steger_sigma: smoothing of Steger's derivatives, pixels (default the stripe width).
        colour_guide: with ``channel="auto"``, a colour image and no background, look for
            the line where one colour exceeds the others (a coloured laser on neutral
            surfaces) and take the centres within ``2 max_width`` of it; ignored when no
            coloured line is found.

    Returns:
        :class:`StripePoints` ordered by stripe, then along the line.
    """
    a = _check_image(image, "image")
    bg = None if background is None else _check_image(background, "background")
    if bg is not None and bg.shape != a.shape:
        raise ValidationError(f"`background` has shape {bg.shape}, the image {a.shape}")
    if channel not in ("auto", *_CHANNELS):
        raise ValidationError(f"`channel` must be auto, red, green, blue or grey, got {channel!r}")
    if a.ndim == 2 and channel not in ("auto", "grey"):
        raise ValidationError(f"`channel` {channel!r} needs a colour image; this one is grey")
    if method not in _METHODS:
        raise ValidationError(f"`method` must be gaussian, centroid or steger, got {method!r}")
    if direction not in ("auto", "columns", "rows"):
        raise ValidationError(f"`direction` must be auto, columns or rows, got {direction!r}")
    if isinstance(max_stripes, bool) or not isinstance(max_stripes, (int, np.integer)):
        raise ValidationError(f"`max_stripes` must be an integer >= 1, got {max_stripes!r}")
    if max_stripes < 1:
        raise ValidationError(f"`max_stripes` must be an integer >= 1, got {max_stripes!r}")
    for nm, v in (("min_snr", min_snr), ("max_width", max_width)):
        if not np.isfinite(v) or v <= 0:
            raise ValidationError(f"`{nm}` must be a positive number, got {v!r}")
    name, dirn, colour = _choose(
        a, str(channel), str(direction), float(max_width), bg, int(max_stripes), colour_guide
    )
    s = _signal(a, name, bg)
    if dirn == "rows":
        s = np.ascontiguousarray(s.T)
    h, w = s.shape
    t = _tophat(s, 2 * int(np.ceil(3.0 * max_width)) + 1).astype(np.float32)
    floor = 0.3 if a.dtype.kind in "ui" else 1e-6 * max(float(np.abs(s).max()), 1e-12)
    noise = _noise(t, floor)
    # Detection on a lightly smoothed copy (saturated plateaus, noise), centres on ``t``.
    ts = np.asarray(cv2.GaussianBlur(t, (1, 5), 0, sigmaY=1.0))
    if colour is not None:
        ts = _guided(ts, a, colour, dirn, max_width, min_snr, int(max_stripes))
    k = int(max_stripes)
    if k == 1:
        row = np.argmax(ts, axis=0)[None, :]
    else:
        sep = float(3.0 * max_width if min_separation is None else min_separation)
        dil = cv2.dilate(ts, np.ones((2 * int(np.ceil(sep)) + 1, 1), np.uint8))
        score = np.where(ts >= dil, ts, 0.0)
        row = np.argpartition(-score, k - 1, axis=0)[:k] if k < h else np.indices((h, w))[0]
    col = np.broadcast_to(np.arange(w), row.shape)
    row, col = row.ravel(), col.ravel()
    peak = t[row, col]
    top = t.max(axis=0)
    auto = 0.2 * float(np.percentile(top, 90)) if min_peak is None else float(min_peak)
    thr = max(min_snr * noise, auto)
    edge = 3
    keep = (peak >= thr) & (ts[row, col] > 0) & (row >= edge) & (row < h - edge)
    row, col, peak = row[keep], col[keep], peak[keep]
    off, sig, width = _subpixel.gaussian_fit(t, row, col, noise)
    ok = np.isfinite(width) & (width <= max_width) & (width >= 0.3)
    row, col, peak, off, sig, width = (x[ok] for x in (row, col, peak, off, sig, width))
    typical = float(np.median(width)) if len(width) else 1.0
    dc = np.zeros(len(row))
    if method == "centroid":
        half = int(np.clip(np.ceil(2.0 * typical), 2, 3 * max_width))
        off, sig, _ = _subpixel.centroid(t, row, col, noise, half)
    elif method == "steger":
        ss = float(max(1.0, typical) if steger_sigma is None else steger_sigma)
        off, dc, sig, _ = _subpixel.steger(t, row, col, noise, ss)
    across, along = row + off, col + dc
    if k == 1 and len(row):
        good = _continuous(col, across, w)
        across, along, peak, sig, width = (x[good] for x in (across, along, peak, sig, width))
    snr = peak / noise
    c_snr = snr**2 / (snr**2 + (2.0 * min_snr) ** 2)
    c_w = np.exp(-0.5 * (np.log(np.maximum(width, 1e-3) / max(typical, 1e-3)) / 0.5) ** 2)
    conf = np.clip(c_snr * c_w, 0.0, 1.0)
    lab = _assign(along, across, k, w)
    order = np.lexsort((along, np.where(lab < 0, k, lab)))
    uv = np.stack([along, across], axis=1) if dirn == "columns" else np.stack([across, along], 1)
    return StripePoints(uv[order], sig[order], conf[order], lab[order], name, dirn, noise)
