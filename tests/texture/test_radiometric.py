"""Radiometric correction: per-photo gains (offsets, colour matrices, power laws) solved
jointly from the samples several photos see, expressed relative to one reference photo."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.synth.mesh_photos import mesh_photos
from meshwright.synth.viewpoints import intrinsics, look_at
from meshwright.texture.blend import blend_weights
from meshwright.texture.colours import sample_colours
from meshwright.texture.radiometric import (
    RADIOMETRIC_MODELS,
    Radiometric,
    apply_radiometric,
    radiometric_gains,
)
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
    """Random colours in place of the photos: whatever the model, every photo is flagged as
    not following the others (the fit no longer collapses to make this visible)."""
    colours, weights, _ = _synthetic(n=2000, seed=7)
    sound = radiometric_gains(colours, weights)
    assert sound.problems == ()
    assert np.all(sound.agreement > 0.99)
    np.testing.assert_allclose(sound.contrast, 1.0 / GAIN, rtol=0.01)
    rng = np.random.default_rng(7)
    noise = np.where(np.isfinite(colours), rng.uniform(0, 255, colours.shape), np.nan)
    for model in RADIOMETRIC_MODELS:
        radio = radiometric_gains(noise, weights, model=model)  # type: ignore[arg-type]
        flagged = [p for p in radio.problems if "do not follow those of the other photos" in p]
        assert [int(p.split()[1].rstrip(":")) for p in flagged] == [0, 1, 2, 3], model
        assert np.all(np.abs(radio.agreement) < 0.15)


def _collapsed(gains: float, contrast: float, k: int = 6) -> Radiometric:
    """A result with every photo but the reference at the given gain and contrast."""
    g = np.full((k, 3), gains)
    g[0] = 1.0
    c = np.full((k, 3), contrast)
    c[0] = 1.0
    return Radiometric(
        "gain-offset",
        g,
        np.zeros((k, 3)),
        np.stack([np.diag(row) for row in g]),
        np.ones((k, 3)),
        0,
        24.3,
        7.7,
        1000,
        1000,
        np.ones(k, dtype=bool),
        contrast=c,
        agreement=np.full((k, 3), 0.8),
    )


def test_problems_flag_a_collapse() -> None:
    """The temple ring's former result (gains ~0.01: every photo but the reference mapped to
    one colour, though the disagreement went down) is flagged for every photo; a partial
    collapse of all photos but the reference (0.4 each, plausible one by one) is flagged as
    a whole; plausible exposure differences are not."""
    full = _collapsed(0.008, 0.008).problems
    assert sum("implausible gains" in p for p in full) == 5
    assert sum("changes its contrast by" in p for p in full) == 5
    assert any("the photos other than the reference" in p for p in full)
    partial = _collapsed(0.4, 0.4).problems
    assert len(partial) == 1
    assert partial[0].startswith(
        "the correction changes the contrast of the photos other than the reference by "
        "[0.4, 0.4, 0.4] on average"
    )
    assert _collapsed(0.7, 0.7).problems == ()
    assert _collapsed(1.6, 1.6).problems == ()
    # Unknown contrast and agreement (results built by hand): only the transforms are judged.
    bare = dataclasses.replace(
        _collapsed(0.4, 0.4), contrast=np.zeros((0, 3)), agreement=np.zeros((0, 3))
    )
    assert bare.problems == ()


def _ring(
    k: int = 12,
    per: int = 3000,
    noise: float = 5.0,
    offsets: bool = True,
    shuffle: bool = False,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Photos in a ring: sample block j (``per`` samples, true colours U(40, 160)) is seen by
    photos j and j + 1 (mod k) only, so the reference photo 0 shares samples with photos 1
    and k - 1 alone. Photo i shows ``GAIN_i T + OFFSET_i`` + Gaussian noise (gains 0.7 to 1.3
    times a white balance 0.9 to 1.1; photo 0 at 1 and 0). The samples are in block order (a
    periodic order of the photos) or, with ``shuffle``, in a random order. Returns
    (colours, weights, gains, offsets)."""
    rng = np.random.default_rng(seed)
    gain = rng.uniform(0.7, 1.3, (k, 1)) * rng.uniform(0.9, 1.1, (k, 3))
    offset = rng.uniform(-8.0, 8.0, (k, 3)) if offsets else np.zeros((k, 3))
    gain[0], offset[0] = 1.0, 0.0
    n = k * per
    truth = rng.uniform(40.0, 160.0, (n, 3))
    colours = truth[:, None] * gain[None] + offset[None] + rng.normal(0.0, noise, (n, k, 3))
    block = np.arange(n) % k
    seen = np.zeros((n, k), dtype=bool)
    seen[np.arange(n), block] = True
    seen[np.arange(n), (block + 1) % k] = True
    colours = np.clip(colours, 0.0, 255.0)
    colours[~seen] = np.nan
    if shuffle:
        order = rng.permutation(n)
        colours, seen = colours[order], seen[order]
    return colours, seen.astype(float), gain, offset


