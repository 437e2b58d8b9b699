"""Scan-line filters against synthetic truth: the LMS adaptive filter (seed 004, eq. 1-5),
Savitzky-Golay and the bilateral filter along the line.

Measured here (noise sigma 0.1 on 600-sample profiles, seed 0; RMS error against truth):

| profile | raw | LMS causal | LMS symmetric | Savitzky-Golay 15/2 | bilateral 7 |
| plane   | 0.100 | 0.070 | 0.038 | 0.038 | 0.035 |
| step 5  | 0.096 | 0.352 | 0.199 | 0.162 | 0.035 |
| sphere  | 0.103 | 0.134 | 0.039 | 0.038 | 0.055 |

The seed's causal LMS only helps on a plane: it lags on slopes and curvature (it is a one-sided
predictor) and rings after a step. Savitzky-Golay is best on smooth curved lines, the bilateral
filter on lines with edges (it keeps the step sharp). On a stripe triangulated on the 36.1 mm
ball (synth.laser, 0.3 px noise across the stripe): raw 0.097 mm, Savitzky-Golay 0.045 mm,
bilateral 0.060 mm, symmetric LMS 0.066 mm, causal LMS 0.347 mm.
"""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.laser.filtering import (
    _lms_kernel,
    _offsets,
    bilateral_smooth,
    filter_rms,
    lms_filter,
    lms_recursion,
    noise_level,
    savgol_smooth,
)

SIGMA = 0.1
N = 600


def _profiles() -> dict[str, np.ndarray]:
    x = np.linspace(0.0, 60.0, N)
    return {
        "plane": 0.2 * x + 100.0,
        "step": np.where(x > 30.0, 105.0, 100.0),
        "sphere": np.sqrt(40.0**2 - (x - 30.0) ** 2),
    }


def _noisy(truth: np.ndarray, seed: int = 0) -> np.ndarray:
    return truth + np.random.default_rng(seed).normal(0.0, SIGMA, truth.shape)


def _all_filters(d: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "lms": lms_filter(d, mu=0.01, order=8),
        "lms_symmetric": lms_filter(d, mu=0.01, order=8, taps="symmetric", passes=2),
        "savgol": savgol_smooth(d, window=15, polyorder=2),
        "bilateral": bilateral_smooth(d, half_width=7),
    }


def test_noise_reduction_on_a_plane() -> None:
    truth = _profiles()["plane"]
    d = _noisy(truth)
    raw = filter_rms(d, truth)
    assert 0.09 < raw < 0.11
    out = {k: filter_rms(v, truth) for k, v in _all_filters(d).items()}
    # measured: lms 0.070, lms_symmetric 0.038, savgol 0.038, bilateral 0.035
    assert out["lms"] < 0.8 * raw
    assert out["lms_symmetric"] < 0.5 * raw
    assert out["savgol"] < 0.5 * raw
    assert out["bilateral"] < 0.5 * raw


def test_sphere_section_savgol_best_causal_lms_lags() -> None:
    truth = _profiles()["sphere"]
    d = _noisy(truth, 1)
    raw = filter_rms(d, truth)
    out = {k: filter_rms(v, truth) for k, v in _all_filters(d).items()}
    assert out["savgol"] < 0.5 * raw
    assert out["lms_symmetric"] < 0.5 * raw
    # The seed's causal predictor lags on the curved section: no better than the raw line.
    assert out["lms"] > 0.9 * raw
    assert out["savgol"] == min(out.values())


def test_step_edge_kept_by_bilateral_smeared_by_savgol() -> None:
    truth = _profiles()["step"]
    d = _noisy(truth, 2)
    edge = int(np.argmax(np.diff(truth) > 0)) + 1
    near = slice(edge - 8, edge + 8)
    bil = bilateral_smooth(d, half_width=7)
    sg = savgol_smooth(d, window=15, polyorder=2)
    lms = lms_filter(d, mu=0.01, order=8)
    # bilateral: the samples next to the step keep their side (error well under the noise)
    assert np.max(np.abs(bil[near] - truth[near])) < 3 * SIGMA
    assert filter_rms(bil, truth) < 0.5 * filter_rms(d, truth)
    # Savitzky-Golay and the LMS smear / ring at the step of height 5
    assert np.max(np.abs(sg[near] - truth[near])) > 0.5
    assert np.max(np.abs(lms[near] - truth[near])) > 1.0
    # 10-90 % rise of the bilateral output within 2 samples
    lo, hi = 100.5, 104.5
    i10 = int(np.argmax(bil > lo))
    i90 = int(np.argmax(bil > hi))
    assert i90 - i10 <= 2


