"""Colour bars and category legends beside colour-mapped pictures, and the label palette.

Every picture whose colours stand for numbers (height, a scalar attribute, deviation,
disparity, depth) gets a :class:`ColorBar` panel at its right: the colormap as a vertical
gradient (high values at the top), the low, middle and high values written beside it, and a
title naming the quantity and its unit (``height (mm)``, ``disparity (px)``). Pictures of
integer labels (segments, clusters, scans, sources) use the categorical palette
(:func:`category_colors`: the tab10 and tab20 colours without their greys, then further
well-separated hues; label ``k`` always gets colour ``k`` so neighbouring labels differ and
one label keeps its colour across pictures; negative labels, "unassigned", are grey) and get a
:class:`Categories` legend: a swatch and the label for up to 12 labels (the most frequent),
then ``+N more``.

Text is Pillow's built-in font (``ImageFont.load_default(size=...)``, FreeType, no font files
needed). Hand-written: the panel layout (a few rectangles and text lines; no plotting library
needed for it).
"""

from __future__ import annotations

import colorsys
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from meshwright.core.errors import ValidationError

__all__ = [
    "LABEL_NAMES",
    "UNASSIGNED_COLOR",
    "Categories",
    "ColorBar",
    "Legend",
    "attach_panel",
    "categories_of",
    "category_colors",
    "draw_legend",
    "font_size_for",
    "is_categorical",
    "tick_texts",
    "title_of",
]

#: Colour of negative ("unassigned", "noise") labels.
UNASSIGNED_COLOR = (150, 150, 150)
#: At most this many labels are listed in a legend; the rest are counted as ``+N more``.
MAX_LEGEND_ENTRIES = 12
#: Integer attributes with these names (or containing them) are labels, not quantities.
LABEL_NAMES = (
    "segment",
    "label",
    "cluster",
    "class",
    "category",
    "instance",
    "component",
    "region",
    "part",
    "pair",
    "scan",
    "source",
    "group",
    "object",
    "track",
)
_FEW_VALUES = 12  # integer attributes with at most this many distinct values are labels too

# tab10 then tab20's light shades, without the two greys (grey means "unassigned" here)
_BASE_PALETTE = [
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207),
    (174, 199, 232), (255, 187, 120), (152, 223, 138), (255, 152, 150), (197, 176, 213),
    (196, 156, 148), (247, 182, 210), (219, 219, 141), (158, 218, 229),
]  # fmt: skip