@pytest.mark.parametrize("model", RADIOMETRIC_MODELS)
def test_ring_of_photos_known_gains_recovered(model: str) -> None:
    """12 photos in a ring, each sharing samples with its two neighbours only (5 DN of
    noise): every model recovers the known gains within 4 % (gain only: 1 %; the error of
    each link adds up around the ring), the offsets within 3 DN (colour matrix: 4 DN), the
    exponents of the power law within 4 %. (Fixing the reference photo alone let the colour
    matrices run away here, and a strided subset of the periodic samples dropped whole
    photo pairs.)"""
    colours, weights, gain, offset = _ring(offsets=model in ("gain-offset", "matrix"))
    radio = radiometric_gains(colours, weights, model=model)  # type: ignore[arg-type]
    assert radio.problems == ()
    assert radio.connected.all()
    err = np.abs(radio.gains * gain - 1.0).max()
    assert err < (0.01 if model == "gain" else 0.04)
    np.testing.assert_array_equal(radio.gains[0], 1.0)
    if model in ("gain-offset", "matrix"):
        atol = 3.0 if model == "gain-offset" else 4.0
        np.testing.assert_allclose(radio.offsets, -offset / gain, atol=atol)
    if model == "matrix":
        off_diagonal = radio.matrices * (1.0 - np.eye(3))
        assert np.abs(off_diagonal).max() < 0.04
    if model == "gamma":
        np.testing.assert_allclose(radio.exponents, 1.0, atol=0.04)
    assert radio.rms_after < 0.6 * radio.rms_before


@pytest.mark.parametrize("model", RADIOMETRIC_MODELS)
def test_ring_with_a_large_disagreement_does_not_collapse(model: str) -> None:
    """The same ring with 25 DN of noise (photos that agree about as poorly as the
    Middlebury temple's, correlation ~0.6 between neighbours), samples in random order:
    holding the reference fixed let the photos away from the reference shrink towards one
    constant colour here (gains 0.001 to 0.006; colour matrices 0.002 to 0.09; power-law
    exponents down to 0.07).
    Now the gains stay near the truth (within 35 %: the error of each link, ~3 %, adds up
    around the ring), the contrast of every photo is kept, and nothing is flagged."""
    colours, weights, gain, _ = _ring(
        per=4000, noise=25.0, offsets=model in ("gain-offset", "matrix"), shuffle=True, seed=1
    )
    radio = radiometric_gains(colours, weights, model=model)  # type: ignore[arg-type]
    assert radio.problems == ()
    assert np.all((radio.gains > 0.5) & (radio.gains < 2.0))
    assert np.abs(np.log(radio.gains * gain)).max() < 0.35
    assert np.all(radio.contrast * gain > 0.7)
    assert radio.rms_after < radio.rms_before


def _inner_wall(n_azimuth: int = 720, n_height: int = 50, seed: int = 0) -> Mesh:
    """The inside of a cylinder (radius 1, height 0.5, z up; faces towards the axis) with
    vertex colours: smooth waves plus per-vertex detail (std 20 DN) around 110 DN."""
    rng = np.random.default_rng(seed)
    az = np.linspace(0.0, 2.0 * np.pi, n_azimuth, endpoint=False)
    height = np.linspace(-0.25, 0.25, n_height)
    a, h = (g.ravel() for g in np.meshgrid(az, height, indexing="ij"))
    vertices = np.column_stack([np.cos(a), np.sin(a), h])
    idx = np.arange(n_azimuth * n_height).reshape(n_azimuth, n_height)
    nxt = np.roll(idx, -1, axis=0)
    faces = np.vstack(
        [
            np.stack([idx[:, :-1], nxt[:, 1:], nxt[:, :-1]], axis=-1).reshape(-1, 3),
            np.stack([idx[:, :-1], idx[:, 1:], nxt[:, 1:]], axis=-1).reshape(-1, 3),
        ]
    )
    colour = 110.0 + rng.normal(0.0, 20.0, (len(vertices), 3))
    for ch in range(3):
        for f in (3, 7, 17):
            phase = rng.uniform(0.0, 2.0 * np.pi, 2)
            colour[:, ch] += 25.0 * np.sin(f * a + phase[0]) * np.cos(2 * f * h + phase[1])
    return Mesh(vertices, faces, vertex_colors=np.clip(colour, 0, 255).astype(np.uint8))