def test_lms_converges_error_tends_to_the_noise() -> None:
    # eq. 3: as w adapts, the error e(n) falls towards the noise s(n). Measured (mu 0.002,
    # N 16, sinusoid of amplitude 3 plus noise 0.5): error power 2.0 sigma^2 over the first
    # 400 samples, 1.29 sigma^2 over the last 400 (the predictor's floor above sigma^2),
    # output RMS 0.28 against the truth.
    n = 4000
    x = np.arange(n)
    truth = 3.0 * np.sin(2 * np.pi * x / 200.0)
    noise = np.random.default_rng(3).normal(0.0, 0.5, n)
    tr = lms_recursion(truth + noise, mu=0.002, order=16, taps="causal")
    early = np.var(tr.error[:400]) / 0.25
    late = np.var(tr.error[-400:]) / 0.25
    assert early > 1.4 * late
    assert 1.0 < late < 1.4
    assert np.corrcoef(tr.error[-400:], noise[-400:])[0, 1] > 0.8
    assert filter_rms(tr.output[n // 2 :], truth[n // 2 :]) < 0.6 * 0.5
    assert np.all(np.isfinite(tr.weights))


def test_mu_outside_stable_range_is_refused() -> None:
    d = _noisy(_profiles()["plane"])
    with pytest.raises(
        ValidationError, match=r"outside the stable range 0 < mu < 2 / order = 0\.25"
    ):
        lms_filter(d, mu=0.3, order=8)
    with pytest.raises(ValidationError, match="`mu` must be a finite number > 0"):
        lms_filter(d, mu=0.0, order=8)
    with pytest.raises(ValidationError, match="`order` must be even"):
        lms_filter(d, mu=0.01, order=7, taps="symmetric")


def test_the_stability_bound_is_real() -> None:
    # The unchecked recursion at mu = 2.5 x the bound blows up on the scaled line.
    truth = _profiles()["plane"]
    d = _noisy(truth)
    s = (d - d.mean()) / d.std()
    y, _ = _lms_kernel(s, _offsets(8, 1, "causal"), 2.5 * 2 / 8, np.full(8, 1 / 8), 1)
    assert not np.all(np.abs(y) < 1e6)
    ok = lms_filter(d, mu=0.9 * 2 / 8, order=8)
    assert np.all(np.isfinite(ok))


def test_lines_as_list_and_points() -> None:
    prof = _profiles()
    lines = [_noisy(prof["plane"], 4), _noisy(prof["sphere"], 5)[:300]]
    out = savgol_smooth(lines, window=11)
    assert isinstance(out, list) and [len(o) for o in out] == [600, 300]
    single = savgol_smooth(lines[1], window=11)
    np.testing.assert_allclose(out[1], single)
    pts = np.column_stack([np.linspace(0, 60, N), np.zeros(N), lines[0]])
    for f in (lms_filter(pts, mu=0.01), bilateral_smooth(pts), savgol_smooth(pts)):
        assert f.shape == pts.shape
    assert lines[0].flags.writeable  # inputs untouched
    np.testing.assert_array_equal(lines[0], _noisy(prof["plane"], 4))


def test_bad_lines() -> None:
    d = _noisy(_profiles()["plane"])
    d[10] = np.nan
    for fn in (lms_filter, savgol_smooth, bilateral_smooth):
        with pytest.raises(ValidationError, match=r"1 non-finite value"):
            fn(d)
    with pytest.raises(TooFewPointsError, match="at least 11 samples, got 5"):
        savgol_smooth(np.arange(5.0), window=11)
    with pytest.raises(TooFewPointsError, match="at least 2 samples"):
        lms_filter(np.zeros(1))
    with pytest.raises(ValidationError, match="must be odd"):
        savgol_smooth(np.arange(50.0), window=10)


def test_noise_level_estimate() -> None:
    d = _noisy(_profiles()["sphere"], 6)
    assert noise_level(d) == pytest.approx(SIGMA, rel=0.15)


def _triangulated_stripe(sigma_px: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """True stripe points on seed 004's ball from synth.laser and the same points triangulated
    from stripe centres with Gaussian noise across the stripe (metres)."""
    from meshwright.synth.laser import laser_scan, laser_sensor
    from meshwright.synth.scene import sphere_scene

    sen = laser_sensor()
    scan = laser_scan(sphere_scene(), sen, n_images=3, noise=0.0)
    k = int(np.argmax([len(p) for p in scan.points]))
    truth, uv = np.asarray(scan.points[k]), np.asarray(scan.pixels[k])
    cam = sen.camera
    u = uv[:, 0] + np.random.default_rng(seed).normal(0.0, sigma_px, len(uv))
    ray = np.column_stack([(u - cam.cx) / cam.fx, (uv[:, 1] - cam.cy) / cam.fy, np.ones(len(u))])
    c = np.asarray(sen.planes[0].coefficients)
    t = -c[3] / (ray @ c[:3])
    return truth, ray * t[:, None]


def test_triangulated_stripe_on_the_ball() -> None:
    # Measured (0.3 px across the stripe, 248 points ~0.5-1 mm apart on the 36.1 mm ball,
    # RMS in mm): raw 0.097, Savitzky-Golay 15/2 0.045, bilateral h=3 0.060, LMS symmetric
    # N=8 0.066, the seed's causal LMS N=8 0.347 (the one-sided predictor lags on the curve).
    truth, noisy = _triangulated_stripe(0.3, 7)
    assert len(truth) > 100
    raw = filter_rms(noisy, truth)
    assert 0.8e-4 < raw < 1.2e-4
    sg = filter_rms(savgol_smooth(noisy, window=15, polyorder=2), truth)
    bil = filter_rms(bilateral_smooth(noisy, half_width=3), truth)
    lms_sym = filter_rms(lms_filter(noisy, mu=0.01, order=8, taps="symmetric", passes=2), truth)
    lms = filter_rms(lms_filter(noisy, mu=0.01, order=8), truth)
    assert sg < 0.55 * raw
    assert bil < 0.7 * raw
    assert lms_sym < 0.75 * raw
    assert lms > raw
    assert sg < min(bil, lms_sym, lms)
