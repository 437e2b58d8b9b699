"""SGBM resource guards: the memory estimate from the options, refusals before any matching."""

from __future__ import annotations

import pytest

from meshwright.core.errors import ResourceError, ValidationError
from meshwright.core.resources import set_memory_budget
from meshwright.stereo.refine import stereo_disparity
from meshwright.stereo.sgm import (
    SgmParams,
    check_sgbm_resources,
    compute_disparity,
    derive_sgm_params,
    sgbm_memory,
)
from tests.stereo.test_sgm import planes_pair


@pytest.fixture()
def budget():  # type: ignore[no-untyped-def]
    yield set_memory_budget
    set_memory_budget(None)


def test_memory_estimate_follows_the_volume_of_each_mode() -> None:
    shape = (288, 384, 3)
    # row-wise modes: padded width x disparities (3way: per thread)
    row = sgbm_memory(shape, 256, mode="sgbm")
    assert row == 32 * (384 + 2 * 255) * 256 + 96 * 288 * 384
    four = sgbm_memory(shape, 256, mode="3way", threads=4)
    assert four == 16 * 4 * (384 + 2 * 255) * 256 + 96 * 288 * 384
    # full cost volume: height x padded width x disparities
    volume = sgbm_memory(shape, 256, mode="hh")
    assert volume == 3 * 288 * (384 + 2 * 255) * 256 + 96 * 288 * 384
    assert volume > 10 * row  # the whole image's costs instead of a few rows
    # without padding the width stays the image's
    unpadded = sgbm_memory(shape, 256, mode="hh", pad_borders=False)
    assert unpadded == 3 * 288 * 384 * 256 + 96 * 288 * 384


def test_a_max_disparity_of_the_width_or_more_is_refused() -> None:
    left, right, _, _ = planes_pair()  # 224 px wide
    with pytest.raises(ValidationError, match=r"`max_disparity` 100000 px is not below the imag"):
        derive_sgm_params(left, right, max_disparity=100_000)
    with pytest.raises(ValidationError, match="use at most 223 px"):
        stereo_disparity(left, right, max_disparity=224)
    params = SgmParams(0, 240, 3, 72, 288)
    with pytest.raises(ValidationError, match="not below the image width 224 px"):
        compute_disparity(left, right, params)


def test_settings_beyond_the_budget_are_refused_with_a_range_that_fits(budget) -> None:  # type: ignore[no-untyped-def]
    left, right, _, _ = planes_pair()
    params = derive_sgm_params(left, right, max_disparity=150, mode="hh")
    need = sgbm_memory(left.shape, params.num_disparities, mode="hh")
    budget(need // 2)
    with pytest.raises(ResourceError) as err:
        compute_disparity(left, right, params)
    text = str(err.value)
    assert "SGBM (hh) on 224x160 px images would need about" in text
    assert "or use --mode 3way" in text
    fits = int(text.split("search at most about ")[1].split(" px")[0])
    assert 16 <= fits < 150
    assert sgbm_memory(left.shape, fits + 1, mode="hh") <= need // 2
    # the same range row by row fits and runs
    row = derive_sgm_params(left, right, max_disparity=150, mode="3way")
    assert check_sgbm_resources(left.shape, row) < need // 2
    budget(1000)
    with pytest.raises(ResourceError, match="even 16 disparities do not fit"):
        check_sgbm_resources(left.shape, row, option="--max-disparity 150")
