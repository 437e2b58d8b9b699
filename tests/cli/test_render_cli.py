"""``meshwright render`` and ``info`` as a user meets them: colour bars and label legends,
disparity PFM and depth PNG pictures, the up axis in the log, blank pictures refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import save
from meshwright.io.depth import write_depth_image
from meshwright.io.pfm import write_disparity_pfm
from meshwright.report.images import colormap_table
from meshwright.report.legend import UNASSIGNED_COLOR, category_colors
from tests.cli.runner import run
from tests.report.conftest import color_bar_column, has_text_right_of


def _png(path: Path) -> np.ndarray:
    with Image.open(path) as img:
        return np.asarray(img.convert("RGB"))


@pytest.fixture()
def disparity_pfm(tmp_path: Path) -> Path:
    disp = np.tile(np.linspace(4.0, 60.0, 96, dtype=np.float32), (72, 1))
    disp[:8, :8] = np.nan  # no disparity (+inf in the file)
    disp[-6:, -6:] = 0.0  # Middlebury's "unknown"
    path = tmp_path / "disp.pfm"
    write_disparity_pfm(path, disp)
    return path


@pytest.fixture()
def depth_png(tmp_path: Path) -> Path:
    depth = np.tile(np.linspace(0.6, 3.0, 128), (96, 1))  # metres
    depth[40:50, 60:70] = 0.0  # no measurement
    path = tmp_path / "depth.png"
    write_depth_image(depth, path, depth_scale=1000.0)  # uint16 millimetres
    return path


def test_disparity_pfm_renders_with_black_invalid_pixels_and_a_px_bar(
    capsys: pytest.CaptureFixture[str], disparity_pfm: Path, tmp_path: Path
) -> None:
    out = tmp_path / "disp.png"
    code, _, err = run(capsys, "render", disparity_pfm, out)
    assert code == 0, err
    image = _png(out)
    assert image.shape[0] == 72 and image.shape[1] > 96  # the map's own size + the bar
    assert tuple(image[2, 2]) == (0, 0, 0) and tuple(image[70, 94]) == (0, 0, 0)
    table = colormap_table("turbo")
    assert tuple(image[36, 0]) == tuple(table[0]) and tuple(image[36, 95]) == tuple(table[255])
    found = color_bar_column(image, table, start=96)
    assert found is not None and has_text_right_of(image, *found)
    code, _, err = run(capsys, "render", disparity_pfm, tmp_path / "big.png", "--width", "192")
    assert code == 0 and _png(tmp_path / "big.png").shape[0] == 144  # aspect kept
    code, _, err = run(capsys, "render", disparity_pfm, tmp_path / "n.png", "--no-legend")
    assert code == 0 and _png(tmp_path / "n.png").shape == (72, 96, 3)


def test_depth_png_renders_in_millimetres_and_depth_scale_changes_the_numbers(
    capsys: pytest.CaptureFixture[str], depth_png: Path, tmp_path: Path
) -> None:
    mm = tmp_path / "mm.png"
    code, _, err = run(capsys, "render", depth_png, mm, "--depth-scale", "1000")
    assert code == 0, err
    image = _png(mm)
    assert image.shape[0] == 96 and image.shape[1] > 128
    assert tuple(image[45, 65]) == (0, 0, 0)  # no measurement: black
    table = colormap_table("turbo_r")
    assert tuple(image[10, 0]) == tuple(table[0])  # near: red end
    found = color_bar_column(image, table, start=128)
    assert found is not None and has_text_right_of(image, *found)
    # the same file at TUM's scale: same colours, other numbers on the bar
    tum = tmp_path / "tum.png"
    code, _, err = run(capsys, "render", depth_png, tum, "--depth-scale", "5000")
    assert code == 0 and "5000 stored units per metre" in err
    other = _png(tum)
    assert np.array_equal(other[:, :128], image[:, :128])
    assert not np.array_equal(other[:, 128:], image[:, 128:])
    code, _, err = run(capsys, "render", depth_png, tmp_path / "x.png", "--depth-unit", "ft")
    assert code == 2 and "`--depth-unit` must be mm, cm, m or in" in err


def test_maps_that_cannot_be_drawn_are_refused_and_nothing_is_written(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    colour = tmp_path / "photo.png"
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(colour)
    out = tmp_path / "out.png"
    code, _, err = run(capsys, "render", colour, out)
    assert code == 2 and "not a disparity map" in err and not out.exists()
    empty = tmp_path / "empty.png"
    write_depth_image(np.zeros((10, 10)), empty)
    code, _, err = run(capsys, "render", empty, out)
    assert code == 2 and "no pixel holds a depth" in err and str(empty) in err
    assert not out.exists()


def test_info_on_disparity_and_depth_images(
    capsys: pytest.CaptureFixture[str], disparity_pfm: Path, depth_png: Path
) -> None:
    code, out, err = run(capsys, "info", disparity_pfm, "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["type"] == "disparity map" and summary["unit"] == "px"
    assert summary["range"][1] == pytest.approx(60.0)
    code, out, err = run(capsys, "info", depth_png, "--json", "--depth-scale", "5000")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["type"] == "depth image"
    assert summary["range"] == pytest.approx([0.6 / 5, 3.0 / 5], abs=1e-3)  # metres at 5000


def test_height_render_of_a_cloud_has_a_bar_in_the_cloud_unit(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 100, (2, 8000))
    cloud = PointCloud(np.column_stack([x, y, 5 * np.sin(x / 15)]), unit="m")
    src = tmp_path / "terrain.ply"
    save(cloud, src)
    out = tmp_path / "terrain.png"
    code, _, err = run(capsys, "render", src, out, "--width", "400", "--height", "300", "-v")
    assert code == 0, err
    assert "debug: up axis +z (chosen automatically: flat data (a terrain, a relief)" in err
    image = _png(out)
    assert image.shape == (300, 400, 3)
    found = color_bar_column(image, colormap_table("viridis"))
    assert found is not None and has_text_right_of(image, *found)


def test_segment_labels_render_with_the_palette_and_a_legend(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    x, y = np.meshgrid(np.linspace(0, 9, 60), np.linspace(0, 6, 40))
    segment = (x.ravel() // 3).astype(np.int64)
    segment[y.ravel() > 5] = -1
    cloud = PointCloud(np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)]))
    src = tmp_path / "segments.ply"
    save(cloud.with_attribute("segment", segment), src)
    out = tmp_path / "segments.png"
    code, _, err = run(capsys, "render", src, out, "--color-by", "segment", "--view", "top",
                       "--width", "400", "--height", "300")  # fmt: skip
    assert code == 0, err
    image = _png(out)
    panel = {tuple(p) for p in image[:, 330:].reshape(-1, 3)}
    for colour in category_colors(np.arange(3)):
        assert tuple(colour) in panel
    assert UNASSIGNED_COLOR in panel
    assert color_bar_column(image, colormap_table("viridis")) is None


def test_zero_area_mesh_and_empty_cloud_are_refused_naming_the_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    v = np.array([[0.0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 3]])
    src = tmp_path / "flat.ply"
    save(Mesh(v, np.array([[0, 1, 2], [1, 2, 3]])), src)
    out = tmp_path / "flat.png"
    code, _, err = run(capsys, "render", src, out)
    assert code == 2 and not out.exists()
    assert err.strip() == (
        f"error: {src}: nothing to render: all 2 faces of the mesh have zero area "
        "(degenerate triangles)"
    )
    empty = tmp_path / "empty.xyz"
    empty.write_text("# nothing here\n")
    code, _, err = run(capsys, "render", empty, out)
    assert code == 2 and not out.exists() and "error:" in err and "empty.xyz" in err
