"""Radiometric correction: per-photo gains (offsets, colour matrices, power laws) solved
jointly from the samples several photos see, with one photo fixed."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.texture.blend import blend_weights
from meshwright.texture.colours import sample_colours
from meshwright.texture.radiometric import apply_radiometric, radiometric_gains
from meshwright.texture.visibility import visibility
from tests.texture.truth import seed_setup

GAIN = np.array([[1.0, 1.0, 1.0], [0.8, 0.85, 0.9], [1.2, 1.1, 1.15], [0.95, 1.05, 0.9]])
OFFSET = np.array([[0.0, 0.0, 0.0], [5.0, -3.0, 2.0], [-4.0, 6.0, 0.0], [2.0, 2.0, -5.0]])


def _synthetic(
    n: int = 3000, outliers: float = 0.0, noise: float = 1.0, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True colours T (n, 3) in [20, 200]; photo i shows ``GAIN_i T + OFFSET_i`` + noise;
    each sample is seen by a random 2 to 4 of the 4 photos; a share of ``outliers`` of the
    observations is replaced by random values. Returns (colours, weights, T)."""
    rng = np.random.default_rng(seed)
    truth = rng.uniform(20.0, 200.0, (n, 3))
    k = len(GAIN)
    colours = truth[:, None, :] * GAIN[None] + OFFSET[None] + rng.normal(0, noise, (n, k, 3))
    seen = np.zeros((n, k), dtype=bool)
    for p in range(n):
        seen[p, rng.choice(k, size=rng.integers(2, k + 1), replace=False)] = True
    bad = rng.random((n, k)) < outliers
    colours[bad] = rng.uniform(0.0, 255.0, (int(bad.sum()), 3))
    colours = np.clip(colours, 0.0, 255.0)
    colours[~seen] = np.nan
    return colours, seen.astype(float), truth


def test_known_gains_and_offsets_recovered_within_one_percent() -> None:
    colours, weights, truth = _synthetic()
    radio = radiometric_gains(colours, weights, model="gain-offset", reference=0)
    # Photo i to the reference: x' = (x - OFFSET_i) / GAIN_i.
    np.testing.assert_allclose(radio.gains, 1.0 / GAIN, rtol=0.01)
    np.testing.assert_allclose(radio.offsets, -OFFSET / GAIN, atol=1.0)
    np.testing.assert_array_equal(radio.gains[0], 1.0)
    np.testing.assert_array_equal(radio.offsets[0], 0.0)
    assert radio.n_shared == len(truth)
    assert radio.rms_before > 10.0
    assert radio.rms_after < 1.2  # the noise (1 DN) is what is left
    corrected = apply_radiometric(colours, radio)
    err = corrected - truth[:, None, :]
    assert np.sqrt(np.nanmean(err**2)) < 1.5


def test_gains_robust_to_outliers() -> None:
    """5 % of the observations are random (misregistered samples): the robust weights keep the
    gains within 1 %; plain least squares does worse."""
    colours, weights, _ = _synthetic(outliers=0.05, seed=1)
    robust = radiometric_gains(colours, weights)
    plain = radiometric_gains(colours, weights, robust=False)
    err_robust = np.abs(robust.gains * GAIN - 1.0).max()
    err_plain = np.abs(plain.gains * GAIN - 1.0).max()
    assert err_robust < 0.01
    assert err_plain > 2 * err_robust


def test_gain_only_and_reference_choice() -> None:
    colours, weights, _ = _synthetic(seed=2)
    colours = colours - OFFSET[None]  # pure gains
    radio = radiometric_gains(colours, weights, model="gain", reference=2)
    np.testing.assert_allclose(radio.gains, GAIN[2] / GAIN, rtol=0.01)
    np.testing.assert_array_equal(radio.offsets, 0.0)
    assert radio.reference == 2


def test_colour_matrix_model() -> None:
    """A photo that mixes channels (a white-balance matrix) is undone by the matrix model, not
    by per-channel gains."""
    rng = np.random.default_rng(3)
    n, k = 2000, 3
    truth = rng.uniform(20.0, 200.0, (n, 3))
    mix = np.array(
        [np.eye(3), [[0.9, 0.1, 0.0], [0.05, 0.85, 0.1], [0.0, 0.15, 0.95]], 1.1 * np.eye(3)]
    )
    colours = np.einsum("kij,nj->nki", mix, truth) + rng.normal(0, 0.5, (n, k, 3))
    weights = np.ones((n, k))
    radio = radiometric_gains(colours, weights, model="matrix")
    for i in range(k):
        np.testing.assert_allclose(radio.matrices[i] @ mix[i], np.eye(3), atol=0.01)
    diag = radiometric_gains(colours, weights, model="gain-offset")
    assert radio.rms_after < 0.7 < 2.0 < diag.rms_after


