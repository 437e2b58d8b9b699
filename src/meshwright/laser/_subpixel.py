"""Subpixel centres of stripe peaks along image profiles (seed 004, stripe extraction).

All estimators work on a stack of candidate peaks at once (no loop over pixels). The profile
axis is axis 0 of ``signal`` (a (h, w) float32 image whose columns are the profiles): a
candidate is ``(row, col)`` with ``row`` the integer peak position in column ``col``.

- ``gaussian``: weighted least-squares parabola through the logarithm of the 5 samples around
  the peak (a Gaussian profile is a parabola in log space); weights ``v**2`` make the fit a
  first-order maximum likelihood fit under additive noise (var(ln v) ~ noise**2 / v**2).
- ``centroid``: centre of mass of the background-free samples within ``half`` pixels.
- ``steger``: Steger (1998): Gaussian derivatives of the image at the candidate pixel, the
  line normal as the Hessian's eigenvector of most negative eigenvalue, and the subpixel
  offset ``t = -(n . g) / (n^T H n)`` along it (a 2D point, not tied to the column).

Each returns offsets, a 1-sigma centre uncertainty from the noise (propagated through the
estimator) and a width estimate (Gaussian 1-sigma of the profile, pixels). Written by hand:
OpenCV has no subpixel line extractor.
"""

from __future__ import annotations

import numpy as np

_TINY = 1e-6


def _window(signal: np.ndarray, row: np.ndarray, col: np.ndarray, half: int) -> np.ndarray:
    """(n, 2 half + 1) samples of column ``col`` around ``row`` (clamped at the borders)."""
    offs = np.arange(-half, half + 1)
    rows = np.clip(row[:, None] + offs[None, :], 0, signal.shape[0] - 1)
    return signal[rows, col[:, None]].astype(np.float64)


