"""Radiometric correction between photos: per-photo colour transforms solved jointly.

Seed 000 lists "differences in color and illumination" between the photos of an object as a
problem of photorealistic texturing, and seed 002 notes that "the color information from images
may be different due to the light variations or camera color balance", which "must be" adjusted
before blending. With a view-independent (Lambertian) surface, every photo that sees a surface
point should report the same colour once its exposure is undone; the samples that several
photos see tie the photos together.

Model of photo ``i`` (per channel ``c``; ``x`` = the photo's value in digital numbers, ``x'`` =
the value in the reference photo's radiometry):

- ``gain``:         ``x' = a_ic x``
- ``gain-offset``:  ``x' = a_ic x + b_ic`` (default)
- ``matrix``:       ``x' = M_i x + b_i`` (3 x 3 colour matrix and offset: cross-channel
  white balance)
- ``gamma``:        ``x' = 255 a_ic (x / 255) ^ g_ic`` (a power law, fitted as a line in log
  space). A camera's response ``x = 255 (e L) ^ (1 / gamma)`` (exposure ``e``, radiance ``L``)
  makes the relation between two photos exactly a power law, which the affine models only
  approximate.

Estimation (written here: no library solves this joint problem; numpy and scipy.sparse), in
two stages over the samples seen by at least two photos (positive weight), leaving out clipped
values (0 or 255; below 4 for ``gamma``); the result maps every photo into the radiometry of
photo ``reference`` (whose transform is the identity):

1. Pairwise start: for every such sample, photo pair ``i < j`` and channel one residual
   ``f_i(x_pi) - f_j(x_pj)``, linear in the unknowns of all photos; solved together by
   weighted linear least squares (a sparse design matrix, normal equations of size k q),
   pair weights ``sqrt(w_pi w_pj)`` (blend weights normalised per sample), two Huber passes
   (``delta = 1.345 sigma``, ``sigma`` from the median absolute residual). These residuals
   vanish when every transform maps to one and the same constant colour, and holding the
   reference photo fixed does not remove that direction: where the photos overlap only in a
   chain or a ring (photos around an object, each seeing mostly its neighbours' part of the
   surface), the samples the reference does not see have no anchor, and all other
   transforms shrink together towards a constant (gains ~0.01 on the Middlebury temple
   ring). The gauge is therefore fixed over all photos instead (the mean of all photos'
   parameters is the identity: mean gain 1, mean offset 0; Lagrange multipliers), on which
   the residuals are positive definite, so that no common collapse is feasible; the
   transforms are then re-expressed relative to the reference (``f_i' = f_ref^-1 o f_i``).
   A weak prior about the identity (``GAIN_PRIOR_SIGMA`` on gains, ``MATRIX_PRIOR_SIGMA``
   on the entries of a colour matrix, in units of the residual scale) keeps directions the
   samples do not determine (a photo with few samples; a nearly grey surface, on which the
   input channels of a colour matrix are interchangeable) at the identity. The residuals
   put the noise of both photos into the regressors, which biases the transforms towards
   "all photos equally flat" (by ~1 % in gain on the narrow colour range of a face).
2. Maximum-likelihood refinement: the unknowns are the transforms *and* the true colour of
   every sample, the noise is on the observations only: ``x_pi = h_i(t_p) + e`` with ``h_i``
   the inverse of photo i's correction. Gauss-Newton per channel with the sample colours
   eliminated (Schur complement, as in bundle adjustment), converging in a few steps from
   the start, plus a weak prior on the spread of the log gains about their mean over all
   photos (independent of the reference; a gain of 0 costs infinitely much). Tukey's
   biweight (``c = 4.685 sigma``, zero weight beyond) on the observation residuals
   standardised by their leverage on the sample colour (``r / sqrt(1 - h)``: otherwise the
   photo with the larger gain gets the smaller residuals and the larger weights, which
   biases the gains as a wrong error-variance ratio does in errors-in-variables
   regression), so misregistered samples near depth edges or specular spots do not bias
   the gains (Huber alone leaves ~1.5 % gain error with 5 % gross outliers). The colour
   matrix model keeps the pairwise matrices and refines a per-channel gain and offset after
   them: a full 3 x 3 forward model with free sample colours is degenerate (on a nearly grey
   surface, rank-deficient matrices let every photo explain its own values, and the fit
   falls apart).

Residuals of the ``gamma`` model are in log space, weighted by the squared value, so that all
models minimise approximately the same digital-number residual.

``rms_before`` / ``rms_after``: the root mean square deviation of each photo's value from the
weighted mean of all photos that see the sample, over the samples of the fit and their
unclipped channels, in digital numbers, before and after the correction (outliers included).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.sparse as sp

from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import ValidationError
from meshwright.texture._radiometric_ml import GAIN_PRIOR_SIGMA, _refine, _transform

__all__ = [
    "RADIOMETRIC_MODELS",
    "Radiometric",
    "RadiometricModel",
    "apply_radiometric",
    "radiometric_gains",
]

RadiometricModel = Literal["gain-offset", "gain", "matrix", "gamma"]
RADIOMETRIC_MODELS: tuple[str, ...] = ("gain-offset", "gain", "matrix", "gamma")

#: Values at or beyond these (digital numbers) count as clipped and are left out of the fit.
CLIP_LOW = 0.5
CLIP_HIGH = 254.5
#: The gamma model also leaves out values below this (the log of a dark value is all noise).
GAMMA_LOW = 4.0
#: Below this standard deviation (digital numbers) of a photo's values on the shared samples,
#: their correlation with the other photos' is not judged (a nearly uniform surface).
CONTRAST_MIN = 4.0
#: The pairwise least-squares start uses at most this many samples.
PAIRWISE_SAMPLES = 20_000
#: The same for the entries of a colour matrix (the pairwise fit): on nearly grey surfaces
#: the samples barely tell one input channel from another, and the matrices stay close to
#: the identity unless the colours say otherwise.
MATRIX_PRIOR_SIGMA = 0.1


@dataclass(frozen=True, eq=False)
class Radiometric:
    """Per-photo colour transforms into the reference photo's radiometry.

    Attributes:
        model: ``gain``, ``gain-offset``, ``matrix`` or ``gamma`` (module docstring).
        gains: (k, 3) float64 per-channel gains ``a`` (the diagonal of ``matrices`` for the
            affine models; the power law's factor for ``gamma``).
        offsets: (k, 3) float64 offsets ``b``, digital numbers (0 for ``gain`` and ``gamma``).
        matrices: (k, 3, 3) float64 colour matrices ``M`` (diagonal unless ``matrix``).
        exponents: (k, 3) float64 power-law exponents ``g`` (1 unless ``gamma``).
        reference: index of the photo whose radiometry the others are brought into (identity).
        rms_before: RMS disagreement between photos on shared samples before, digital numbers.
        rms_after: the same after the correction, digital numbers.
        n_shared: number of samples seen by at least two photos (with positive weight).
        n_used: how many of them entered the fit (at most ``max_samples``).
        connected: (k,) bool: the photo shares samples with the reference (directly or through
            other photos); photos that do not keep the identity.
        contrast: (k, 3) float64 standard deviation of each photo's corrected values over its
            samples in the fit divided by that of its raw values (1 = the correction keeps
            the contrast; near 0 = it flattens the photo to a constant); (0, 3) = unknown.
        agreement: (k, 3) float64 correlation of each photo's corrected values with the
            weighted mean of the other photos' on the samples they share (near 1 for photos
            of the same surface, near 0 for unrelated ones; NaN where the photo's values
            barely vary: under ``CONTRAST_MIN`` DN); (0, 3) = unknown.
    """

    model: str
    gains: np.ndarray
    offsets: np.ndarray
    matrices: np.ndarray
    exponents: np.ndarray
    reference: int
    rms_before: float
    rms_after: float
    n_shared: int
    n_used: int
    connected: np.ndarray
    contrast: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    agreement: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self) -> None:
        names = ("gains", "offsets", "matrices", "exponents", "connected", "contrast", "agreement")
        for name in names:
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name))))

    @property
    def n_photos(self) -> int:
        return int(self.gains.shape[0])

    @property
    def problems(self) -> tuple[str, ...]:
        """Reasons not to trust the correction (empty when it looks sound): photos that share
        no samples with the reference; implausible gains (outside 0.2 to 5) or exponents
        (outside 0.3 to 3); a photo whose correction flattens or stretches its contrast by
        more than a factor 5, or all photos but the reference by more than a factor 2 on
        average (a collapse of the fit towards "every photo is one constant colour", or a
        reference photo unlike all others); a photo whose colours do not follow those of the
        others (correlation under 0.3); a correction that does not reduce the disagreement."""
        out = []
        for i in np.flatnonzero(~self.connected):
            out.append(f"photo {i} shares no surface with the reference photo: not corrected")
        for i in np.flatnonzero(np.any((self.gains < 0.2) | (self.gains > 5.0), axis=1)):
            out.append(
                f"photo {i}: implausible gains {np.round(self.gains[i], 3).tolist()} "
                "(do the photos show the same surface?)"
            )
        for i in np.flatnonzero(np.any((self.exponents < 0.3) | (self.exponents > 3.0), axis=1)):
            out.append(
                f"photo {i}: implausible exponents {np.round(self.exponents[i], 3).tolist()}"
            )
        if len(self.contrast) == self.n_photos:
            with np.errstate(divide="ignore", invalid="ignore"):
                # NaN (a photo without usable samples) compares False: not flagged.
                bad = np.any((self.contrast < 0.2) | (self.contrast > 5.0), axis=1)
                others = self.connected.copy()
                others[self.reference] = False
                log_c = np.log(np.maximum(self.contrast[others], 1e-12))
                common = np.exp(np.nanmean(log_c, axis=0)) if others.any() else np.ones(3)
            for i in np.flatnonzero(bad):
                out.append(
                    f"photo {i}: the correction changes its contrast by "
                    f"{np.round(self.contrast[i], 3).tolist()} (a collapse towards one "
                    "constant colour?)"
                )
            if np.any((common < 0.5) | (common > 2.0)):
                out.append(
                    "the correction changes the contrast of the photos other than the "
                    f"reference by {np.round(common, 3).tolist()} on average: a degenerate "
                    "fit, or a reference photo unlike the others (choose another one)"
                )
        if len(self.agreement) == self.n_photos:
            with np.errstate(invalid="ignore"):
                low = np.nanmin(np.where(np.isnan(self.agreement), np.inf, self.agreement), axis=1)
            for i in np.flatnonzero(low < 0.3):
                out.append(
                    f"photo {i}: its colours do not follow those of the other photos "
                    f"(correlation {low[i]:.2f} on the shared samples; does it show the same "
                    "surface?)"
                )
        if self.n_shared and self.rms_after > self.rms_before:
            out.append(
                f"the correction raises the disagreement between photos "
                f"({self.rms_before:.2f} -> {self.rms_after:.2f} DN)"
            )
        return tuple(out)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (lists of floats) for metrics files."""
        out: dict[str, object] = {
            "model": self.model,
            "reference": self.reference,
            "gains": self.gains.round(6).tolist(),
            "offsets": self.offsets.round(4).tolist(),
            "rms_before": round(self.rms_before, 4),
            "rms_after": round(self.rms_after, 4),
            "n_shared": self.n_shared,
            "n_used": self.n_used,
            "connected": self.connected.tolist(),
            "contrast": _finite_rows(self.contrast),
            "agreement": _finite_rows(self.agreement),
            "problems": list(self.problems),
        }
        if self.model == "matrix":
            out["matrices"] = self.matrices.round(6).tolist()
        if self.model == "gamma":
            out["exponents"] = self.exponents.round(6).tolist()
        return out


