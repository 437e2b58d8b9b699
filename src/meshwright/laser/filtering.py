"""Filtering of laser scan lines: the LMS adaptive filter (seed 004, eq. 1-5) and smoothers.

A scan line is the ordered profile of one laser stripe: an (n,) signal (e.g. the depth per
image row) or (n, 3) points in stripe order; several lines are given as a list and filtered
one by one (filters never mix samples of different lines). Every filter returns arrays of the
same shape(s) and does not touch its input.

Seed 004, section 2 (symbols as in the seed):

- eq. 1  ``d(n) = hᵀ x(n) + s(n)``: the measured line ``d`` is a noise-free part, the output of
  an unknown FIR filter ``h = [h_0 .. h_{N-1}]ᵀ`` of length ``N`` (``order``) applied to the
  input vector ``x(n)``, plus random noise ``s(n)``.
- eq. 2  ``y(n) = wᵀ x(n)``: the adaptive filter ``w = [w_0 .. w_{N-1}]`` estimates the
  noise-free part.
- eq. 3  ``e(n) = d(n) - y(n) = (hᵀ - wᵀ) x(n) + s(n)``: the error, which tends to the noise
  ``s(n)`` when ``w = h``; the filtered line is ``y(n) = d(n) - e(n)``.
- eq. 4  ``w(n+1) = w(n) - μ' ∇_w[e²(n)]``: steepest descent on the instantaneous squared
  error with step ``μ'``.
- eq. 5  the LMS update with ``μ = 2 μ'`` (``mu``). Since ``∇_w[e²(n)] = -2 e(n) x(n)``, eq. 4
  gives ``w(n+1) = w(n) + μ e(n) x(n)``; the seed prints eq. 5 with a minus sign, which with
  its own eq. 3 and 4 would climb the error surface and diverge, so the sign of eq. 4 is used.

The seed does not say what the input vector ``x(n)`` is when only the noisy line is known. The
standard answer, used here, is the adaptive line enhancer (Haykin, "Adaptive filter theory",
the seed's reference): ``x(n)`` holds the line's own samples delayed by ``delay`` (``Δ``)
samples, ``x(n) = [d(n-Δ) .. d(n-Δ-N+1)]`` (``taps="causal"``, the seed's FIR). White noise
is uncorrelated across the delay, so ``w`` learns to predict the correlated (surface) part and
cannot predict the noise. ``taps="symmetric"`` (not in the seed) uses ``N/2`` samples on each
side of ``n`` (``n`` itself excluded), a two-sided interpolator without the causal filter's lag.

Scaling and stability: each coordinate of a line is centred on its mean and divided by its RMS
about the mean before the recursion (and scaled back after it), so ``μ`` is dimensionless and
the input power is ``P_x = 1``. The LMS is mean-square stable for ``0 < μ < 2 / (N P_x)``
(``2 / tr R``, R the input correlation matrix), here ``0 < μ < 2 / N``; ``mu`` outside that
range raises :class:`ValidationError`. ``w(0) = [1/N .. 1/N]`` (a moving average; the seed gives
no start value), and ``passes > 1`` runs the recursion over the line again starting from the
weights the previous pass ended with.

The seed's method is weak where the line is not stationary: at edges (a step) the weights
must re-adapt, and the causal filter lags. Beside it: :func:`savgol_smooth` (Savitzky-Golay,
``scipy.signal.savgol_filter``, local polynomial least squares, keeps slopes and curvature
but smears a step over its window) and :func:`bilateral_smooth` (a bilateral filter along
the line: neighbours weighted by their distance along the line and by their difference across
it, so points across a step do not average and the edge stays sharp). Measured in
``tests/laser/test_filtering.py`` against synthetic truth.

Library use: scipy's ``savgol_filter``; numba for the LMS sample recursion (every weight
update depends on the previous one, so it cannot be vectorised). Hand-written: the LMS and
the bilateral filter along a line (no well-kept library filters ordered 3D profiles).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numba
import numpy as np
from scipy.signal import savgol_filter

from meshwright.core.checks import check_positive, frozen
from meshwright.core.errors import TooFewPointsError, ValidationError

Lines = np.ndarray | Sequence[np.ndarray]


@dataclass(frozen=True, eq=False)
class LMSTrace:
    """One run of the LMS recursion over a 1-D signal (scaled to zero mean and unit power).

    Attributes:
        output: (n,) float64 ``y(n)``, the filtered signal, in the input's unit.
        error: (n,) float64 ``e(n) = d(n) - y(n)`` of the last pass, in the input's unit.
        weights: (N,) float64 the weights ``w`` after the last sample.
        scale: float, the RMS about the mean the signal was divided by (input unit).
    """

    output: np.ndarray
    error: np.ndarray
    weights: np.ndarray
    scale: float


@numba.njit(cache=True, nogil=True)
def _lms_kernel(
    s: np.ndarray, offsets: np.ndarray, mu: float, w: np.ndarray, passes: int
) -> tuple[np.ndarray, np.ndarray]:
    n = s.shape[0]
    m = offsets.shape[0]
    y = np.empty(n)
    e = np.empty(n)
    x = np.empty(m)
    for _ in range(passes):
        for i in range(n):
            acc = 0.0
            for k in range(m):
                j = i + offsets[k]
                if j < 0:
                    j = 0
                elif j >= n:
                    j = n - 1
                x[k] = s[j]
                acc += w[k] * x[k]
            y[i] = acc  # eq. 2
            e[i] = s[i] - acc  # eq. 3
            for k in range(m):
                w[k] += mu * e[i] * x[k]  # eq. 4-5
    return y, e


def _offsets(order: int, delay: int, taps: str) -> np.ndarray:
    if taps == "causal":
        return -(delay + np.arange(order, dtype=np.int64))
    half = order // 2
    k = np.arange(1, half + 1, dtype=np.int64)
    return np.concatenate([-k[::-1], k])


def check_lms_options(mu: float, order: int, delay: int, taps: str, passes: int) -> None:
    """Validate the LMS options (see :func:`lms_filter`); raise :class:`ValidationError`."""
    if taps not in ("causal", "symmetric"):
        raise ValidationError(f"`taps` must be 'causal' or 'symmetric', got {taps!r}")
    for name, value, low in (("order", order, 1), ("delay", delay, 1), ("passes", passes, 1)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise ValidationError(f"`{name}` must be an integer >= {low}, got {value!r}")
    if taps == "symmetric" and (order < 2 or order % 2):
        raise ValidationError(f"`order` must be even and >= 2 with taps='symmetric', got {order}")
    mu = check_positive(mu, "mu")
    bound = 2.0 / order
    if mu >= bound:
        raise ValidationError(
            f"LMS step size mu = {mu:g} is outside the stable range 0 < mu < 2 / order = "
            f"{bound:g} for filter order {order} (the line is scaled to unit power): "
            f"choose a smaller mu, e.g. {0.1 * bound:g}"
        )


def lms_recursion(
    signal: np.ndarray,
    *,
    mu: float = 0.01,
    order: int = 8,
    delay: int = 1,
    taps: Literal["causal", "symmetric"] = "causal",
    passes: int = 1,
) -> LMSTrace:
    """The LMS adaptive line enhancer over one (n,) signal, with its error and weights.

    Args and Raises: as :func:`lms_filter`, for an (n,) float signal.
    """
    check_lms_options(mu, order, delay, taps, passes)
    d = np.asarray(signal, dtype=np.float64)
    if d.ndim != 1:
        raise ValidationError(f"the signal must be (n,), got shape {d.shape}")
    _check_finite(d)
    mean = float(d.mean()) if len(d) else 0.0
    scale = float(np.sqrt(np.mean((d - mean) ** 2))) if len(d) else 0.0
    if len(d) == 0 or scale == 0.0 or not np.isfinite(scale):
        return LMSTrace(frozen(d.copy()), frozen(np.zeros_like(d)), frozen(np.zeros(order)), 0.0)
    s = np.ascontiguousarray((d - mean) / scale)
    offsets = _offsets(order, delay, taps)
    w = np.full(len(offsets), 1.0 / len(offsets))
    y, e = _lms_kernel(s, offsets, float(mu), w, int(passes))
    return LMSTrace(frozen(y * scale + mean), frozen(e * scale), frozen(w), scale)


def _check_finite(a: np.ndarray) -> None:
    bad = int((~np.isfinite(a)).sum())
    if bad:
        raise ValidationError(
            f"the scan line holds {bad} non-finite value(s) (NaN or inf): drop them first"
        )


def _as_line(line: Any, min_len: int) -> np.ndarray:
    try:
        a = np.asarray(line, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(
            f"a scan line must be a numeric (n,) or (n, 3) array: {exc}"
        ) from None
    if a.ndim not in (1, 2) or (a.ndim == 2 and a.shape[1] < 1):
        raise ValidationError(f"a scan line must be (n,) or (n, k) ordered samples, got {a.shape}")
    if len(a) < min_len:
        raise TooFewPointsError(f"a scan line needs at least {min_len} samples, got {len(a)}")
    _check_finite(a)
    return a


def _apply(lines: Any, fn: Callable[[np.ndarray], np.ndarray], min_len: int) -> Any:
    if isinstance(lines, list | tuple):
        return [fn(_as_line(line, min_len)) for line in lines]
    return fn(_as_line(lines, min_len))


def lms_filter(
    lines: Lines,
    *,
    mu: float = 0.01,
    order: int = 8,
    delay: int = 1,
    taps: Literal["causal", "symmetric"] = "causal",
    passes: int = 1,
) -> Any:
    """Seed 004's LMS adaptive filter (eq. 1-5) along each scan line, each coordinate alone.

    Args:
        lines: one scan line, (n,) or (n, k) float64 ordered samples (any length unit), or a
            list of them.
        mu: step size ``μ = 2 μ'`` of eq. 5, dimensionless (the line is scaled to unit
            power), ``0 < mu < 2 / order``.
        order: filter length ``N`` (taps of ``w``), >= 1 (even for ``taps="symmetric"``).
        delay: decorrelation delay ``Δ`` of the causal input vector, samples, >= 1.
        taps: ``"causal"`` (the seed's FIR, ``x(n) = [d(n-Δ) .. d(n-Δ-N+1)]``) or
            ``"symmetric"`` (``N/2`` samples each side of ``n``).
        passes: runs of the recursion over the line, >= 1 (later runs start from the
            weights the previous one ended with; the output is the last run's).

    Returns:
        ``y(n)`` with the input's shape (a list for a list), same unit.

    Raises:
        ValidationError: ``mu`` outside its stable range, bad options, non-finite samples.
        TooFewPointsError: a line with fewer than 2 samples.
    """
    check_lms_options(mu, order, delay, taps, passes)

    def one(a: np.ndarray) -> np.ndarray:
        cols = a.reshape(len(a), -1)
        out = np.column_stack(
            [
                lms_recursion(
                    cols[:, j], mu=mu, order=order, delay=delay, taps=taps, passes=passes
                ).output
                for j in range(cols.shape[1])
            ]
        )
        return out.reshape(a.shape)

    return _apply(lines, one, 2)


def savgol_smooth(lines: Lines, *, window: int = 11, polyorder: int = 2) -> Any:
    """Savitzky-Golay smoothing along each scan line (``scipy.signal.savgol_filter``).

    Args:
        lines: (n,) or (n, k) float64 ordered samples, or a list of them.
        window: odd window length, samples, > ``polyorder``; lines shorter than ``window``
            raise :class:`TooFewPointsError`.
        polyorder: degree of the local polynomial, >= 0.

    Returns:
        the smoothed line(s), same shape(s) and unit (ends fitted by ``mode="interp"``).
    """
    if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 3:
        raise ValidationError(f"`window` must be an odd integer >= 3, got {window!r}")
    if window % 2 == 0:
        raise ValidationError(f"`window` must be odd, got {window}")
    if isinstance(polyorder, bool) or not isinstance(polyorder, int | np.integer):
        raise ValidationError(f"`polyorder` must be an integer, got {polyorder!r}")
    if not 0 <= polyorder < window:
        raise ValidationError(f"`polyorder` must be >= 0 and < window ({window}), got {polyorder}")

    def one(a: np.ndarray) -> np.ndarray:
        return np.asarray(savgol_filter(a, window, polyorder, axis=0, mode="interp"))

    return _apply(lines, one, int(window))


def noise_level(line: np.ndarray) -> float:
    """Robust noise estimate of an (n,) or (n, k) line: MAD of second differences / √6.

    For (n, k) lines the largest per-coordinate estimate. Same unit as the line.
    """
    a = np.asarray(line, dtype=np.float64).reshape(len(line), -1)
    if len(a) < 3:
        return 0.0
    d2 = a[2:] - 2 * a[1:-1] + a[:-2]
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0) / 0.6745
    return float(np.max(mad) / np.sqrt(6.0))


def bilateral_smooth(
    lines: Lines,
    *,
    half_width: int = 6,
    sigma_spatial: float | None = None,
    sigma_range: float | None = None,
) -> Any:
    """Edge-preserving bilateral filter along each scan line.

    Sample ``j`` within ``half_width`` of ``i`` gets the weight
    ``exp(-(i-j)² / 2 σ_s²) · exp(-r_ij² / 2 σ_r²)``; ``r_ij`` is ``|d_j - d_i|`` for an (n,)
    line and, for (n, k) points, the distance of ``p_j - p_i`` across the line (its part
    normal to the local direction ``p_{i+h} - p_{i-h}``), so the spacing along the line does
    not count as a difference. Neighbours across a step differ by much more than ``σ_r`` and
    get no weight: the edge stays sharp.

    Args:
        lines: (n,) or (n, k) float64 ordered samples, or a list of them.
        half_width: window half width ``h``, samples, >= 1.
        sigma_spatial: ``σ_s``, samples, > 0 (default ``h / 2``).
        sigma_range: ``σ_r``, the line's unit, > 0 (default 3 × the line's robust noise
            level :func:`noise_level`; a noiseless line is returned unchanged).

    Returns:
        the smoothed line(s), same shape(s) and unit.
    """
    if isinstance(half_width, bool) or not isinstance(half_width, int | np.integer):
        raise ValidationError(f"`half_width` must be an integer >= 1, got {half_width!r}")
    if half_width < 1:
        raise ValidationError(f"`half_width` must be an integer >= 1, got {half_width!r}")
    hw = int(half_width)
    ss = (
        half_width / 2.0
        if sigma_spatial is None
        else check_positive(sigma_spatial, "sigma_spatial")
    )
    sr_given = None if sigma_range is None else check_positive(sigma_range, "sigma_range")

    def one(a: np.ndarray) -> np.ndarray:
        sr = 3.0 * noise_level(a) if sr_given is None else sr_given
        if sr <= 0:
            return a.copy()
        n = len(a)
        p = a.reshape(n, -1)
        idx = np.arange(n)
        tangent = None
        if p.shape[1] > 1:
            t = p[np.minimum(idx + hw, n - 1)] - p[np.maximum(idx - hw, 0)]
            norm = np.linalg.norm(t, axis=1, keepdims=True)
            tangent = np.divide(t, norm, out=np.zeros_like(t), where=norm > 0)
        num = p.copy()
        den = np.ones(n)
        for k in range(-hw, hw + 1):
            if k == 0:
                continue
            j = idx + k
            ok = (j >= 0) & (j < n)
            jj = j[ok]
            diff = p[jj] - p[ok]
            if tangent is not None:
                diff = diff - np.sum(diff * tangent[ok], axis=1, keepdims=True) * tangent[ok]
            r2 = np.sum(diff * diff, axis=1)
            wgt = np.exp(-0.5 * k * k / (ss * ss) - 0.5 * r2 / (sr * sr))
            num[ok] += wgt[:, None] * p[jj]
            den[ok] += wgt
        return (num / den[:, None]).reshape(a.shape)

    return _apply(lines, one, 1)


def filter_rms(filtered: Lines, truth: Lines) -> float:
    """RMS of ``filtered - truth`` over all samples (and coordinates) of all lines."""
    f = [np.asarray(filtered)] if not isinstance(filtered, list | tuple) else list(filtered)
    t = [np.asarray(truth)] if not isinstance(truth, list | tuple) else list(truth)
    if len(f) != len(t):
        raise ValidationError(f"{len(f)} filtered lines against {len(t)} true lines")
    diff = np.concatenate(
        [
            np.ravel(np.asarray(a, np.float64) - np.asarray(b, np.float64))
            for a, b in zip(f, t, strict=True)
        ]
    )
    return float(np.sqrt(np.mean(diff * diff))) if diff.size else 0.0