def gaussian_fit(
    signal: np.ndarray, row: np.ndarray, col: np.ndarray, noise: float, half: int = 2
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Log-parabola fit over ``2 half + 1`` samples: (offset, sigma, width) per candidate."""
    v = _window(signal, row, col, half)
    floor = max(noise, _TINY)
    v = np.maximum(v, 0.25 * floor)
    x = np.arange(-half, half + 1, dtype=np.float64)
    w = v**2 / floor**2  # inverse variance of ln v
    lv = np.log(v)
    # Normal equations of ln v = a + b x + c x^2, batched: M p = r.
    X = np.stack([np.ones_like(x), x, x**2], axis=1)  # (k, 3)
    M = np.einsum("nk,ki,kj->nij", w, X, X)
    r = np.einsum("nk,ki,nk->ni", w, X, lv)
    M += np.eye(3) * 1e-12
    cov = np.linalg.inv(M)
    p = np.einsum("nij,nj->ni", cov, r)
    b, c = p[:, 1], p[:, 2]
    c_safe = np.where(c < -_TINY, c, -_TINY)
    off = -b / (2.0 * c_safe)
    # Propagation: d off / d b = -1 / (2c), d off / d c = b / (2 c^2).
    jb, jc = -1.0 / (2.0 * c_safe), b / (2.0 * c_safe**2)
    var = jb**2 * cov[:, 1, 1] + jc**2 * cov[:, 2, 2] + 2 * jb * jc * cov[:, 1, 2]
    width = np.sqrt(-1.0 / (2.0 * c_safe))
    bad = (c >= -_TINY) | (np.abs(off) > 1.0)
    off = np.where(bad, np.clip(off, -1.0, 1.0), off)
    sig = np.where(bad, 1.0, np.sqrt(np.maximum(var, 0.0)))
    return off, sig, np.where(c >= -_TINY, np.inf, width)


def centroid(
    signal: np.ndarray, row: np.ndarray, col: np.ndarray, noise: float, half: int = 3
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre of mass over ``2 half + 1`` samples above the linear baseline through the end
    samples: offset, sigma, width (the second moment)."""
    v = _window(signal, row, col, half)
    x = np.arange(-half, half + 1, dtype=np.float64)
    # Linear baseline through the window's end samples (what the top-hat left of the ambient).
    base = v[:, :1] + (v[:, -1:] - v[:, :1]) * (x[None, :] + half) / (2 * half)
    v = np.maximum(v - np.maximum(base, 0.0), 0.0)
    s = np.maximum(v.sum(axis=1), _TINY)
    off = (v @ x) / s
    var = noise**2 * ((x[None, :] - off[:, None]) ** 2).sum(axis=1) / s**2
    m2 = (v * (x[None, :] - off[:, None]) ** 2).sum(axis=1) / s
    return off, np.sqrt(var), np.sqrt(np.maximum(m2, 0.0))


def _derivative_kernels(sigma: float) -> tuple[np.ndarray, int]:
    """(5, k, k) kernels g_r, g_c, g_rr, g_rc, g_cc of a Gaussian of ``sigma`` px (rows, cols)."""
    half = int(np.ceil(3.0 * sigma))
    x = np.arange(-half, half + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    # Derivative-of-Gaussian taps normalised so they return exact derivatives of polynomials.
    g1 = x * g
    g1 /= g1 @ x  # correlation with f(x) = x gives 1
    g2 = (x**2 / sigma**4 - 1.0 / sigma**2) * g
    g2 = g2 - g * g2.sum()  # zero response to a constant
    g2 /= 0.5 * (g2 @ x**2)  # correlation with f(x) = x^2 / 2 gives 1
    k = np.stack(
        [
            np.outer(g1, g),  # d/dr
            np.outer(g, g1),  # d/dc
            np.outer(g2, g),  # d2/dr2
            np.outer(g1, g1),  # d2/drdc
            np.outer(g, g2),  # d2/dc2
        ]
    )
    return k, half


def steger(
    signal: np.ndarray, row: np.ndarray, col: np.ndarray, noise: float, sigma: float = 1.5
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Steger's centre: (offset_row, offset_col, sigma, width) per candidate."""
    kernels, half = _derivative_kernels(sigma)
    h, w = signal.shape
    offs = np.arange(-half, half + 1)
    rr = np.clip(row[:, None] + offs[None, :], 0, h - 1)
    cc = np.clip(col[:, None] + offs[None, :], 0, w - 1)
    patch = signal[rr[:, :, None], cc[:, None, :]].astype(np.float64)  # (n, k, k)
    d = np.einsum("nij,mij->nm", patch, kernels)
    gr, gc, hrr, hrc, hcc = d.T
    # Most negative eigenvalue of [[hrr, hrc], [hrc, hcc]] and its eigenvector (the normal).
    tr, det = hrr + hcc, hrr * hcc - hrc**2
    disc = np.sqrt(np.maximum(0.25 * tr**2 - det, 0.0))
    lam = 0.5 * tr - disc
    # Eigenvector for lam: (hrc, lam - hrr) or (lam - hcc, hrc), the better conditioned one.
    v1 = np.stack([hrc, lam - hrr], axis=1)
    v2 = np.stack([lam - hcc, hrc], axis=1)
    use1 = np.linalg.norm(v1, axis=1) >= np.linalg.norm(v2, axis=1)
    n = np.where(use1[:, None], v1, v2)
    nn = np.linalg.norm(n, axis=1)
    n = np.where(nn[:, None] > _TINY, n / np.maximum(nn, _TINY)[:, None], [[1.0, 0.0]])
    gn = n[:, 0] * gr + n[:, 1] * gc
    lam_safe = np.where(lam < -_TINY, lam, -_TINY)
    t = -gn / lam_safe
    bad = (lam >= -_TINY) | (np.abs(t) > 1.0)
    t = np.clip(t, -1.0, 1.0)
    # Noise of the normal derivative: noise^2 * energy of the directional kernel.
    kn = n[:, 0, None, None] * kernels[0] + n[:, 1, None, None] * kernels[1]
    e = np.sqrt((kn**2).sum(axis=(1, 2)))
    sig = np.where(bad, 1.0, noise * e / np.abs(lam_safe))
    # Width: peak value over curvature of the smoothed profile, minus the smoothing.
    g0 = np.exp(-0.5 * (offs / sigma) ** 2)
    g0 /= g0.sum()
    val = np.einsum("nij,i,j->n", patch, g0, g0)
    w2 = np.maximum(val, _TINY) / np.abs(lam_safe) - sigma**2
    width = np.where(lam < -_TINY, np.sqrt(np.maximum(w2, 0.0)), np.inf)
    return t * n[:, 0], t * n[:, 1], sig, width
