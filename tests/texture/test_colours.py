"""Colour sampling: bilinear lookup at the projected pixels, NaN where a photo does not see."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.texture.colours import bilinear, sample_colours
from tests.texture.truth import TrueVisibility, psnr, seed_setup, true_visibility


def _vis(pixels: np.ndarray, visible: np.ndarray) -> TrueVisibility:
    n, k = visible.shape
    ones = np.ones((n, k))
    return TrueVisibility(visible, pixels, ones, ones, 100 * ones, 64 * ones, ones)


def test_bilinear_reproduces_a_linear_image_exactly() -> None:
    v, u = np.mgrid[0:40, 0:60]
    image = np.stack([2 * u + 3 * v, 250 - 4 * v, u], axis=2).astype(np.uint8)
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [59, 39], size=(500, 2))
    got = bilinear(image, uv)
    expect = np.column_stack([2 * uv[:, 0] + 3 * uv[:, 1], 250 - 4 * uv[:, 1], uv[:, 0]])
    np.testing.assert_allclose(got, expect, atol=1e-9)
    # Pixel centres give the pixel itself; the half-pixel rim takes the edge pixel.
    np.testing.assert_allclose(bilinear(image, np.array([[3.0, 5.0]]))[0], image[5, 3])
    np.testing.assert_allclose(bilinear(image, np.array([[-0.5, 39.4]]))[0], image[39, 0])
    assert np.isnan(bilinear(image, np.array([[np.nan, 1.0]]))).all()


def test_sample_colours_nan_where_not_visible_and_grey_images() -> None:
    v, u = np.mgrid[0:20, 0:30]
    rgb = np.stack([u, v, u + v], axis=2).astype(np.uint8)
    grey = (5 * u).astype(np.uint8)
    pixels = np.array([[[1.5, 2.25], [3.0, 4.0]], [[10.0, 10.0], [7.5, 0.5]]])
    visible = np.array([[True, False], [True, True]])
    out = sample_colours([rgb, grey], _vis(pixels, visible))
    assert out.shape == (2, 2, 3)
    np.testing.assert_allclose(out[0, 0], [1.5, 2.25, 3.75])
    assert np.isnan(out[0, 1]).all()
    np.testing.assert_allclose(out[1, 1], [37.5, 37.5, 37.5])
    with pytest.raises(ValidationError, match="`images` holds 1 photos but the visibility"):
        sample_colours([rgb], _vis(pixels, visible))
    with pytest.raises(ValidationError, match=r"`images\[1\]` must be an \(h, w, 3\)"):
        sample_colours([rgb, np.zeros((4, 4, 2))], _vis(pixels, visible))


def test_reference_photo_colours_match_the_albedo() -> None:
    """Photo 0 of seed 002's set-up (flat light, gain 1, gamma 1) shows the albedo: sampled at
    the true projections of the vertices it sees, away from the face's rim (where the albedo
    jumps to the ground's and bilinear lookup mixes the two), it matches to > 40 dB."""
    scene, mesh, photos = seed_setup()
    vis = true_visibility(scene, mesh, photos.cameras)
    colours = sample_colours(photos.images, vis)
    assert vis.visible[:, 0].all()
    inner = vis.occlusion_distance[:, 0] > 2.0
    assert 0.8 < inner.mean() < 0.97
    truth = np.asarray(mesh.vertex_colors, dtype=float)
    assert psnr(colours[inner, 0], truth[inner]) > 40.0
    unseen = ~vis.visible
    assert unseen.sum() > 500
    assert np.isnan(colours[unseen]).all()
    assert np.isfinite(colours[~unseen]).all()
