"""Renders of known meshes and clouds: framing, colours, orientation, both backends agree."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

from meshwright.core.camera import Camera
from meshwright.core.errors import DependencyError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.report import gl
from meshwright.report.render import backend_for, render, render_to_png
from tests.report.conftest import (
    BLUE,
    CYAN,
    GREEN,
    MAGENTA,
    RED,
    YELLOW,
    egl_or_skip,
    face_colored_cube,
    quadrant_plane,
    silhouette,
)

W, H = 200, 150


def _near(pixel: np.ndarray, color: tuple[int, int, int], tol: int = 110) -> bool:
    """Whether a lit pixel has the hue of ``color``: its saturated channels stand out."""
    pixel = pixel.astype(int)
    on = np.array(color) > 0
    return bool(pixel[on].min() - (pixel[~on].max() if (~on).any() else 0) >= tol)


def _quadrants(image: np.ndarray) -> dict[str, np.ndarray]:
    h, w = image.shape[:2]
    return {
        "tl": image[h // 3, w // 3],
        "tr": image[h // 3, 2 * w // 3],
        "bl": image[2 * h // 3, w // 3],
        "br": image[2 * h // 3, 2 * w // 3],
    }


def test_cube_iso_is_framed_centred_and_not_blank(backend: str) -> None:
    image = render(face_colored_cube(), width=W, height=H, backend=backend)
    assert image.shape == (H, W, 3) and image.dtype == np.uint8
    mask = silhouette(image)
    fraction = mask.mean()
    assert 0.25 < fraction < 0.75, fraction
    rows, cols = np.nonzero(mask)
    assert abs(cols.mean() - (W - 1) / 2) < 0.05 * W
    assert abs(rows.mean() - (H - 1) / 2) < 0.05 * H
    # fills the height up to the margin, touches no border
    assert rows.min() > 2 and rows.max() < H - 3 and cols.min() > 2 and cols.max() < W - 3
    assert (rows.max() - rows.min()) > 0.8 * H
    # iso = front-right-top: front (-y, magenta) left, right (+x, red) right, top (+z, blue) up
    assert _near(image[int(0.6 * H), int(0.35 * W)], MAGENTA)
    assert _near(image[int(0.6 * H), int(0.65 * W)], RED)
    assert _near(image[int(0.2 * H), W // 2], BLUE)


def test_far_stray_points_do_not_shrink_the_framed_object() -> None:
    rng = np.random.default_rng(0)
    body = rng.uniform(-0.5, 0.5, (5000, 3))
    stray = rng.uniform(-1.0, 1.0, (10, 3)) * 1e6  # reprojection outliers, far background
    colors = np.full((5010, 3), 200, dtype=np.uint8)
    image = render(
        PointCloud(np.vstack([body, stray]), colors),
        width=W,
        height=H,
        backend="software",
        point_size=2.0,
    )
    # the cube of points covers a good part of the picture, as it would alone (framed on
    # everything it would be a dot: the stray points are a million times farther out)
    assert silhouette(image).mean() > 0.15


@pytest.mark.parametrize(
    ("view", "color"),
    [
        ("front", MAGENTA),
        ("back", GREEN),
        ("right", RED),
        ("left", CYAN),
        ("top", BLUE),
        ("bottom", YELLOW),
    ],
)
def test_named_view_shows_the_face_towards_the_camera(
    view: str, color: tuple, backend: str
) -> None:
    image = render(face_colored_cube(), view=view, width=W, height=H, backend=backend)
    centre = image[H // 2, W // 2]
    assert _near(centre, color, tol=180), (view, centre)
    # a face seen head-on, lit by the headlight, stays bright
    assert centre.max() > 200


def test_named_views_differ() -> None:
    cube = face_colored_cube()
    images = {v: render(cube, view=v, width=80, height=60) for v in ("front", "left", "top", "iso")}
    names = list(images)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert np.abs(images[a].astype(int) - images[b].astype(int)).mean() > 10, (a, b)


@pytest.mark.parametrize(
    ("view", "up", "right", "upvec", "mirrored"),
    [
        ("front", "+z", [1, 0, 0], [0, 0, 1], False),
        ("back", "+z", [1, 0, 0], [0, 0, 1], True),
        ("top", "+z", [1, 0, 0], [0, 1, 0], False),
        ("front", "+y", [1, 0, 0], [0, 1, 0], False),
        ("front", "-y", [1, 0, 0], [0, -1, 0], False),
    ],
)
def test_orientation_not_flipped_or_mirrored(
    view: str, up: str, right: list, upvec: list, mirrored: bool, backend: str
) -> None:
    plane = quadrant_plane(np.array(right), np.array(upvec))
    q = _quadrants(render(plane, view=view, up=up, width=W, height=H, backend=backend))
    left_top, right_top = (GREEN, RED) if mirrored else (RED, GREEN)
    left_bottom, right_bottom = (YELLOW, BLUE) if mirrored else (BLUE, YELLOW)
    assert _near(q["tl"], left_top) and _near(q["tr"], right_top), q
    assert _near(q["bl"], left_bottom) and _near(q["br"], right_bottom), q


def test_az_el_view_between_presets() -> None:
    cube = face_colored_cube()
    front = render(cube, view="front", width=W, height=H, backend="software")
    same = render(cube, view="az=0,el=0", width=W, height=H, backend="software")
    assert np.array_equal(front, same)
    turned = render(cube, view="az=30,el=0", width=W, height=H, backend="software")
    # turning right brings the +x (red) side into view on the right of the picture
    assert _near(turned[H // 2, int(0.75 * W)], RED, tol=60)
    assert _near(turned[H // 2, int(0.4 * W)], MAGENTA)


def test_software_matches_egl_silhouette_and_colours() -> None:
    egl_or_skip()
    sphere = trimesh.creation.icosphere(subdivisions=3)
    rng = np.random.default_rng(0)
    colors = rng.integers(0, 256, (len(sphere.vertices), 3), dtype=np.uint8)
    meshes = [
        face_colored_cube(),
        Mesh(np.asarray(sphere.vertices), np.asarray(sphere.faces), colors),
    ]
    for mesh in meshes:
        for shading in ("flat", "smooth"):
            a = render(mesh, view="az=20,el=30", width=W, height=H, shading=shading, backend="egl")
            b = render(
                mesh, view="az=20,el=30", width=W, height=H, shading=shading, backend="software"
            )
            sa, sb = silhouette(a), silhouette(b)
            iou = (sa & sb).sum() / (sa | sb).sum()
            assert iou > 0.97, iou
            both = sa & sb
            diff = np.abs(a[both].astype(int) - b[both].astype(int))
            assert np.median(diff) <= 2 and diff.mean() < 6, diff.mean()


def test_point_cloud_renders_its_colours(backend: str) -> None:
    grid = np.stack(np.meshgrid(np.linspace(-1, 1, 60), np.linspace(-1, 1, 60)), -1).reshape(-1, 2)
    pts = np.column_stack([grid[:, 0], np.zeros(len(grid)), grid[:, 1]])  # x-z plane, y = 0
    colors = np.where(pts[:, :1] < 0, RED, GREEN).astype(np.uint8)
    image = render(
        PointCloud(pts, colors), view="front", width=W, height=H, point_size=4, backend=backend
    )
    assert 0.3 < silhouette(image).mean() < 0.8
    assert tuple(image[H // 2, W // 4]) == RED and tuple(image[H // 2, 3 * W // 4]) == GREEN


def test_point_cloud_coloured_by_height_and_attribute(backend: str) -> None:
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1, 1, (4000, 3))
    cloud = PointCloud(pts, attributes={"error": pts[:, 0]})
    by_height = render(
        cloud, view="front", width=W, height=H, point_size=5, legend=False, backend=backend
    )
    top, bottom = by_height[int(0.12 * H), W // 2], by_height[int(0.88 * H), W // 2]
    assert top[0] > 180 and top[1] > 180 and top[2] < 120  # viridis high end: yellow
    assert bottom[2] > bottom[1] and bottom[0] < 120  # low end: dark purple/blue
    by_attr = render(
        cloud,
        view="front",
        width=W,
        height=H,
        point_size=5,
        color_by="error",
        colormap="gray",
        legend=False,
        backend=backend,
    )
    assert by_attr[H // 2, int(0.3 * W)].mean() < by_attr[H // 2, int(0.7 * W)].mean() - 60


def test_textured_mesh_shows_texture_in_place(backend: str) -> None:
    verts = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], float)  # x-z square
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uv_of = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)  # u right, v up
    texture = np.zeros((64, 64, 3), np.uint8)
    texture[:32, :32], texture[:32, 32:] = RED, GREEN  # row 0 at the top = v near 1
    texture[32:, :32], texture[32:, 32:] = BLUE, YELLOW
    mesh = Mesh(verts, faces, uvs=uv_of[faces], texture=texture)
    q = _quadrants(render(mesh, view="front", width=W, height=H, backend=backend))
    assert _near(q["tl"], RED) and _near(q["tr"], GREEN), q
    assert _near(q["bl"], BLUE) and _near(q["br"], YELLOW), q


def test_camera_render_lands_on_projected_pixels(backend: str) -> None:
    T = RigidTransform.from_euler("xyz", [10, -20, 5], degrees=True)
    cam = Camera(160, 120, [[150, 0, 79.5], [0, 150, 59.5], [0, 0, 1]], R=T.R, t=[0.1, -0.2, 4.0])
    rng = np.random.default_rng(3)
    pix = rng.uniform([10, 10], [150, 110], (6, 2))
    pts = cam.backproject(pix, rng.uniform(3.0, 5.0, 6))
    colors = np.array([RED, GREEN, BLUE, YELLOW, CYAN, MAGENTA], np.uint8)
    image = render(PointCloud(pts, colors), camera=cam, point_size=1, backend=backend)
    assert image.shape == (120, 160, 3)
    for (u, v), color in zip(cam.project(pts), colors, strict=True):
        assert tuple(image[round(v), round(u)]) == tuple(color)
    sphere = Mesh.from_trimesh(trimesh.creation.icosphere(subdivisions=4, radius=0.6))
    centre = cam.backproject([[80.0, 60.0]], [4.0])[0]
    moved = sphere.transformed(RigidTransform(np.eye(3), centre))
    mask = silhouette(render(moved, camera=cam, backend=backend))
    uv = cam.project(moved.vertices)
    rows, cols = np.nonzero(mask)
    assert abs(cols.min() - uv[:, 0].min()) < 1.5 and abs(cols.max() - uv[:, 0].max()) < 1.5
    assert abs(rows.min() - uv[:, 1].min()) < 1.5 and abs(rows.max() - uv[:, 1].max()) < 1.5


def test_camera_front_view_matches_opencv_frame_preset() -> None:
    plane = quadrant_plane(np.array([1, 0, 0]), np.array([0, -1, 0]), offset=np.array([0, 0, 5.0]))
    cam = Camera(W, H, [[400, 0, (W - 1) / 2], [0, 400, (H - 1) / 2], [0, 0, 1]])
    q = _quadrants(render(plane, camera=cam, backend="software"))
    assert _near(q["tl"], RED) and _near(q["br"], YELLOW)


def test_transparent_background_and_rgb_background(backend: str) -> None:
    cube = face_colored_cube()
    rgba = render(cube, view="front", width=W, height=H, background="transparent", backend=backend)
    assert rgba.shape == (H, W, 4)
    assert rgba[0, 0, 3] == 0 and rgba[H // 2, W // 2, 3] == 255
    white = render(cube, view="front", width=W, height=H, backend=backend)
    assert np.array_equal(rgba[H // 2, W // 2, :3], white[H // 2, W // 2])
    black = render(cube, view="front", width=W, height=H, background=(0, 0, 0), backend=backend)
    assert tuple(black[0, 0]) == (0, 0, 0)


def test_mesh_colour_modes(backend: str) -> None:
    sphere = trimesh.creation.icosphere(subdivisions=2)
    n_faces = len(sphere.faces)
    mesh = Mesh(
        np.asarray(sphere.vertices),
        np.asarray(sphere.faces),
        face_attributes={"quality": np.linspace(0, 1, n_faces)},
        vertex_attributes={"dist": np.asarray(sphere.vertices)[:, 0]},
    )
    grey = render(mesh, view="front", width=80, height=60, backend=backend)
    centre = grey[30, 40].astype(int)
    assert centre.max() - centre.min() <= 2 and 120 < centre.mean() < 250
    by_height = render(
        mesh, view="front", width=80, height=60, color_by="height", legend=False, backend=backend
    )
    assert by_height[12, 40, 1] > by_height[48, 40, 1]  # viridis: greener/yellower higher
    by_vertex_attr = render(
        mesh,
        view="front",
        width=80,
        height=60,
        color_by="dist",
        colormap="gray",
        legend=False,
        backend=backend,
    )
    assert by_vertex_attr[30, 15].mean() < by_vertex_attr[30, 65].mean()
    by_face = render(mesh, view="front", width=80, height=60, color_by="quality", backend=backend)
    assert silhouette(by_face).mean() > 0.2


def test_render_to_png_writes_the_rendered_pixels(tmp_path) -> None:
    cube = face_colored_cube()
    path = render_to_png(
        cube, tmp_path / "sub" / "cube.png", view="iso", width=120, height=90, backend="software"
    )
    assert path.is_file() and not list(path.parent.glob(".*tmp*"))
    with Image.open(path) as img:
        saved = np.asarray(img)
    assert np.array_equal(saved, render(cube, width=120, height=90, backend="software"))
    default = render_to_png(cube, tmp_path / "default.png", backend="software")
    with Image.open(default) as img:
        assert img.size == (800, 600)


def test_large_mesh_software_render_at_report_size() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=6)  # 81,920 faces
    mesh = Mesh.from_trimesh(sphere)
    image = render(mesh, backend="software")
    assert image.shape == (600, 800, 3)
    assert 0.3 < silhouette(image).mean() < 0.8


def test_bad_input_raises_clear_errors(tmp_path) -> None:
    cube = face_colored_cube()
    with pytest.raises(ValidationError, match="without faces"):
        render(Mesh(np.zeros((3, 3)), np.zeros((0, 3))))
    with pytest.raises(ValidationError, match="empty point cloud"):
        render(PointCloud(np.zeros((0, 3))))
    with pytest.raises(ValidationError, match="unknown `color_by`"):
        render(cube, color_by="nonsense")
    with pytest.raises(ValidationError, match="needs a mesh with `texture`"):
        render(cube, color_by="texture")
    with pytest.raises(ValidationError, match="background"):
        render(cube, background="pink")
    with pytest.raises(ValidationError, match="`backend`"):
        render(cube, backend="vulkan")
    with pytest.raises(ValidationError, match="`shading`"):
        render(cube, shading="phong")
    with pytest.raises(ValidationError, match="`width`"):
        render(cube, width=0)
    with pytest.raises(ValidationError, match="unknown view"):
        render(cube, view="sideways")
    with pytest.raises(ValidationError, match="Mesh or PointCloud"):
        render(np.zeros((3, 3)))  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match=r"\.png"):
        render_to_png(cube, tmp_path / "cube.jpg")


def test_backend_env_override_and_missing_egl(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MESHWRIGHT_RENDER_BACKEND", "software")
    assert backend_for("auto") == "software"
    monkeypatch.setenv("MESHWRIGHT_RENDER_BACKEND", "bogus")
    with pytest.raises(ValidationError, match="MESHWRIGHT_RENDER_BACKEND"):
        backend_for("auto")
    monkeypatch.delenv("MESHWRIGHT_RENDER_BACKEND")
    monkeypatch.setattr(gl, "_state", {"error": "no EGL here; install libegl1"})
    assert backend_for("auto") == "software"
    with pytest.raises(DependencyError, match="libegl1"):
        render(face_colored_cube(), backend="egl")