def test_gamma_model_recovers_power_laws() -> None:
    """Photos with response 255 (e L)^(1/gamma): the gamma model recovers gamma and the
    exposure within 1 %; an affine model leaves a larger disagreement between photos."""
    rng = np.random.default_rng(4)
    n, k = 3000, 3
    radiance = rng.uniform(0.05, 0.8, (n, 3))
    exposure = np.array([1.0, 0.8, 1.2])
    gamma = np.array([1.0, 0.85, 1.15])
    colours = 255.0 * (exposure[None, :, None] * radiance[:, None, :]) ** (
        1.0 / gamma[None, :, None]
    )
    colours = colours + rng.normal(0, 0.5, colours.shape)
    weights = np.ones((n, k))
    radio = radiometric_gains(colours, weights, model="gamma")
    # x_ref / 255 = (x_i / 255)^gamma_i / exposure_i
    np.testing.assert_allclose(radio.exponents, np.repeat(gamma[:, None], 3, axis=1), rtol=0.01)
    np.testing.assert_allclose(
        radio.gains, np.repeat(1.0 / exposure[:, None], 3, axis=1), rtol=0.01
    )
    affine = radiometric_gains(colours, weights, model="gain-offset")
    assert radio.rms_after < 0.6
    assert affine.rms_after > 2 * radio.rms_after


def test_clipped_values_are_left_out() -> None:
    colours, weights, _ = _synthetic(seed=5)
    colours[:, 2] = np.where(
        np.isfinite(colours[:, 2]), np.minimum(colours[:, 2] * 1.4, 255.0), np.nan
    )
    radio = radiometric_gains(colours, weights)
    np.testing.assert_allclose(radio.gains[2], 1.0 / (1.4 * GAIN[2]), rtol=0.01)


def test_photo_without_shared_samples_keeps_the_identity() -> None:
    colours, weights, _ = _synthetic(n=500, seed=6)
    extra = np.full((len(colours), 1, 3), np.nan)
    extra[:10, 0] = 50.0
    colours = np.concatenate([colours, extra], axis=1)
    w = np.concatenate([weights, np.zeros((len(colours), 1))], axis=1)
    w[:10] = 0.0
    w[:10, 4] = 1.0  # seen by photo 4 alone
    radio = radiometric_gains(colours, w)
    np.testing.assert_array_equal(radio.connected, [True, True, True, True, False])
    np.testing.assert_array_equal(radio.gains[4], 1.0)
    np.testing.assert_array_equal(radio.offsets[4], 0.0)
    assert radio.n_shared == 490
    single = radiometric_gains(colours[:, :1], w[:, :1])
    assert single.n_shared == 0
    assert single.rms_before == single.rms_after == 0.0


def test_errors() -> None:
    colours, weights, _ = _synthetic(n=50)
    with pytest.raises(ValidationError, match=r"`reference` must be in 0\.\.3, got 4"):
        radiometric_gains(colours, weights, reference=4)
    with pytest.raises(ValidationError, match="`model` must be one of gain-offset, gain, matrix"):
        radiometric_gains(colours, weights, model="curve")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match=r"`weights` must have shape \(50, 4\)"):
        radiometric_gains(colours, weights[:, :3])
    bad = weights.copy()
    bad[np.isnan(colours[:, :, 0])] = 1.0
    with pytest.raises(ValidationError, match="`colours` are NaN at"):
        radiometric_gains(colours, bad)


@pytest.mark.parametrize("model", ["gain-offset", "gamma"])
def test_seed_setup_exposures_recovered(model: str) -> None:
    """Seed 002's set-up with gamma 1 (exposure gain x white balance per channel): both models
    recover the inverse gains within 1 % from the vertices the photos share; with the
    photos' gammas (0.88 to 1.07), the gamma model recovers gains and gammas within 1 %."""
    _, mesh, photos = seed_setup(gammas=(1.0,) * 5)
    vis = visibility(mesh, photos.cameras)
    colours = sample_colours(photos.images, vis)
    radio = radiometric_gains(colours, blend_weights(vis, "smooth"), model=model)
    true_gain = photos.gains[:, None] * photos.white_balance
    np.testing.assert_allclose(radio.gains * true_gain, 1.0, rtol=0.01)
    assert radio.n_shared > 3000
    assert radio.rms_after < 0.2 * radio.rms_before
    if model == "gamma":
        _, mesh, photos = seed_setup()
        vis = visibility(mesh, photos.cameras)
        colours = sample_colours(photos.images, vis)
        radio = radiometric_gains(colours, blend_weights(vis, "smooth"), model=model)
        true_gain = photos.gains[:, None] * photos.white_balance
        np.testing.assert_allclose(radio.gains * true_gain, 1.0, rtol=0.01)
        np.testing.assert_allclose(
            radio.exponents, np.repeat(photos.gammas[:, None], 3, axis=1), rtol=0.01
        )


def test_problems_flag_photos_that_do_not_agree() -> None:
    colours, weights, _ = _synthetic(n=2000, seed=7)
    assert radiometric_gains(colours, weights).problems == ()
    rng = np.random.default_rng(7)
    noise = np.where(np.isfinite(colours), rng.uniform(0, 255, colours.shape), np.nan)
    problems = radiometric_gains(noise, weights).problems
    assert len(problems) == 3
    assert problems[0].startswith("photo 1: implausible gains")
