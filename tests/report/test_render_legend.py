"""Colour bars and label legends beside renders, on both backends; blank pictures refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.report import open_run
from meshwright.report.images import colormap_table
from meshwright.report.legend import UNASSIGNED_COLOR, category_colors, draw_legend
from meshwright.report.render import BlankPictureError, _cloud_colors, _mesh_colors, render
from tests.report.conftest import color_bar_column, has_text_right_of, silhouette

W, H = 320, 240


def _sphere(unit: str | None = "mm") -> Mesh:
    ico = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    v = np.asarray(ico.vertices)
    f = np.asarray(ico.faces)
    return Mesh(
        v,
        f,
        vertex_attributes={"deviation": 0.01 * v[:, 0], "curvature": np.abs(v[:, 1])},
        face_attributes={"quality": np.linspace(0.0, 1.0, len(f))},
        unit=unit,
    )


def _cloud(unit: str | None = "m") -> PointCloud:
    rng = np.random.default_rng(2)
    pts = rng.uniform(-1.0, 1.0, (6000, 3))
    return PointCloud(pts, attributes={"error": np.abs(pts[:, 0])}, unit=unit)


CASES = [
    ("mesh", "height", None),
    ("mesh", "deviation", "turbo"),
    ("mesh", "quality", None),
    ("cloud", "height", None),
    ("cloud", "error", "inferno"),
]


@pytest.mark.parametrize(("kind", "color_by", "colormap"), CASES)
def test_every_colour_mapped_render_has_a_colour_bar_at_the_right(
    kind: str, color_by: str, colormap: str | None, backend: str
) -> None:
    obj = _sphere() if kind == "mesh" else _cloud()
    image = render(obj, width=W, height=H, color_by=color_by, colormap=colormap, backend=backend)
    assert image.shape == (H, W, 3)  # the legend is inside the asked-for size
    found = color_bar_column(image, colormap_table(colormap or "viridis"))
    assert found is not None, (kind, color_by)
    col, top, bottom = found
    assert bottom - top > 0.6 * H and has_text_right_of(image, col, top, bottom)
    # the object is drawn left of the bar, not under it
    view = silhouette(image[:, : col - 10])
    assert view.mean() > 0.15
    bare = render(
        obj,
        width=W,
        height=H,
        color_by=color_by,
        colormap=colormap,
        legend=False,
        backend=backend,
    )
    assert color_bar_column(bare, colormap_table(colormap or "viridis")) is None


def test_pictures_without_colour_mapping_get_no_legend() -> None:
    mesh = _sphere()
    grey = render(mesh, width=W, height=H, backend="software")
    cols = np.flatnonzero(silhouette(grey).any(axis=0))
    assert abs((cols.min() + cols.max()) / 2 - W / 2) < 0.05 * W  # centred: no panel
    coloured = mesh.replace(vertex_colors=np.full((mesh.n_vertices, 3), 90, np.uint8))
    assert np.array_equal(
        render(coloured, width=W, height=H, backend="software"),
        render(coloured, width=W, height=H, backend="software", legend=False),
    )


def test_colour_bar_states_the_quantity_and_its_unit() -> None:
    mesh = _sphere("mm")
    _, _, bar = _mesh_colors(mesh, "height", "+z", None, None)
    assert bar is not None and bar.title == "height (mm)"
    assert bar.low == pytest.approx(-20.0) and bar.high == pytest.approx(20.0)
    assert _mesh_colors(mesh, "deviation", "+z", None, None)[2].title == "deviation (mm)"
    assert _mesh_colors(mesh, "curvature", "+z", None, None)[2].title == "curvature"
    stated = mesh.replace(meta={"attribute_units": {"curvature": "1/mm"}})
    assert _mesh_colors(stated, "curvature", "+z", None, None)[2].title == "curvature (1/mm)"
    cloud = _cloud(None).with_attribute("disparity", np.linspace(1, 9, 6000))
    assert _cloud_colors(cloud, "height", "+z", None, None)[1].title == "height"
    assert _cloud_colors(cloud, "disparity", "+z", None, None)[1].title == "disparity (px)"
    _, ranged = _cloud_colors(cloud, "error", "+z", None, (0.0, 2.0))
    assert (ranged.low, ranged.high) == (0.0, 2.0)
    # the title is written above the bar, and with another unit the panel reads differently
    a = render(mesh, width=W, height=H, color_by="height", backend="software")
    col, top, _ = color_bar_column(a, colormap_table("viridis"))  # type: ignore[misc]
    assert np.all(a[: top - 2, col - 4 :] < 110, axis=2).sum() >= 20
    bar_mm = draw_legend(bar, H, width=90)
    bar_m = draw_legend(_mesh_colors(mesh.replace(unit="m"), "height", "+z", None, None)[2], H,
                        width=90)  # fmt: skip
    assert not np.array_equal(bar_mm, bar_m) and np.array_equal(bar_mm[top:], bar_m[top:])


def test_far_stray_values_do_not_wash_out_the_colours() -> None:
    rng = np.random.default_rng(7)
    pts = rng.uniform(0.0, 1.0, (5000, 3))
    pts[:5, 2] = 100.0  # a few reprojection outliers far above
    rgb, bar = _cloud_colors(PointCloud(pts, unit="m"), "height", "+z", None, None)
    assert bar.low == pytest.approx(0.0, abs=1e-3) and 1.4 < bar.high < 1.6
    assert bar.above and not bar.below
    # the body spans the colormap (it would be one dark colour with 0..100)
    body = np.linalg.norm(rgb[5:] - rgb[5:].mean(axis=0), axis=1)
    assert body.std() > 0.1
    assert np.allclose(rgb[:5], colormap_table("viridis")[255] / 255.0)  # the end colour
    given = _cloud_colors(PointCloud(pts), "height", "+z", None, (0.0, 100.0))[1]
    assert (given.low, given.high, given.above) == (0.0, 100.0, False)
    few = _cloud_colors(PointCloud(pts[:500]), "height", "+z", None, None)[1]
    assert few.high == pytest.approx(100.0)  # too few values to call any of them stray


def test_camera_render_keeps_its_pixels_and_adds_the_bar_at_the_right(backend: str) -> None:
    cam = Camera(200, 150, [[180, 0, 99.5], [0, 180, 74.5], [0, 0, 1]], t=[0.0, 0.0, 100.0])
    mesh = _sphere()
    image = render(mesh, camera=cam, color_by="height", backend=backend)
    bare = render(mesh, camera=cam, color_by="height", legend=False, backend=backend)
    assert bare.shape == (150, 200, 3) and image.shape[0] == 150 and image.shape[1] > 200
    assert np.array_equal(image[:, :200], bare)
    assert color_bar_column(image, colormap_table("viridis"), start=200) is not None


def test_transparent_render_keeps_the_bar_opaque() -> None:
    image = render(
        _sphere(), width=W, height=H, color_by="height", background="transparent",
        backend="software",
    )  # fmt: skip
    assert image.shape == (H, W, 4)
    col, top, bottom = color_bar_column(image, colormap_table("viridis"))  # type: ignore[misc]
    assert np.all(image[top : bottom + 1, col, 3] == 255)
    assert image[0, W - 1, 3] == 0 and image[H // 2, col + 30, 3] in (0, 255)


def test_labels_get_the_categorical_palette_grey_unassigned_and_a_legend(backend: str) -> None:
    x, y = np.meshgrid(np.linspace(0.0, 10.0, 90), np.linspace(0.0, 6.0, 60))
    pts = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    segment = (x.ravel() // 2.5).astype(np.int64)  # 0..4 in stripes along x
    segment[y.ravel() < 1.0] = -1  # a strip of unassigned points
    cloud = PointCloud(pts, attributes={"segment": segment})
    image = render(
        cloud, view="top", width=W, height=H, color_by="segment", point_size=5, backend=backend
    )
    palette = {tuple(c) for c in category_colors(np.arange(5))}
    col_panel = W - 60
    view = {tuple(p) for p in image[:, :col_panel].reshape(-1, 3)}
    assert palette <= view and UNASSIGNED_COLOR in view  # the points, in label colours
    # no continuous colour bar, but a swatch of every label (and of "none") in the panel
    assert color_bar_column(image, colormap_table("viridis")) is None
    panel = {tuple(p) for p in image[:, col_panel:].reshape(-1, 3)}
    assert palette <= panel and UNASSIGNED_COLOR in panel
    # stripes keep their colour: label k is palette colour k, left to right
    row = image[H // 2, : col_panel - 10]
    seen = [tuple(p) for p in row if tuple(p) in palette]
    order = list(dict.fromkeys(seen))
    assert order == [tuple(c) for c in category_colors(np.arange(5))]


def test_many_labels_list_eleven_then_count_the_rest() -> None:
    rng = np.random.default_rng(4)
    pts = rng.uniform(0.0, 1.0, (4000, 3))
    cluster = rng.integers(0, 30, 4000)
    image = render(
        PointCloud(pts, attributes={"cluster": cluster}),
        width=W,
        height=400,
        color_by="cluster",
        backend="software",
    )
    bare = render(
        PointCloud(pts, attributes={"cluster": cluster}),
        width=W,
        height=400,
        color_by="cluster",
        legend=False,
        backend="software",
    )
    assert not np.array_equal(image, bare)
    panel_colours = {tuple(p) for p in image[:, W - 72 :].reshape(-1, 3)}
    listed = [k for k, c in enumerate(category_colors(np.arange(30))) if tuple(c) in panel_colours]
    assert len(listed) == 11  # 11 swatches and a "+19 more" line: 12 lines


def test_forced_categorical_and_continuous_colormaps() -> None:
    cloud = _cloud().with_attribute("part", np.arange(6000) % 3)
    labels = render(cloud, width=W, height=H, color_by="part", backend="software")
    assert color_bar_column(labels, colormap_table("viridis")) is None
    as_numbers = render(
        cloud, width=W, height=H, color_by="part", colormap="viridis", backend="software"
    )
    assert color_bar_column(as_numbers, colormap_table("viridis")) is not None
    with pytest.raises(ValidationError, match="needs integer labels"):
        render(cloud, color_by="error", colormap="categorical", backend="software")
    with pytest.raises(ValidationError, match="needs integer labels"):
        render(cloud, color_by="height", colormap="categorical", backend="software")


def test_up_auto_picks_the_axis_the_data_stands_on() -> None:
    # a wide flat slab lying in x-z (y is up): auto must draw it like +y
    rng = np.random.default_rng(5)
    pts = rng.uniform([-5.0, 0.0, -5.0], [5.0, 0.5, 5.0], (5000, 3))
    cloud = PointCloud(pts)
    auto = render(cloud, up="auto", width=W, height=H, backend="software", legend=False)
    assert np.array_equal(auto, render(cloud, up="+y", width=W, height=H, backend="software",
                                       legend=False))  # fmt: skip
    with pytest.raises(ValidationError, match="`up`"):
        render(cloud, up="sideways")


def test_zero_area_meshes_empty_clouds_and_blank_pictures_are_refused(tmp_path: Path) -> None:
    v = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    flat = Mesh(v, np.array([[0, 1, 2], [1, 2, 3]]))
    with pytest.raises(
        ValidationError,
        match=r"^scan\.ply: nothing to render: all 2 faces of the mesh have zero area",
    ):
        render(flat, source="scan.ply")
    with pytest.raises(ValidationError, match=r"^nothing to render: an empty point cloud"):
        render(PointCloud(np.zeros((0, 3))))
    away = Camera(100, 80, [[90, 0, 49.5], [0, 90, 39.5], [0, 0, 1]], t=[0.0, 0.0, -100.0])
    with pytest.raises(BlankPictureError, match="blank: no part of the mesh lies inside the"):
        render(_sphere(), camera=away, backend="software")
    with open_run(tmp_path / "run", pipeline="test", config={}) as run:
        assert run.render("sphere from behind", _sphere(), "away.png", camera=away) is None
        assert run.warnings and "left out" in run.warnings[0]
    assert not (tmp_path / "run" / "away.png").exists()
