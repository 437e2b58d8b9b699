"""report.html: content, escaping, image links, embedding, no network resources."""

from __future__ import annotations

import base64
import datetime as dt
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from meshwright import __version__
from meshwright.core.errors import ValidationError
from meshwright.report.html import write_report
from meshwright.report.images import save_image
from meshwright.report.metrics import quantity


class _Page(HTMLParser):
    """Collects tags, attributes, and whether a <script> element exists."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data: str) -> None:
        self.text.append(data)


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def _png(path: Path, value: int = 128) -> Path:
    return save_image(np.full((6, 8, 3), value, np.uint8), path)


def test_report_holds_metrics_units_images_config_and_notes(tmp_path: Path) -> None:
    out = tmp_path / "run"
    img1 = _png(out / "renders" / "iso.png")
    _png(out / "depth.png", 50)
    metrics = {
        "calibration": {"rms": quantity(0.41234, "px"), "n_images": 13},
        "icp": {"fitness": None, "converged": True, "per_pair": [0.1, 0.2]},
    }
    report = write_report(
        out,
        title="Stereo run",
        metrics=metrics,
        images=[("mesh, iso view", img1), ("depth", "depth.png")],
        config={"sgbm": {"block_size": 5}, "unit": "mm"},
        inputs={"left": "im2.png", "points": 235412, "spacing": quantity(0.5, "mm")},
        notes=["3 malformed lines skipped"],
        warnings=["baseline looks short"],
        pipeline="stereo",
        created=dt.datetime(2026, 1, 2, 3, 4, 5, tzinfo=dt.UTC),
    )
    assert report == out / "report.html"
    text = report.read_text(encoding="utf-8")
    for expected in (
        "Stereo run",
        "calibration.rms",
        "0.4123",
        ">px<",
        "calibration.n_images",
        ">13<",
        "icp.fitness",
        "n/a",
        "icp.converged",
        ">yes<",
        "[0.1, 0.2]",
        "3 malformed lines skipped",
        "baseline looks short",
        "2026-01-02T03:04:05",
        f"meshwright {__version__}",
        "stereo",
        "im2.png",
        "235,412",
        "0.5 mm",
        "&quot;block_size&quot;: 5",
        "mesh, iso view",
    ):
        assert expected in text, expected
    page = _parse(report)
    srcs = [attrs["src"] for tag, attrs in page.tags if tag == "img"]
    assert srcs == ["renders/iso.png", "depth.png"]
    for src in srcs:
        assert src is not None and (out / src).is_file()
    assert not any(tag in ("script", "link") for tag, _ in page.tags)
    assert "http://" not in text and "https://" not in text


def test_everything_is_escaped(tmp_path: Path) -> None:
    evil = "<script>alert('x')</script>"
    img = _png(tmp_path / "a.png")
    report = write_report(
        tmp_path,
        title=evil,
        metrics={evil: {"k": evil}, "q": quantity(1.0, evil)},
        images=[(evil, img)],
        config={"key": evil},
        inputs={evil: evil},
        notes=[evil],
        warnings=[evil],
        sections=[(evil, evil), ("table", {evil: 1})],
        pipeline=evil,
    )
    page = _parse(report)
    assert not any(tag == "script" for tag, _ in page.tags)
    raw = report.read_text(encoding="utf-8")
    assert "<script>" not in raw
    assert "&lt;script&gt;alert(&#x27;x&#x27;)&lt;/script&gt;" in raw
    assert raw.count("&lt;script&gt;") >= 10


def test_embedded_images_decode_to_the_file(tmp_path: Path) -> None:
    img = _png(tmp_path / "elsewhere" / "a.png", 77)
    report = write_report(
        tmp_path / "run", title="t", metrics={}, images=[("a", img)], embed_images=True
    )
    src = next(attrs["src"] for tag, attrs in _parse(report).tags if tag == "img")
    assert src is not None and src.startswith("data:image/png;base64,")
    assert base64.b64decode(src.split(",", 1)[1]) == img.read_bytes()
    assert "No metrics were recorded" in report.read_text()


def test_image_outside_folder_links_relatively_and_missing_image_warns(tmp_path: Path) -> None:
    img = _png(tmp_path / "shared" / "b.png")
    report = write_report(
        tmp_path / "run",
        title="t",
        metrics={"a": 1},
        images=[("b", img), ("gone", tmp_path / "run" / "gone.png")],
    )
    srcs = [attrs["src"] for tag, attrs in _parse(report).tags if tag == "img"]
    assert srcs == ["../shared/b.png"]
    assert (report.parent / "../shared/b.png").is_file()
    text = report.read_text()
    assert "image &#x27;gone&#x27; is missing" in text


def test_sections_and_bad_arguments(tmp_path: Path) -> None:
    report = write_report(
        tmp_path,
        title="t",
        metrics={},
        sections=[
            ("Method", "First paragraph.\n\nSecond."),
            ("Accuracy", {"sphere": {"radius": quantity(50.02, "mm")}}),
        ],
    )
    text = report.read_text()
    assert "<p>First paragraph.</p>" in text and "<p>Second.</p>" in text
    assert "sphere.radius" in text and "50.02" in text
    with pytest.raises(ValidationError, match="text or a mapping"):
        write_report(tmp_path, title="t", metrics={}, sections=[("x", 5)])  # type: ignore[list-item]
    with pytest.raises(ValidationError, match=r"\(caption, path\) pairs"):
        write_report(tmp_path, title="t", metrics={}, images=["a.png"])  # type: ignore[list-item]
