"""The maximum-likelihood refinement of :mod:`meshwright.texture.radiometric` (stage 2 of its
estimator: the transforms and the true colour of every sample, the sample colours eliminated
by a Schur complement, Tukey weights, a weak prior on the spread of the log gains), and the
parameter layout of the four models (``_transform``). Internal: use
:func:`meshwright.texture.radiometric.radiometric_gains`.
"""

from __future__ import annotations

import numpy as np

#: Standard deviation of the weak prior on the spread of the photos' log gains (about their
#: mean, so it does not depend on which photo is the reference), in units of the robust
#: residual scale: it weighs as much as one observation per 0.5 in log gain.
GAIN_PRIOR_SIGMA = 0.5


def _transform(
    model: str, params: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(3, q) parameters of one photo (one row per output channel) -> gains, offsets,
    matrix, exponents."""
    m = np.eye(3)
    off = np.zeros(3)
    exp = np.ones(3)
    gains = np.ones(3)
    if model == "gain":
        gains = params[:, 0]
        m = np.diag(gains)
    elif model == "gain-offset":
        gains, off = params[:, 0], params[:, 1]
        m = np.diag(gains)
    elif model == "matrix":
        m, off = params[:, :3], params[:, 3]
        gains = np.diag(m).copy()
    else:  # gamma: log x' = g log x + log a (x in [0, 1])
        exp, gains = params[:, 0], np.exp(params[:, 1])
    return gains, off, m, exp


def _forward(model: str, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Correction parameters (k, 3, q) -> forward model ``z_i = A_i t + c_i`` in the working
    domain (digital numbers; ``log(x / 255)`` for ``gamma``): (k, 3, 3) A and (k, 3) c."""
    k = len(params)
    a = np.zeros((k, 3, 3))
    c = np.zeros((k, 3))
    for i in range(k):
        gains, off, m, exp = _transform(model, params[i])
        if model == "gamma":
            a[i] = np.diag(1.0 / exp)
            c[i] = -np.log(gains) / exp
        else:
            a[i] = np.linalg.inv(m)
            c[i] = -a[i] @ off
    return a, c


def _correction(model: str, a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_forward` for one photo: (3, 3) A and (3,) c -> (3, q) parameters."""
    if model == "gamma":
        d = np.diag(a)
        return np.column_stack([1.0 / d, -c / d])
    m = np.linalg.inv(a)
    b = -m @ c
    if model == "gain":
        return np.diag(m)[:, None].copy()
    if model == "gain-offset":
        return np.column_stack([np.diag(m), b])
    return np.hstack([m, b[:, None]])


def _working(
    model: str, x: np.ndarray, norm_w: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray | float]:
    """Working-domain values z (m, k, 3) (digital numbers; ``log(x / 255)`` for ``gamma``),
    base observation weights (m, k, 3) and the factor that turns a working-domain residual
    into digital numbers."""
    if model == "gamma":
        z = np.log(np.maximum(np.nan_to_num(x, nan=255.0), 1e-6) / 255.0)
        xv = np.where(valid, x, 0.0)
        base = np.where(valid, norm_w[:, :, None], 0.0) * xv**2
        return np.where(valid, z, 0.0), base, np.where(valid, x, 1.0)
    return np.where(valid, x, 0.0), np.where(valid, norm_w[:, :, None], 0.0), 1.0


def _sigma(resid: np.ndarray, base: np.ndarray) -> float:
    """Robust scale of absolute residuals (1.4826 x median over used observations), at least
    0.25 digital numbers."""
    used = resid[base > 0]
    return max(1.4826 * float(np.median(used)) if len(used) else 0.0, 0.25)


def _tukey(resid: np.ndarray, sigma: float) -> np.ndarray:
    """Tukey biweight factors of absolute residuals (same shape), ``c = 4.685 sigma``."""
    u = resid / (4.685 * sigma)
    return np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)


def _refine(
    model: str,
    x: np.ndarray,
    norm_w: np.ndarray,
    valid: np.ndarray,
    params: np.ndarray,
    free: list[int],
    reference: int,
    robust: bool,
) -> np.ndarray:
    """Maximum-likelihood refinement of the pairwise solution.

    The pairwise residuals put the noise of both photos into the regressors, which biases
    the transforms (by ~1 % in gain on narrow colour ranges, towards "all photos equally
    flat"). Here the unknowns are the transforms *and* the true colour ``t_p`` of every
    sample: ``z_pi = A_i t_p + c_i + e_pi`` with the noise ``e`` on the observations only
    (``A``, ``c`` the inverse of the correction; the reference's is the identity), with
    Tukey's biweight on the observation residuals (if ``robust``). Per-channel models are
    solved per channel by Gauss-Newton with the sample colours eliminated (Schur
    complement, as in bundle adjustment: a dense system of two unknowns per photo); the
    colour matrix model by alternating the two linear sub-problems.

    A weak prior on the spread of the log gains about their mean over all photos
    (``GAIN_PRIOR_SIGMA``; invariant to the choice of the reference) keeps a photo whose
    samples barely constrain its gain near the others and makes a gain of 0 (a photo, or
    all but the reference, flattened to a constant) infinitely expensive.

    Args:
        x: (m, k, 3) values, digital numbers. norm_w: (m, k) sample weights in [0, 1].
        valid: (m, k, 3) bool usable (seen, unclipped) observations.
        params: (k, 3, q) correction parameters (those of the photos in ``free`` are refined).
        free: the photos connected to ``reference`` (which stays the identity).
    """
    members = sorted([*free, reference])
    if model == "matrix":
        # Per-channel refinement after the pairwise colour matrices: y_i = M_i x + b_i.
        mats = params[:, :, :3]
        offs = params[:, :, 3]
        y = np.einsum("kij,nkj->nki", mats, np.nan_to_num(x)) + offs[None]
        ok = valid.all(axis=2, keepdims=True) & np.ones((1, 1, 3), dtype=bool)
        z, base, _ = _working("gain-offset", y, norm_w, ok)
        g, o = np.ones((len(params), 3)), np.zeros((len(params), 3))
        for ch in range(3):
            g[:, ch], o[:, ch] = _gauss_newton(
                z[:, :, ch],
                base[:, :, ch],
                1.0,
                g[:, ch],
                o[:, ch],
                free,
                members,
                True,
                robust,
                255.0,
            )
        out = params.copy()
        for i in free:
            out[i, :, :3] = mats[i] / g[i][:, None]
            out[i, :, 3] = (offs[i] - o[i]) / g[i]
        return out
    z, base, scale = _working(model, x, norm_w, valid)
    a, c = _forward(model, params)
    g = np.einsum("kii->ki", a).copy()
    for ch in range(3):
        sc = scale if np.ndim(scale) == 0 else scale[:, :, ch]  # type: ignore[index]
        g[:, ch], c[:, ch] = _gauss_newton(
            z[:, :, ch],
            base[:, :, ch],
            sc,
            g[:, ch],
            c[:, ch],
            free,
            members,
            model != "gain",
            robust,
            1.0 if model == "gamma" else 255.0,
        )
    a = np.stack([np.diag(row) for row in g])
    out = params.copy()
    for i in free:
        out[i] = _correction(model, a[i], c[i])
    return out


def _log_prior(g: np.ndarray, members: list[int], lam: float) -> float:
    """``lam * sum_i (log g_i - mean log g)^2`` over ``members`` (inf if a gain is <= 0;
    0 when ``lam`` is 0)."""
    if lam == 0:
        return 0.0
    gm = g[members]
    if np.any(gm <= 0):
        return np.inf
    ell = np.log(gm)
    return float(lam * np.sum((ell - ell.mean()) ** 2))


def _gauss_newton(
    z: np.ndarray,
    base: np.ndarray,
    scale: np.ndarray | float,
    g: np.ndarray,
    o: np.ndarray,
    free: list[int],
    members: list[int],
    offset: bool,
    robust: bool,
    o_unit: float,
    steps: int = 10,
) -> tuple[np.ndarray, np.ndarray]:
    """One channel: ``z_pi = g_i t_p + o_i``; (m, k) values and weights; (k,) g and o;
    ``o_unit`` the scale of the offsets (255 for digital numbers, 1 in log space).

    Gauss-Newton on (t, g, o) with the t eliminated per sample (variable projection: the
    t are the exact optimum for the current transforms), step halving when a step does not
    lower the cost, Tukey weights from the residuals of the previous step, plus the weak
    log-gain prior over ``members`` (:func:`_refine`; left out if the start has a gain
    <= 0). Returns the refined (k,) g and o."""
    m, k = z.shape
    q = 2 if offset else 1
    col = np.full(k, -1, dtype=np.int64)
    col[free] = np.arange(len(free))
    g, o = g.copy(), o.copy()
    weight = base.copy()

    def profile(
        g: np.ndarray, o: np.ndarray, weight: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        htt = (weight * g * g).sum(axis=1)
        t = np.divide((weight * g * (z - o)).sum(axis=1), htt, out=np.zeros(m), where=htt > 0)
        r = z - g * t[:, None] - o
        return t, r, htt, float(np.sum(weight * r * r)) + _log_prior(g, members, lam)

    lam = 0.0
    t, r, htt, cost = profile(g, o, weight)

    def standardised(r: np.ndarray, weight: np.ndarray, htt: np.ndarray) -> np.ndarray:
        # |r| / sqrt(1 - h) with the leverage h of the observation on its sample's colour:
        # all the observations of a sample then have the same scale (the raw residuals of
        # a photo with a large gain are smaller), so that the robust weights do not favour
        # one photo of a sample over another, which would bias the gains like a wrong
        # ratio of error variances in errors-in-variables regression.
        lev = np.divide(weight * g * g, htt[:, None], out=np.ones_like(r), where=htt[:, None] > 0)
        return np.abs(r * scale) / np.sqrt(np.maximum(1.0 - lev, 1e-3))

    sigma = _sigma(standardised(r, weight, htt), base)  # the scale stays that of the start
    if np.all(g[members] > 0):
        lam = sigma**2 / GAIN_PRIOR_SIGMA**2
        cost = cost + _log_prior(g, members, lam)
    n_members = len(members)
    for step in range(steps):
        if step and robust:
            weight = base * _tukey(standardised(r, weight, htt), sigma)
            t, r, htt, cost = profile(g, o, weight)
        # Normal equations in (t, theta) with J = d(prediction) / d(unknowns); t eliminated.
        n_theta = q * len(free)
        e = np.zeros((m, n_theta))  # the (t, theta) block
        u = np.zeros((n_theta, n_theta))
        b_theta = np.zeros(n_theta)
        for i in free:
            wi = weight[:, i]
            j = q * col[i]
            e[:, j] = wi * g[i] * t
            u[j, j] = np.sum(wi * t * t)
            b_theta[j] = np.sum(wi * t * r[:, i])
            if offset:
                e[:, j + 1] = wi * g[i]
                u[j, j + 1] = u[j + 1, j] = np.sum(wi * t)
                u[j + 1, j + 1] = np.sum(wi)
                b_theta[j + 1] = np.sum(wi * r[:, i])
        if lam > 0:
            # Prior: gradient lam (l_i - mean l) / g_i, Gauss-Newton Hessian
            # lam (delta_ij - 1 / n) / (g_i g_j) in the gains.
            ell = np.log(g[members])
            dev = np.zeros(k)
            dev[members] = ell - ell.mean()
            idx = q * col[free]
            gf = g[free]
            u[np.ix_(idx, idx)] += lam * (np.eye(len(free)) - 1.0 / n_members) / np.outer(gf, gf)
            b_theta[idx] -= lam * dev[free] / gf
        b_t = (weight * g * r).sum(axis=1)
        inv = np.divide(1.0, htt, out=np.zeros(m), where=htt > 0)
        schur = u - e.T @ (e * inv[:, None])
        rhs = b_theta - e.T @ (b_t * inv)
        schur[np.diag_indices_from(schur)] += 1e-12 * max(float(np.trace(schur)), 1e-300)
        try:
            delta = np.linalg.solve(schur, rhs)
        except np.linalg.LinAlgError:
            break
        step_g = np.zeros(k)
        step_o = np.zeros(k)
        step_g[free] = delta[0::q]
        if offset:
            step_o[free] = delta[1::q]
        for _ in range(8):
            trial = profile(g + step_g, o + step_o, weight)
            if trial[3] <= cost:
                break
            step_g, step_o = 0.5 * step_g, 0.5 * step_o
        else:
            break  # no step lowers the cost: converged (or stuck)
        g, o = g + step_g, o + step_o
        t, r, htt, cost = trial
        if max(np.abs(step_g).max(), np.abs(step_o).max() / o_unit) < 1e-5:
            break
    return g, o