def _finite_rows(a: np.ndarray) -> list[list[float | None]]:
    """(k, 3) array -> nested lists rounded to 4 decimals, None where not finite (JSON)."""
    return [[round(float(v), 4) if np.isfinite(v) else None for v in row] for row in a]


def _check_inputs(colours: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = np.asarray(colours, dtype=np.float64)
    if c.ndim != 3 or c.shape[2] != 3:
        raise ValidationError(f"`colours` must have shape (n, k, 3), got {tuple(c.shape)}")
    w = check_array(weights, "weights", shape=c.shape[:2], dtype=np.float64)
    if w.size and w.min() < 0:
        raise ValidationError(f"`weights` must be >= 0, got a minimum of {w.min()}")
    bad = (w > 0) & ~np.isfinite(c).all(axis=2)
    if bad.any():
        raise ValidationError(
            f"`colours` are NaN at {int(bad.sum())} (sample, photo) pairs with a positive weight"
        )
    return c, w


def _identity(model: str) -> np.ndarray:
    """(3, q) identity parameters of a photo."""
    if model == "gain":
        return np.ones((3, 1))
    if model in ("gain-offset", "gamma"):
        return np.column_stack([np.ones(3), np.zeros(3)])
    return np.hstack([np.eye(3), np.zeros((3, 1))])


def _features(model: str, x: np.ndarray, channel: int) -> np.ndarray:
    """(m, q) regressors of values ``x`` (m, 3) for output ``channel``."""
    if model == "gain":
        return x[:, channel : channel + 1]
    if model == "gain-offset":
        return np.column_stack([x[:, channel], np.ones(len(x))])
    if model == "matrix":
        return np.column_stack([x, np.ones(len(x))])
    return np.column_stack([np.log(np.maximum(x[:, channel], 1e-6) / 255.0), np.ones(len(x))])


def _pairs(valid: np.ndarray, norm_w: np.ndarray) -> tuple[np.ndarray, ...]:
    """All (sample, i, j) with i < j both valid, and their weights sqrt(w_i w_j)."""
    k = valid.shape[1]
    s_list, i_list, j_list, w_list = [], [], [], []
    for i in range(k):
        for j in range(i + 1, k):
            both = np.flatnonzero(valid[:, i] & valid[:, j])
            if len(both):
                s_list.append(both)
                i_list.append(np.full(len(both), i))
                j_list.append(np.full(len(both), j))
                w_list.append(np.sqrt(norm_w[both, i] * norm_w[both, j]))
    if not s_list:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty, np.zeros(0)
    return (
        np.concatenate(s_list),
        np.concatenate(i_list),
        np.concatenate(j_list),
        np.concatenate(w_list),
    )


def _subset(n: int, size: int) -> np.ndarray:
    """Sorted indices of at most ``size`` of ``0..n-1``: all, or a fixed pseudo-random subset
    (a stride could alias with a periodic order of the samples and drop whole photo pairs)."""
    if n <= size:
        return np.arange(n)
    return np.sort(np.random.default_rng(0).choice(n, size, replace=False))


def _connected(k: int, reference: int, pi: np.ndarray, pj: np.ndarray) -> np.ndarray:
    graph = sp.coo_matrix((np.ones(len(pi)), (pi, pj)), shape=(k, k))
    from scipy.sparse.csgraph import connected_components

    _, label = connected_components(graph, directed=False)
    return np.asarray(label == label[reference])


def _disagreement(c: np.ndarray, w: np.ndarray, use: np.ndarray) -> float:
    """RMS deviation from the weighted per-sample mean over (sample, photo, channel) ``use``."""
    ww = np.where(use, w[:, :, None], 0.0)
    total = ww.sum(axis=1)
    cc = np.where(use, c, 0.0)
    mean = np.divide((ww * cc).sum(axis=1), total, out=np.zeros_like(total), where=total > 0)
    dev = np.where(use & (total[:, None, :] > 0), c - mean[:, None, :], 0.0)
    count = int(np.count_nonzero(use & (total[:, None, :] > 0)))
    return float(np.sqrt(np.sum(dev**2) / count)) if count else 0.0


def radiometric_gains(
    colours: np.ndarray,
    weights: np.ndarray,
    *,
    model: RadiometricModel = "gain-offset",
    reference: int = 0,
    robust: bool = True,
    max_samples: int = 50_000,
) -> Radiometric:
    """Per-photo colour transforms that make all photos agree with photo ``reference``.

    Args:
        colours: (n, k, 3) float64 colour of each sample in each photo (NaN where unseen),
            digital numbers (:func:`~meshwright.texture.colours.sample_colours`).
        weights: (n, k) float64 weights >= 0 (:func:`~meshwright.texture.blend.blend_weights`,
            not ``best``, whose one-hot weights share no sample); a sample enters the fit
            where at least two photos have a positive weight.
        model: ``gain-offset`` (default), ``gain``, ``matrix`` or ``gamma`` (module docstring).
        reference: the photo whose radiometry the others are brought into (its transform
            is the identity; the fit itself treats all photos alike).
        robust: reweight the residuals (Huber, then Tukey's biweight) against outliers;
            False = plain least squares.
        max_samples: at most this many shared samples enter the fit (a fixed pseudo-random
            subset; the pairwise start uses at most ``PAIRWISE_SAMPLES`` of them).

    Returns:
        Radiometric with the transforms, RMS disagreement before and after over the samples
        of the fit (digital numbers), the number of shared samples, and per photo the
        contrast kept by its correction and the agreement of its corrected colours with the
        other photos' (:attr:`Radiometric.problems` judges them).

    Raises:
        ValidationError: bad shapes, a reference outside ``0..k-1`` or an unknown model.
    """
    c, w = _check_inputs(colours, weights)
    k = w.shape[1]
    if model not in RADIOMETRIC_MODELS:
        raise ValidationError(
            f"`model` must be one of {', '.join(RADIOMETRIC_MODELS)}, got {model!r}"
        )
    if isinstance(reference, bool) or not isinstance(reference, int | np.integer):
        raise ValidationError(f"`reference` must be an integer, got {reference!r}")
    if not 0 <= reference < k:
        raise ValidationError(f"`reference` must be in 0..{k - 1}, got {reference}")
    if isinstance(max_samples, bool) or not isinstance(max_samples, int) or max_samples < 1:
        raise ValidationError(f"`max_samples` must be an integer >= 1, got {max_samples!r}")
    reference = int(reference)
    valid = w > 0
    shared = np.flatnonzero(valid.sum(axis=1) >= 2)
    n_shared = len(shared)
    params = np.stack([_identity(model)] * k)  # (k, 3, q)
    fit = shared[_subset(n_shared, max_samples)]
    cf, wf = c[fit], w[fit]
    vf = valid[fit]
    norm_w = wf / np.maximum(wf.max(axis=1, keepdims=True), 1e-300)
    low = GAMMA_LOW if model == "gamma" else CLIP_LOW
    unclipped = np.where(vf[:, :, None], (cf > low) & (cf < CLIP_HIGH), False)
    start = _subset(len(fit), PAIRWISE_SAMPLES)
    ps, pi, pj, pw = _pairs(vf[start], norm_w[start])
    ps = start[ps]
    connected = np.zeros(k, dtype=bool)
    connected[reference] = True
    if len(ps):
        overlap = sp.coo_matrix(vf.T.astype(np.float64) @ vf.astype(np.float64))
        connected = _connected(k, reference, overlap.row, overlap.col)
        members = [i for i in range(k) if connected[i]]
        free = [i for i in members if i != reference]
        column = np.full(k, -1, dtype=np.int64)
        column[members] = np.arange(len(members))
        for ch in range(3):
            if model == "matrix":
                ok = unclipped[ps, pi].all(axis=1) & unclipped[ps, pj].all(axis=1)
            else:
                ok = unclipped[ps, pi, ch] & unclipped[ps, pj, ch]
            if not ok.any() or not free:
                continue
            s, a, b, pwc = ps[ok], pi[ok], pj[ok], pw[ok]
            sol = _solve_channel(
                model,
                ch,
                cf[s, a],
                cf[s, b],
                a,
                b,
                pwc,
                column,
                len(members),
                2 if robust else 0,
            )
            for i in members:
                params[i, ch] = sol[column[i]]
        if free:
            params = _relative(model, params, members, reference)
            params = _refine(model, cf, norm_w, unclipped, params, free, reference, robust)
    gains = np.zeros((k, 3))
    offsets = np.zeros((k, 3))
    matrices = np.zeros((k, 3, 3))
    exponents = np.zeros((k, 3))
    for i in range(k):
        gains[i], offsets[i], matrices[i], exponents[i] = _transform(model, params[i])
    radio = Radiometric(
        model,
        gains,
        offsets,
        matrices,
        exponents,
        reference,
        0.0,
        0.0,
        n_shared,
        len(fit),
        connected,
    )
    use = np.where(vf[:, :, None], (cf > CLIP_LOW) & (cf < CLIP_HIGH), False)
    before = _disagreement(cf, wf, use)
    corrected = apply_radiometric(cf, radio, clip=False)
    after = _disagreement(corrected, wf, use)
    contrast, agreement = _contrast_agreement(cf, corrected, wf, use)
    return dataclasses.replace(
        radio,
        rms_before=before,
        rms_after=after,
        contrast=contrast,
        agreement=agreement,
    )


def _contrast_agreement(
    raw: np.ndarray, corrected: np.ndarray, w: np.ndarray, use: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per photo and channel over the observations ``use`` (m, k, 3): the ratio of the
    standard deviations of corrected and raw values, and the correlation of the corrected
    values with the weighted mean of the other photos' (NaN where fewer than 3 samples, or
    the raw values vary by less than ``CONTRAST_MIN``)."""
    k = w.shape[1]
    contrast = np.full((k, 3), np.nan)
    agreement = np.full((k, 3), np.nan)
    ww = np.where(use, w[:, :, None], 0.0)
    cc = np.where(use, corrected, 0.0)
    total = ww.sum(axis=1)
    weighted = (ww * cc).sum(axis=1)
    for i in range(k):
        rest = total - ww[:, i]
        mean = np.divide(
            weighted - ww[:, i] * cc[:, i], rest, out=np.zeros_like(rest), where=rest > 0
        )
        for ch in range(3):
            own = use[:, i, ch]
            if np.count_nonzero(own) >= 3:
                sd_raw = float(np.std(raw[own, i, ch]))
                sd_cor = float(np.std(corrected[own, i, ch]))
                contrast[i, ch] = sd_cor / sd_raw if sd_raw > 0 else 1.0
            both = own & (rest[:, ch] > 0)
            if np.count_nonzero(both) >= 3 and np.std(raw[both, i, ch]) >= CONTRAST_MIN:
                a, b = corrected[both, i, ch], mean[both, ch]
                sa, sb = float(np.std(a)), float(np.std(b))
                if sa > 0 and sb > 0:
                    agreement[i, ch] = float(np.mean((a - a.mean()) * (b - b.mean())) / (sa * sb))
    return contrast, agreement


def _solve_channel(
    model: str,
    channel: int,
    xa: np.ndarray,
    xb: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    pair_w: np.ndarray,
    column: np.ndarray,
    n_members: int,
    iterations: int,
) -> np.ndarray:
    """Weighted (Huber-reweighted) least squares for one output channel, in the gauge of all
    photos.

    Residual of pair ``(a, b)``: ``phi(xa) . theta_a - phi(xb) . theta_b``, homogeneous in the
    parameters of all ``n_members`` photos (``column`` maps a photo to its block). Its
    minimum without a gauge is the degenerate "every photo maps to the same constant"
    (residuals 0); holding one photo fixed does not remove that direction when the photos
    overlap in a chain (the others shrink together). The gauge here is the mean of all
    photos' parameters equal to the identity (mean gain 1, mean offset 0; equality
    constraints by Lagrange multipliers), on which the residuals are positive definite: no
    common collapse is feasible. Returns (n_members, q) parameters in that gauge
    (:func:`_relative` turns them into corrections to the reference).
    """
    fa = _features(model, xa, channel)
    fb = _features(model, xb, channel)
    q = fa.shape[1]
    ident = _identity(model)[channel]
    m = len(xa)
    rows = np.arange(m)
    blocks_r, blocks_c, blocks_v = [], [], []
    for feat, who, sign in ((fa, a, 1.0), (fb, b, -1.0)):
        col = column[who]
        use = col >= 0
        for p in range(q):
            blocks_r.append(rows[use])
            blocks_c.append(col[use] * q + p)
            blocks_v.append(sign * feat[use, p])
    n = n_members * q
    design = sp.csr_matrix(
        (np.concatenate(blocks_v), (np.concatenate(blocks_r), np.concatenate(blocks_c))),
        shape=(m, n),
    )
    # Gauge: sum over photos of parameter p = n_members * identity_p.
    gauge = np.tile(np.eye(q), n_members)  # (q, n)
    target = n_members * ident
    # Residual scale in digital numbers: the gamma model works in log space.
    scale = 0.5 * (xa[:, channel] + xb[:, channel]) if model == "gamma" else np.ones(m)
    base_w = pair_w * scale**2
    robust = np.ones(m)
    theta = np.tile(ident, n_members)
    prior = np.zeros(q)  # none in the first pass: its residuals give the scale
    for it in range(iterations + 2):
        ww = base_w * robust
        normal = (design.T @ design.multiply(ww[:, None])).toarray()
        # The prior towards the identity (the gauge's mean), plus a tiny ridge that keeps
        # photos with few samples well-posed.
        ridge = 1e-9 * max(float(np.trace(normal)) / max(n, 1), 1e-12) + np.tile(prior, n_members)
        kkt = np.zeros((n + q, n + q))
        kkt[:n, :n] = normal + np.diag(ridge)
        kkt[:n, n:] = gauge.T
        kkt[n:, :n] = gauge
        rhs = np.concatenate([ridge * np.tile(ident, n_members), target])
        try:
            theta = np.linalg.solve(kkt, rhs)[:n]
        except np.linalg.LinAlgError:
            theta = np.linalg.lstsq(kkt, rhs, rcond=None)[0][:n]
        absr = np.abs((design @ theta) * scale)
        sigma = max(1.4826 * float(np.median(absr)) if m else 0.0, 0.25)
        prior = sigma**2 / _prior_sigmas(model) ** 2
        if it < iterations:
            delta = 1.345 * sigma
            robust = np.where(absr > delta, delta / np.maximum(absr, 1e-300), 1.0)
    return theta.reshape(n_members, q)


def _prior_sigmas(model: str) -> np.ndarray:
    """(q,) standard deviations of the pairwise fit's prior on a photo's parameters about the
    identity (the gauge's mean), in units of the robust residual scale: ``GAIN_PRIOR_SIGMA``
    on gains (and the power law's exponent and log factor), ``MATRIX_PRIOR_SIGMA`` on the
    entries of a colour matrix, 128 DN on offsets."""
    if model == "gain":
        return np.array([GAIN_PRIOR_SIGMA])
    if model == "gain-offset":
        return np.array([GAIN_PRIOR_SIGMA, 128.0])
    if model == "gamma":
        return np.array([GAIN_PRIOR_SIGMA, GAIN_PRIOR_SIGMA])
    return np.array([MATRIX_PRIOR_SIGMA] * 3 + [128.0])


def _affine(model: str, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3, q) correction parameters -> the affine map ``y = M z + b`` they are in the working
    domain (digital numbers; ``log(x / 255)`` for ``gamma``)."""
    if model == "gain":
        return np.diag(params[:, 0]), np.zeros(3)
    if model in ("gain-offset", "gamma"):
        return np.diag(params[:, 0]), params[:, 1].copy()
    return params[:, :3].copy(), params[:, 3].copy()


def _from_affine(model: str, m: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_affine`."""
    if model == "gain":
        return np.diag(m)[:, None].copy()
    if model in ("gain-offset", "gamma"):
        return np.column_stack([np.diag(m), b])
    return np.hstack([m, b[:, None]])


def _relative(model: str, params: np.ndarray, members: list[int], reference: int) -> np.ndarray:
    """Corrections in the gauge of all photos -> corrections into the reference photo's
    radiometry: ``f_i' = f_ref^-1 o f_i`` (the reference becomes the identity). A reference
    whose own correction is singular (it alone flattened to a constant) gives the identity
    start instead."""
    m_ref, b_ref = _affine(model, params[reference])
    out = params.copy()
    try:
        inv = np.linalg.inv(m_ref)
    except np.linalg.LinAlgError:
        inv = None
    if inv is None or not np.all(np.isfinite(inv)) or np.linalg.cond(m_ref) > 1e8:
        for i in members:
            out[i] = _identity(model)
        return out
    for i in members:
        m_i, b_i = _affine(model, params[i])
        out[i] = _from_affine(model, inv @ m_i, inv @ (b_i - b_ref))
    out[reference] = _identity(model)
    return out


def apply_radiometric(colours: np.ndarray, radio: Radiometric, *, clip: bool = True) -> np.ndarray:
    """Bring every photo's colours into the reference photo's radiometry.

    Args:
        colours: (n, k, 3) float64 colours of n samples in the k photos of ``radio``, digital
            numbers (NaN stays NaN).
        radio: the transforms (:func:`radiometric_gains`).
        clip: clip the result to [0, 255].

    Returns:
        (n, k, 3) float64 corrected colours, digital numbers.
    """
    c = np.asarray(colours, dtype=np.float64)
    if c.ndim != 3 or c.shape[1:] != (radio.n_photos, 3):
        raise ValidationError(
            f"`colours` must have shape (n, {radio.n_photos}, 3), got {tuple(c.shape)}"
        )
    if radio.model == "gamma":
        out = 255.0 * radio.gains * (np.maximum(c, 0.0) / 255.0) ** radio.exponents
    elif radio.model == "matrix":
        # einsum, not @: OpenBLAS threads make tall (n, 3) products slow (core.linalg)
        out = np.einsum("nkc,kdc->nkd", c, radio.matrices, optimize=False) + radio.offsets
    else:  # diagonal transforms: per-channel gain and offset, broadcast over the samples
        out = c * radio.gains + radio.offsets
    if clip:
        np.clip(out, 0.0, 255.0, out=out)
    return out


def correct_image(image: np.ndarray, radio: Radiometric, photo: int) -> np.ndarray:
    """Photo ``photo``'s pixels brought into the reference photo's radiometry.

    Args:
        image: (h, w, 3) uint8 photo.
        radio: the transforms (:func:`radiometric_gains`).
        photo: index of the photo in ``radio``.

    Returns:
        (h, w, 3) uint8 corrected image (clipped and rounded).
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValidationError(f"`image` must have shape (h, w, 3), got {tuple(img.shape)}")
    if not 0 <= photo < radio.n_photos:
        raise ValidationError(f"`photo` must be in [0, {radio.n_photos}), got {photo}")
    x = img.reshape(-1, 3).astype(np.float64)
    if radio.model == "gamma":
        y = 255.0 * radio.gains[photo] * (x / 255.0) ** radio.exponents[photo]
    else:
        y = x @ radio.matrices[photo].T + radio.offsets[photo]
    return np.clip(np.rint(y), 0, 255).astype(np.uint8).reshape(img.shape)
