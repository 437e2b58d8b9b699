"""Colormaps, depth/disparity pictures and image saving."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from meshwright.core.errors import UnsupportedFormatError, ValidationError
from meshwright.report.images import (
    COLORMAPS,
    INVALID_COLOR,
    MIN_BAR_HEIGHT,
    apply_colormap,
    colormap_table,
    render_depth_colormap,
    render_disparity,
    render_map_picture,
    save_image,
)
from tests.report.conftest import color_bar_column, has_text_right_of


@pytest.mark.parametrize("name", COLORMAPS)
def test_every_colormap_is_a_256_entry_table_and_reverses(name: str) -> None:
    table = colormap_table(name)
    assert table.shape == (256, 3) and table.dtype == np.uint8
    assert np.array_equal(colormap_table(name + "_r"), table[::-1])
    assert not table.flags.writeable


def test_known_colormap_ends() -> None:
    viridis = colormap_table("viridis")
    assert np.abs(viridis[0].astype(int) - [68, 1, 84]).max() <= 2  # dark purple
    assert np.abs(viridis[255].astype(int) - [253, 231, 37]).max() <= 2  # yellow
    assert tuple(colormap_table("grey")[0]) == (0, 0, 0)
    assert tuple(colormap_table("gray")[255]) == (255, 255, 255)


def test_apply_colormap_range_clamp_and_invalid() -> None:
    values = np.array([[0.0, 5.0, 10.0], [np.nan, -3.0, 99.0]])
    rgb = apply_colormap(values, colormap="gray", value_range=(0, 10))
    assert rgb.shape == (2, 3, 3)
    assert rgb[0, :, 0].tolist() == [0, 128, 255]
    assert tuple(rgb[1, 0]) == INVALID_COLOR
    assert rgb[1, 1, 0] == 0 and rgb[1, 2, 0] == 255  # clamped
    auto = apply_colormap(np.array([2.0, 4.0]), colormap="gray")
    assert auto[:, 0].tolist() == [0, 255]
    flat = apply_colormap(np.array([3.0, 3.0]), colormap="gray")
    assert flat[:, 0].tolist() == [128, 128]


def test_colormap_errors_name_the_option() -> None:
    with pytest.raises(ValidationError, match="unknown `colormap` 'rainbow'"):
        apply_colormap(np.zeros(3), colormap="rainbow")
    with pytest.raises(ValidationError, match="`value_range`"):
        apply_colormap(np.zeros(3), value_range=(5, 1))
    with pytest.raises(ValidationError, match="`value_range`"):
        apply_colormap(np.zeros(3), value_range="ab")  # type: ignore[arg-type]


def test_depth_colormap_marks_invalid_and_puts_a_colour_bar_at_the_right() -> None:
    depth = np.tile(np.linspace(0.5, 2.0, 120), (80, 1))
    depth[:10, :10] = 0.0
    depth[-10:, -10:] = np.nan
    image = render_depth_colormap(depth, unit="m")
    assert image.shape[0] == 80 and image.shape[1] > 120 and image.dtype == np.uint8
    assert tuple(image[5, 5]) == INVALID_COLOR and tuple(image[75, 115]) == INVALID_COLOR
    # turbo_r: near (small depth) red-ish, far blue-ish
    near, far = image[40, 12].astype(int), image[40, 105].astype(int)
    assert near[0] > near[2] and far[2] > far[0]
    found = color_bar_column(image, colormap_table("turbo_r"))
    assert found is not None and found[0] >= 120
    assert has_text_right_of(image, *found)
    plain = render_depth_colormap(depth, legend=False)
    assert plain.shape == (80, 120, 3) and np.array_equal(plain, image[:, :120])
    other_unit = render_depth_colormap(depth, unit="mm")  # the unit is written on the bar
    assert not np.array_equal(other_unit[:, 120:], image[:, 120:])


def test_disparity_invalid_threshold_and_small_images() -> None:
    disp = np.array([[-16.0, 0.0, 5.0, 10.0]] * 4)
    image = render_disparity(disp, legend=False)
    assert tuple(image[0, 0]) == INVALID_COLOR and tuple(image[0, 1]) == INVALID_COLOR
    assert not np.array_equal(image[0, 2], image[0, 3])
    black = render_disparity(disp, legend=False, invalid_color=(0, 0, 0))
    assert tuple(black[0, 0]) == (0, 0, 0) and np.array_equal(black[:, 2:], image[:, 2:])
    with_legend = render_disparity(disp)  # 4 rows: padded to fit the bar's numbers
    assert with_legend.shape[0] == MIN_BAR_HEIGHT and with_legend.shape[1] > 4
    assert np.array_equal(with_legend[:4, :4], image)
    assert color_bar_column(with_legend, colormap_table("turbo"), start=4) is not None
    with pytest.raises(ValidationError, match="`disparity` must have shape"):
        render_disparity(np.zeros(5))
    with pytest.raises(ValidationError, match="must not be empty"):
        render_depth_colormap(np.zeros((0, 4)))


def test_map_picture_resizes_nearest_and_refuses_blank_maps() -> None:
    disp = np.full((30, 40), np.nan)
    disp[10:20, 10:30] = np.linspace(2.0, 40.0, 20)
    picture = render_map_picture(disp, kind="disparity", unit="px", size=(80, None))
    assert picture.shape[0] == 64 and picture.shape[1] > 80  # 60 rows padded to 64
    assert tuple(picture[0, 0]) == (0, 0, 0) and tuple(picture[59, 79]) == (0, 0, 0)
    plain = render_map_picture(disp, kind="disparity", legend=False, size=(80, None))
    assert plain.shape == (60, 80, 3)
    assert set(map(tuple, plain[20:40, 20:60].reshape(-1, 3))) <= set(
        map(tuple, colormap_table("turbo"))
    )  # nearest resampling: no blend with the black invalid pixels
    with pytest.raises(ValidationError, match="no pixel holds a depth"):
        render_map_picture(np.zeros((5, 5)), kind="depth", unit="mm")


@pytest.mark.parametrize("shape", [(7, 9), (7, 9, 3), (7, 9, 4)])
def test_save_image_png_round_trip_is_exact(tmp_path, shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(6)
    image = rng.integers(0, 256, shape, dtype=np.uint8)
    path = save_image(image, tmp_path / "a" / "img.png")
    with Image.open(path) as img:
        assert np.array_equal(np.asarray(img), image)
    assert sorted(p.name for p in path.parent.iterdir()) == ["img.png"]


def test_save_image_other_formats_and_errors(tmp_path) -> None:
    image = np.full((8, 8, 3), 200, np.uint8)
    with Image.open(save_image(image, tmp_path / "x.jpg")) as img:
        assert img.format == "JPEG"
    with pytest.raises(ValidationError, match="must be uint8"):
        save_image(image.astype(float), tmp_path / "f.png")
    with pytest.raises(ValidationError, match="shape"):
        save_image(np.zeros((4, 4, 2), np.uint8), tmp_path / "f.png")
    with pytest.raises(ValidationError, match="transparency"):
        save_image(np.zeros((4, 4, 4), np.uint8), tmp_path / "f.jpg")
    with pytest.raises(UnsupportedFormatError, match=r"\.gif"):
        save_image(image, tmp_path / "f.gif")
    assert not (tmp_path / "f.png").exists()