def test_rendered_ring_of_photos() -> None:
    """12 photos rendered from near the axis of a cylinder, looking out at its inner wall
    (45 deg field of view, 30 deg apart: each photo overlaps its two neighbours only), with
    known exposure gains and white balance: the texture layer's visibility and weights, then
    every model recovers the gains within 2 % (gain only: 1 %)."""
    mesh = _inner_wall()
    k = 12
    base = intrinsics(640, 480, hfov_deg=45.0)
    cameras = []
    for i in range(k):
        direction = np.array([np.cos(2 * np.pi * i / k), np.sin(2 * np.pi * i / k), 0.0])
        eye = 0.15 * direction
        cameras.append(look_at(base, eye, eye + direction, name=f"photo_{i:02d}"))
    rng = np.random.default_rng(1)
    gains = rng.uniform(0.75, 1.25, k)
    white = rng.uniform(0.93, 1.07, (k, 3))
    gains[0], white[0] = 1.0, 1.0
    photos = mesh_photos(mesh, cameras, gains=gains, white_balance=white, noise=2.0, seed=2)
    vis = visibility(mesh, cameras)
    raw = sample_colours(photos.images, vis)
    weights = blend_weights(vis, "smooth")
    seen = weights > 0
    overlap = seen.T.astype(int) @ seen.astype(int)
    assert np.all(overlap[0, 2:-1] == 0) and overlap[0, 1] > 500 and overlap[0, -1] > 500
    true_gain = gains[:, None] * white
    for model in RADIOMETRIC_MODELS:
        radio = radiometric_gains(raw, weights, model=model)  # type: ignore[arg-type]
        assert radio.problems == (), model
        err = np.abs(radio.gains * true_gain - 1.0).max()
        assert err < (0.01 if model == "gain" else 0.02), (model, err)
        assert radio.rms_after < 0.1 * radio.rms_before


@pytest.mark.slow
def test_temple_ring_is_not_collapsed(data_dir: Path) -> None:
    """The Middlebury temple ring (16 real photos around the object, reference photo 0)
    on a visual hull: the fit used to map every photo but the reference to one constant
    colour (gains ~0.006 to 0.011, offsets ~(136, 109, 69)). Now no problem is flagged, the
    gains stay within [0.5, 2], the disagreement goes down, and on the samples each photo
    shares with others the corrected values keep at least half of the raw spread."""
    from meshwright.io import load
    from meshwright.io._images import read_texture
    from meshwright.surface.visual_hull import silhouettes_from_images, visual_hull
    from meshwright.texture.samples import vertex_samples

    folder = data_dir / "multiview" / "temple_sparse_ring"
    cameras = load(folder / "templeSR_par.txt")
    images = [read_texture(p) for p in sorted(folder.glob("*.png"))]
    hull = visual_hull(silhouettes_from_images(images), cameras, resolution=96)
    vis = visibility(hull, cameras, vertex_samples(hull))
    raw = sample_colours(images, vis)
    weights = blend_weights(vis, "smooth")
    radio = radiometric_gains(raw, weights)
    assert radio.problems == ()
    assert np.all((radio.gains > 0.5) & (radio.gains < 2.0))
    assert radio.rms_after < 0.9 * radio.rms_before
    corrected = apply_radiometric(raw, radio)
    shared = (weights > 0).sum(axis=1) >= 2
    for i in range(radio.n_photos):
        mine = shared & (weights[:, i] > 0)
        ratio = np.std(corrected[mine, i], axis=0) / np.std(raw[mine, i], axis=0)
        assert np.all((ratio > 0.5) & (ratio < 2.0)), (i, ratio)
