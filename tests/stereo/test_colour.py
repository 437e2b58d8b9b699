"""Colour normalisation: eq. 4-6 exactly, and the three methods measured against a known gain."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from meshwright.core.errors import ValidationError
from meshwright.stereo.colour import (
    METHODS,
    colour_statistics,
    normalization_error,
    normalize_colours,
)
from meshwright.synth.scene import face_scene
from meshwright.synth.stereo import default_stereo_view, rectified_stereo_pair


def _image(seed: int = 0, shape: tuple[int, ...] = (40, 50, 3)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(30, 200, shape).astype(np.uint8)


def _gain(image: np.ndarray, gain: float, offset: float) -> np.ndarray:
    return np.clip(np.round(gain * image.astype(np.float64) + offset), 0, 255).astype(np.uint8)


def test_equation_6_exactly_with_the_middle_image_as_reference() -> None:
    imgs = [_image(0), _image(1), _image(2)]
    out = normalize_colours(imgs)  # the seed's reference: the middle image
    np.testing.assert_array_equal(out[1], imgs[1])
    ref = imgs[1].reshape(-1, 3).astype(np.float64)
    for i in (0, 2):
        src = imgs[i].reshape(-1, 3).astype(np.float64)
        mean_i = src.sum(axis=0) / len(src)  # (4)
        std_i = np.sqrt(((src - mean_i) ** 2).sum(axis=0) / len(src))  # (5)
        J = (ref.std(axis=0) / std_i) * (imgs[i] - mean_i) + ref.mean(axis=0)  # (6)
        np.testing.assert_array_equal(out[i], np.clip(np.round(J), 0, 255).astype(np.uint8))
        mean, std = colour_statistics(out[i])
        np.testing.assert_allclose(mean, ref.mean(axis=0), atol=0.3)
        np.testing.assert_allclose(std, ref.std(axis=0), rtol=0.01)


def test_single_mean_over_all_channels_and_masks() -> None:
    a, b = _image(3), _gain(_image(3), 0.8, 12.0)
    out = normalize_colours([a, b], reference=0, per_channel=False)
    mean, std = colour_statistics(out[1], per_channel=False)
    assert mean.shape == (1,) and std.shape == (1,)
    assert std[0] == pytest.approx(colour_statistics(a, per_channel=False)[1][0], rel=0.01)
    assert mean[0] == pytest.approx(colour_statistics(a, per_channel=False)[0][0], abs=0.5)
    # statistics inside the masks only: a bright square outside the masks changes nothing
    mask = np.zeros(a.shape[:2], bool)
    mask[5:30, 5:40] = True
    b2 = b.copy()
    b2[~mask] = 255
    plain = normalize_colours([a, b], reference=0, masks=[mask, mask])
    masked = normalize_colours([a, b2], reference=0, masks=[mask, mask])
    np.testing.assert_array_equal(plain[1][mask], masked[1][mask])


def test_grey_images() -> None:
    a, b = _image(4, (30, 30)), _gain(_image(4, (30, 30)), 1.2, -10.0)
    for method in METHODS:
        out = normalize_colours([a, b], reference=0, method=method)
        assert out[1].shape == (30, 30) and out[1].dtype == np.uint8
        assert normalization_error(out[1], a) < 0.6


@pytest.fixture(scope="module")
def face_pair():  # type: ignore[no-untyped-def]
    scene = face_scene()
    cam = default_stereo_view(scene, width=160, height=120)
    return (
        rectified_stereo_pair(scene, cam, baseline=0.1),
        rectified_stereo_pair(scene, cam, baseline=0.1, exposure=(1.0, 1.4)),
    )


@pytest.mark.parametrize(("gain", "offset"), [(1.3, 10.0), (2.0, 10.0), (2.5, -40.0)])
def test_known_gain_offset_with_saturation(face_pair, gain: float, offset: float) -> None:  # type: ignore[no-untyped-def]
    truth = face_pair[0].left.image
    seen = face_pair[0].left.mask
    changed = _gain(truth, gain, offset)
    unclipped = seen & np.all((changed > 0) & (changed < 255), axis=2)
    errors = {
        m: normalization_error(
            normalize_colours([truth, changed], reference=0, method=m, masks=[seen, seen])[1],
            truth,
            unclipped,
        )
        for m in METHODS
    }
    # measured (RMS DN on unclipped pixels): gain 1.3: all 0.0; gain 2.0 (15 % clipped):
    # meanstd 2.9, histogram 0.0, quantile 0.0; gain 2.5 (20 % clipped): 3.3, 0.0, 0.0
    assert errors["histogram"] < 0.1 and errors["quantile"] < 0.1
    if gain >= 2.0:
        assert errors["meanstd"] > 2.0  # the seed's method is biased by the clipping
    else:
        assert errors["meanstd"] < 0.2


def test_stereo_pair_with_an_exposure_difference(face_pair) -> None:  # type: ignore[no-untyped-def]
    ref_pair, bright = face_pair
    seen_l, seen_r = bright.left.mask, bright.right.mask
    truth = ref_pair.right.image  # the right view at the left's exposure
    before = normalization_error(bright.right.image, truth, seen_r)
    after = {
        m: normalization_error(
            normalize_colours(
                [bright.left.image, bright.right.image],
                reference=0,
                method=m,
                masks=[seen_l, seen_r],
            )[1],
            truth,
            seen_r,
        )
        for m in METHODS
    }
    # measured at 160x120: 38 DN before; meanstd 0.9, histogram 1.0, quantile 0.9 after
    assert before > 30.0
    assert all(err < 2.0 for err in after.values())


@given(st.floats(0.6, 1.4), st.floats(-20.0, 20.0), st.integers(0, 5))
def test_meanstd_matches_reference_statistics(gain: float, offset: float, seed: int) -> None:
    a = _image(seed, (20, 24, 3))
    b = _gain(a, gain, offset)
    out = normalize_colours([a, b], reference=0)[1]
    mean, std = colour_statistics(out)
    ref_mean, ref_std = colour_statistics(a)
    np.testing.assert_allclose(mean, ref_mean, atol=0.6)
    np.testing.assert_allclose(std, ref_std, rtol=0.05)


def test_errors() -> None:
    a = _image(0)
    with pytest.raises(ValidationError, match="empty"):
        normalize_colours([])
    with pytest.raises(ValidationError, match="mixes grey and colour"):
        normalize_colours([a, a[:, :, 0]])
    with pytest.raises(ValidationError, match="reference"):
        normalize_colours([a, a], reference=2)
    with pytest.raises(ValidationError, match="method"):
        normalize_colours([a, a], method="retinex")
    with pytest.raises(ValidationError, match=r"masks\[1\]` is empty"):
        normalize_colours([a, a], masks=[np.ones((40, 50), bool), np.zeros((40, 50), bool)])
    with pytest.raises(ValidationError, match="shape"):
        normalize_colours([a, a], masks=[np.ones((4, 5), bool)] * 2)
    with pytest.raises(ValidationError, match="2 masks for 3 images"):
        normalize_colours([a, a, a], masks=[np.ones((40, 50), bool)] * 2)
    flat = np.full_like(a, 80)
    with pytest.raises(ValidationError, match="constant"):
        normalize_colours([a, flat], reference=0)
    with pytest.raises(ValidationError, match="constant or saturated"):
        normalize_colours([a, np.full_like(a, 255)], reference=0, method="quantile")
    with pytest.raises(ValidationError, match="uint8"):
        normalize_colours([a.astype(np.float32)])
