"""Colour bars, the categorical label palette and label legends."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.report.images import colormap_table
from meshwright.report.legend import (
    PALETTE,
    UNASSIGNED_COLOR,
    Categories,
    ColorBar,
    attach_panel,
    categories_of,
    category_colors,
    draw_legend,
    is_categorical,
    panel_width,
    tick_texts,
)
from tests.report.conftest import color_bar_column, has_text_right_of


def test_palette_gives_distinct_neighbours_and_grey_for_unassigned() -> None:
    colours = category_colors(np.arange(-1, 60))
    assert tuple(colours[0]) == UNASSIGNED_COLOR
    labelled = colours[1:].astype(int)
    assert len({tuple(c) for c in labelled}) == 60  # 60 different colours
    steps = np.abs(np.diff(labelled, axis=0)).sum(axis=1)
    assert steps.min() > 60  # neighbouring labels clearly differ
    # no palette colour is a grey that could be read as "unassigned"
    assert (labelled.max(axis=1) - labelled.min(axis=1)).min() > 25
    assert np.array_equal(category_colors([60, 61]), category_colors([0, 1]))  # cycles
    assert np.array_equal(category_colors(np.array([3.0, -1.0])), category_colors([3, -1]))
    assert np.array_equal(PALETTE[:3], [[31, 119, 180], [255, 127, 14], [44, 160, 44]])


@pytest.mark.parametrize(
    ("name", "values", "expected"),
    [
        ("segment", np.arange(500) % 300, True),  # many segments, still labels
        ("cluster_id", np.array([0, 1, 1, 2]), True),
        ("source", np.array([0, 0, 1], np.int32), True),
        ("scan", np.array([0.0, 1.0, 2.0]), True),  # integer-valued floats named as labels
        ("return_number", np.array([1, 2, 3, 1, 2], np.uint8), True),  # few values
        ("inlier", np.array([True, False]), True),
        ("pixel_index", np.arange(1000), False),  # an index, many values
        ("error", np.array([0.0, 1.0, 2.0]), False),  # floats named as a quantity
        ("segment", np.array([0.0, 0.5]), False),  # fractional values are no labels
        ("intensity", np.arange(300, dtype=np.uint16), False),
    ],
)
def test_labels_are_told_from_quantities(name: str, values: np.ndarray, expected: bool) -> None:
    assert is_categorical(name, values) is expected


def test_category_legend_lists_the_most_frequent_labels_then_counts_the_rest() -> None:
    values = np.concatenate([np.full(100 - k, k) for k in range(20)] + [np.full(50, -1)])
    legend = categories_of(values, "segment")
    # 21 labels: the 10 most frequent (0..9) and the unassigned (-1, rarest) listed, with a
    # line for the 10 others: 12 lines
    assert legend.labels == (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, -1) and legend.hidden == 10
    top = categories_of(values[values >= 0], "segment")  # no unassigned: 11 labels listed
    assert top.labels == (*range(11),) and top.hidden == 9
    assert np.array_equal(legend.colors, category_colors(np.array(legend.labels)))
    few = categories_of(np.array([2, 0, 2, -1, -3]), "scan")  # negatives are one entry
    assert few.labels == (0, 2, -1) and few.hidden == 0


def test_tick_texts_share_their_decimals() -> None:
    # the fewest decimals that write each value to 0.5 % of the range
    assert tick_texts(0.8, 3.033) == ["0.80", "1.92", "3.03"]
    assert tick_texts(801.0, 3033.0) == ["801", "1917", "3033"]
    assert tick_texts(5.0, 14.0) == ["5.0", "9.5", "14.0"]
    assert tick_texts(-0.00068, 0.00088) == ["-0.00068", "0.00010", "0.00088"]
    assert tick_texts(-1.0, 1.0) == ["-1", "0", "1"]  # no "-0"
    assert tick_texts(5.0, 5.0, 1) == ["5"]
    assert tick_texts(0.0, 0.0) == ["0", "0", "0"]


def test_color_bar_panel_shows_the_gradient_high_at_the_top_with_numbers() -> None:
    bar = ColorBar(colormap_table("viridis"), 0.0, 64.0, "disparity (px)")
    panel = draw_legend(bar, 300)
    assert panel.shape == (300, panel_width(bar, 300), 3) and panel.dtype == np.uint8
    found = color_bar_column(panel, colormap_table("viridis"), start=0)
    assert found is not None
    col, top, bottom = found
    assert bottom - top > 0.7 * 300 and has_text_right_of(panel, col, top, bottom)
    # a short panel writes the unit after each number instead of a title
    short = draw_legend(bar, 48)
    assert color_bar_column(short, colormap_table("viridis"), start=0) is not None
    assert panel_width(bar, 48) > panel_width(ColorBar(bar.table, 0, 64, "disparity"), 48)
    with pytest.raises(ValidationError, match="16 pixels"):
        draw_legend(bar, 10)
    # clamped ends are written "< low" / "> high": wider labels, another panel
    clamped = ColorBar(bar.table, 0.0, 64.0, "disparity (px)", below=True, above=True)
    assert panel_width(clamped, 300, max_width=0) > panel_width(bar, 300, max_width=0)


def test_category_panel_has_one_swatch_per_listed_label() -> None:
    legend = categories_of(np.array([0, 1, 2, 3, -1]), "segment")
    panel = draw_legend(legend, 200)
    present = {tuple(c) for c in panel.reshape(-1, 3)}
    for colour in category_colors(np.array([0, 1, 2, 3, -1])):
        assert tuple(colour) in present
    assert tuple(category_colors([4])[0]) not in present
    many = Categories(tuple(range(12)), category_colors(np.arange(12)), "cluster", hidden=30)
    short = draw_legend(many, 120)  # room for fewer rows: the rest is counted
    shown = [tuple(c) in {tuple(p) for p in short.reshape(-1, 3)} for c in many.colors]
    assert 2 <= sum(shown) < 12 and all(shown[: sum(shown)])


def test_attach_panel_keeps_the_picture_and_makes_the_panel_background_transparent() -> None:
    image = np.zeros((100, 50, 4), np.uint8)
    image[..., 3] = 255
    panel = draw_legend(ColorBar(colormap_table("turbo"), 1.0, 2.0, "depth (m)"), 100)
    joined = attach_panel(image, panel, transparent=True)
    assert joined.shape == (100, 50 + panel.shape[1], 4)
    assert np.array_equal(joined[:, :50], image)
    assert joined[0, -1, 3] == 0 and joined[50, 50 + 8, 3] == 255  # corner clear, bar opaque
    with pytest.raises(ValidationError, match="height"):
        attach_panel(image[:90], panel)