def _palette(size: int = 60) -> np.ndarray:
    colours = list(_BASE_PALETTE)
    i = 0
    while len(colours) < size:  # golden-angle hues, alternating saturation and brightness
        hue = (0.07 + i * 0.618034) % 1.0
        sat = (0.85, 0.55, 0.7)[i % 3]
        val = (0.75, 0.95, 0.6)[(i // 3) % 3]
        r, g, b = (round(255 * c) for c in colorsys.hsv_to_rgb(hue, sat, val))
        colours.append((r, g, b))
        i += 1
    table = np.array(colours, dtype=np.uint8)
    table.flags.writeable = False
    return table


PALETTE = _palette()


def category_colors(labels: Any) -> np.ndarray:
    """(..., 3) uint8 RGB of integer ``labels``: label k -> palette colour k (cycling after
    60), negative labels -> :data:`UNASSIGNED_COLOR`."""
    arr = np.asarray(labels)
    lab = np.round(arr).astype(np.int64) if arr.dtype.kind == "f" else arr.astype(np.int64)
    out = PALETTE[np.mod(lab, len(PALETTE))]
    out[lab < 0] = UNASSIGNED_COLOR
    return out


def _label_like(name: str) -> bool:
    words = re.split(r"[^a-z]+", name.lower())
    return any(w.rstrip("s") in LABEL_NAMES or w in LABEL_NAMES for w in words if w)


def is_categorical(name: str, values: Any) -> bool:
    """Whether an attribute holds labels: integer (or integer-valued float) values with a
    label-like name (``segment``, ``cluster_id``, ``source``, ``scan``, ...), or integers with
    at most 12 distinct values. Integers named like indices (``pixel_index``) with more values
    are quantities."""
    arr = np.asarray(values)
    if arr.ndim != 1 or arr.size == 0:
        return False
    if arr.dtype.kind == "b":
        return True
    if arr.dtype.kind == "f":
        finite = arr[np.isfinite(arr)]
        if finite.size == 0 or not np.all(finite == np.round(finite)):
            return False
        return _label_like(name)
    if arr.dtype.kind not in "iu":
        return False
    return _label_like(name) or np.unique(arr).size <= _FEW_VALUES


@dataclass(frozen=True)
class ColorBar:
    """A continuous colour scale.

    Attributes:
        table: (256, 3) uint8 RGB colormap, low to high.
        low, high: the values at the ends of the scale, in the unit of ``title``.
        title: what the colours show, with the unit (``"height (mm)"``).
        below, above: whether values beyond ``low`` / ``high`` exist and share the end
            colour (the number is then written ``< low`` / ``> high``).
    """

    table: np.ndarray
    low: float
    high: float
    title: str
    below: bool = False
    above: bool = False


@dataclass(frozen=True)
class Categories:
    """A label legend.

    Attributes:
        labels: the labels listed, ascending (negative = unassigned).
        colors: (k, 3) uint8 RGB of each listed label.
        title: what the labels are (the attribute's name).
        hidden: number of further labels not listed (``+N more``).
    """

    labels: tuple[int, ...]
    colors: np.ndarray
    title: str
    hidden: int = 0


Legend = ColorBar | Categories


def categories_of(values: Any, title: str, *, max_entries: int = MAX_LEGEND_ENTRIES) -> Categories:
    """The legend of integer labels ``values`` (n,): every label if at most ``max_entries``,
    else the most frequent ones and a count of the others. Negative labels (unassigned, all
    grey) are one entry, ``-1``, always listed (last)."""
    arr = np.asarray(values)
    lab = np.round(arr[np.isfinite(arr)]) if arr.dtype.kind == "f" else arr
    lab = np.maximum(lab.astype(np.int64), -1)
    labels, counts = np.unique(lab, return_counts=True)
    hidden = 0
    if len(labels) > max_entries:
        unassigned = labels < 0
        room = max_entries - 1 - int(unassigned.any())  # one line says "+N more"
        order = np.argsort(-np.where(unassigned, -1, counts), kind="stable")
        keep = np.concatenate([np.flatnonzero(unassigned), order[:room]])
        hidden = len(labels) - len(keep)
        labels = labels[np.unique(keep)]
    ordered = sorted(labels.tolist(), key=lambda v: (v < 0, v))  # unassigned last
    return Categories(tuple(ordered), category_colors(np.array(ordered)), title, hidden)


def title_of(name: str, unit: str | None) -> str:
    """``"height"`` + ``"mm"`` -> ``"height (mm)"``; without a unit just the name."""
    return f"{name} ({unit})" if unit else name


def tick_texts(low: float, high: float, count: int = 3) -> list[str]:
    """Labels of ``count`` evenly spaced values from ``low`` to ``high``, all with the same
    number of decimals: the fewest that write each value to 0.5 % of the range.

    Example:
        >>> tick_texts(0.0, 64.0), tick_texts(0.0123, 0.0456), tick_texts(-2.5, 2.5)
        (['0', '32', '64'], ['0.0123', '0.0290', '0.0456'], ['-2.5', '0.0', '2.5'])
        >>> tick_texts(-0.00068, 0.00088), tick_texts(2e6, 3e6)
        (['-0.00068', '0.00010', '0.00088'], ['2e+06', '2.5e+06', '3e+06'])
    """
    values = np.linspace(low, high, count) if count > 1 else np.array([low])
    mag = max(abs(low), abs(high))
    span = high - low
    if mag == 0:
        return ["0"] * len(values)
    if mag >= 1e6:
        return [f"{v:.3g}" for v in values]
    tolerance = 0.005 * span if span > 0 else 0.0005 * mag  # 0.5 % of the range
    decimals = next(
        (d for d in range(8) if np.max(np.abs(np.round(values, d) - values)) <= tolerance), None
    )
    if decimals is None:
        return [f"{v:.3g}" for v in values]
    texts = [f"{v:.{decimals}f}" for v in values]
    return [t[1:] if t.startswith("-") and not t.strip("-0.") else t for t in texts]  # no -0


# -- drawing ----------------------------------------------------------------------------------
@lru_cache(maxsize=16)
def _font(size: int) -> Any:
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, ImportError, OSError):  # pragma: no cover - Pillow without FreeType
        return ImageFont.load_default()


def font_size_for(height: int) -> int:
    """Text height in pixels for a picture ``height`` pixels tall (10..22)."""
    return int(min(22, max(10, round(height / 38))))


def _text_width(text: str, size: int) -> int:
    left, _, right, _ = _font(size).getbbox(text)
    return math.ceil(right - left)


def _fit(text: str, width: int, size: int) -> str:
    """``text``, shortened with an ellipsis to at most ``width`` pixels."""
    if _text_width(text, size) <= width:
        return text
    while len(text) > 1 and _text_width(text + "…", size) > width:
        text = text[:-1]
    return text + "…"


def _split_title(title: str) -> tuple[str, str]:
    """``"height (mm)"`` -> ``("height", "(mm)")``; ``("segment", "")`` without a unit."""
    if title.endswith(")") and " (" in title:
        name, unit = title.rsplit(" (", 1)
        return name, "(" + unit
    return title, ""


def _title_texts(title: str, width: int, size: int, lines: int) -> list[str]:
    """The title in at most ``lines`` lines of ``width`` pixels; only the name is shortened,
    the unit is always written whole."""
    if lines <= 0:
        return []
    if _text_width(title, size) <= width:
        return [title]
    name, unit = _split_title(title)
    if not unit:
        return [_fit(title, width, size)]
    if lines >= 2:
        return [_fit(name, width, size), unit]
    return [_fit(name, width - _text_width(" " + unit, size), size) + " " + unit]


def _title_min_width(title: str, size: int, lines: int) -> int:
    """Narrowest title :func:`_title_texts` can write without cutting the unit."""
    name, unit = _split_title(title)
    if lines <= 0 or not unit:
        return 0
    return _text_width(unit if lines >= 2 else name[:1] + "… " + unit, size)


def _ink(background: Sequence[int]) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """(text colour, outline colour) readable on ``background``."""
    luma = 0.299 * background[0] + 0.587 * background[1] + 0.114 * background[2]
    return ((35, 35, 35), (90, 90, 90)) if luma >= 128 else ((235, 235, 235), (170, 170, 170))


def _draw_text(draw: ImageDraw.ImageDraw, x: float, y_mid: float, text: str, size: int,
               fill: tuple[int, int, int]) -> None:  # fmt: skip
    font = _font(size)
    _, top, _, bottom = font.getbbox("0")  # digit height centres numbers on their tick
    draw.text((x, y_mid - (top + bottom) / 2.0), text, font=font, fill=fill)


def _layout(legend: Legend, height: int, size: int) -> dict[str, Any]:
    """Sizes of the panel's parts. A picture too short for a title line above the bar gets
    the unit written after each number instead; one too short for three numbers gets two."""
    pad = max(3, size // 2)
    line = round(size * 1.25)
    room = height - 2 * pad - line  # bar span without a title
    title_lines = 2 if room - 2 * line >= 3 * line else 1 if room - line >= 3 * line else 0
    lay: dict[str, Any] = {"pad": pad, "line": line, "title_lines": title_lines}
    if isinstance(legend, ColorBar):
        span = room - title_lines * line
        count = 3 if span >= 3 * line else 2
        if legend.high > legend.low:
            ticks = tick_texts(legend.low, legend.high, count)
        else:
            ticks = tick_texts(legend.low, legend.low, 1)
        if len(ticks) > 1 and legend.above:
            ticks[-1] = "> " + ticks[-1]
        if len(ticks) > 1 and legend.below:
            ticks[0] = "< " + ticks[0]
        if not title_lines and " (" in legend.title:  # the unit goes with the numbers
            unit = legend.title.rsplit(" (", 1)[1].rstrip(")")
            ticks = [f"{t} {unit}" for t in ticks]
        bar = max(8, size)
        tick = max(3, size // 3)
        label_x = pad + bar + tick + 3
        need = label_x + max(_text_width(t, size) for t in ticks) + pad
        lay.update(ticks=ticks, bar=bar, tick=tick, label_x=label_x, need=need)
        return lay
    texts = [_label_text(v) for v in legend.labels]
    if legend.hidden:
        texts.append(f"+{legend.hidden} more")
    lay.update(texts=texts, need=pad + size + 4 + max(_text_width(t, size) for t in texts) + pad)
    return lay


def _label_text(label: int) -> str:
    return f"{label} (none)" if label < 0 else str(label)


def panel_width(legend: Legend, height: int, *, max_width: int | None = None) -> int:
    """Width in pixels of the panel :func:`draw_legend` draws for a picture ``height`` tall:
    what the numbers or labels need, widened for the title up to ``max_width``."""
    size = font_size_for(height)
    lay = _layout(legend, height, size)
    lines = lay["title_lines"]
    if not lines:
        return int(lay["need"])
    pad = lay["pad"]
    need = max(lay["need"], _title_min_width(legend.title, size, lines) + 2 * pad)
    title = _text_width(legend.title, size) + 2 * pad
    cap = need if max_width is None else max(need, int(max_width))
    return int(max(need, min(title, cap)))


def draw_legend(
    legend: Legend,
    height: int,
    *,
    width: int | None = None,
    background: Sequence[int] = (255, 255, 255),
) -> np.ndarray:
    """Draw ``legend`` as a (height, width, 3) uint8 panel to put beside a picture.

    Args:
        legend: a :class:`ColorBar` (vertical gradient, high at the top, low / middle / high
            values beside it, the title above) or :class:`Categories` (title, then a swatch
            and label per line).
        height: picture height in pixels (>= 16).
        width: panel width; default :func:`panel_width`.
        background: RGB 0..255 of the panel (the picture's background).
    """
    if height < 16:
        raise ValidationError(f"a legend needs a picture at least 16 pixels tall, got {height}")
    size = font_size_for(height)
    lay = _layout(legend, height, size)
    w = int(width) if width is not None else panel_width(legend, height)
    pad, line = lay["pad"], lay["line"]
    bg = tuple(int(c) for c in background)
    text_rgb, outline = _ink(bg)
    panel = np.empty((height, w, 3), dtype=np.uint8)
    panel[:] = np.asarray(bg, dtype=np.uint8)
    titles = _title_texts(legend.title, w - 2 * pad, size, lay["title_lines"])
    top = pad + line * len(titles) + (pad // 2 if titles else 0)
    if isinstance(legend, ColorBar):
        y0, y1 = top + line // 2, height - pad - line // 2
        x0, x1 = pad, pad + lay["bar"]
        ramp = np.linspace(255, 0, y1 - y0).round().astype(np.intp)  # high at the top
        panel[y0:y1, x0:x1] = legend.table[ramp][:, None, :]
        panel[y0 - 1, x0 - 1 : x1 + 1] = panel[y1, x0 - 1 : x1 + 1] = outline
        panel[y0 - 1 : y1 + 1, x0 - 1] = panel[y0 - 1 : y1 + 1, x1] = outline
        image = Image.fromarray(panel)
        draw = ImageDraw.Draw(image)
        ticks = lay["ticks"]
        ends = [float(y1 - 1), float(y0)]
        rows = {1: [(y0 + y1 - 1) / 2.0], 2: ends, 3: [ends[0], (y0 + y1 - 1) / 2.0, ends[1]]}
        for text, y in zip(ticks, rows[len(ticks)], strict=True):
            yi = round(y)
            draw.line([(x1, yi), (x1 + lay["tick"], yi)], fill=outline, width=1)
            _draw_text(draw, lay["label_x"], y, text, size, text_rgb)
    else:
        image = Image.fromarray(panel)
        draw = ImageDraw.Draw(image)
        texts: list[str] = lay["texts"]
        row = round(line * 1.1)
        fit = max(1, (height - top - pad) // row)
        shown = list(zip(legend.labels, texts, strict=False))
        more = legend.hidden
        if len(shown) + (1 if more else 0) > fit:  # list what fits, count the rest
            more += len(shown) - (fit - 1)
            shown = shown[: max(fit - 1, 0)]
        y = top + row / 2.0
        for (_, text), colour in zip(shown, legend.colors, strict=False):
            s0 = round(y - size / 2.0)
            draw.rectangle(
                [pad, s0, pad + size - 1, s0 + size - 1],
                fill=tuple(int(c) for c in colour),
                outline=outline,
            )
            _draw_text(draw, pad + size + 4, y, text, size, text_rgb)
            y += row
        if more:
            _draw_text(draw, pad, y, f"+{more} more", size, text_rgb)
    for k, title in enumerate(titles):
        _draw_text(draw, pad, pad + line * (k + 0.5), title, size, text_rgb)
    return np.asarray(image, dtype=np.uint8).copy()


def attach_panel(image: np.ndarray, panel: np.ndarray, *, transparent: bool = False) -> np.ndarray:
    """``image`` (h, w, 3|4) uint8 with ``panel`` (h, pw, 3) uint8 joined at its right.

    With an RGBA ``image`` and ``transparent``, the panel's background (its corner colour)
    becomes transparent and its bar, swatches and text stay opaque.
    """
    if image.shape[0] != panel.shape[0]:
        raise ValidationError(
            f"legend panel height {panel.shape[0]} differs from the picture's {image.shape[0]}"
        )
    if image.ndim == 3 and image.shape[2] == 4:
        alpha = np.full(panel.shape[:2], 255, dtype=np.uint8)
        if transparent:
            alpha[np.all(panel == panel[0, -1], axis=2)] = 0
        panel = np.concatenate([panel, alpha[..., None]], axis=2)
    elif image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    return np.concatenate([image, panel], axis=1)
