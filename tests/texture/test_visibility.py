"""Visibility against the synthetic scene's exact ray casting, on noisy planes, under lens
distortion, and the per-sample quantities the blending weights use."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.synth.photos import default_photo_cameras
from meshwright.synth.raycast import cast_rays, visible_in_camera
from meshwright.synth.scene import default_scene
from meshwright.synth.viewpoints import intrinsics, view_from
from meshwright.texture.samples import SurfaceSamples, vertex_samples
from meshwright.texture.visibility import (
    OCCLUSION_DISTANCE_CAP,
    _RayCaster,
    default_depth_tolerance,
    visibility,
)

METHODS = ("zbuffer", "raycast")


@lru_cache(maxsize=1)
def _scene_mesh() -> Mesh:
    return default_scene().mesh(0.003)


def _grid(n: int, spacing: float, noise: float = 0.0, seed: int = 0) -> Mesh:
    """An n x n vertex grid in the plane z = 0 centred at the origin, Gaussian z noise."""
    x = (np.arange(n) - (n - 1) / 2) * spacing
    X, Y = np.meshgrid(x, x)
    Z = np.random.default_rng(seed).normal(0.0, noise, X.shape) if noise else np.zeros_like(X)
    V = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    i = np.arange(n - 1)
    I, J = np.meshgrid(i, i)
    a = (J * n + I).ravel()
    F = np.concatenate(
        [np.column_stack([a, a + 1, a + n + 1]), np.column_stack([a, a + n + 1, a + n])]
    )
    return Mesh(V, F)


def _agreement(vis_col: np.ndarray, truth: np.ndarray, inside: np.ndarray) -> float:
    return float(np.mean(vis_col[inside] == truth[inside]))


def _not_grazing(vis_cos: np.ndarray) -> np.ndarray:
    """Samples not seen nearly edge-on (|cos| >= 0.05, < 87 deg). A box face seen edge-on is
    'visible' to exact ray casting at (nearly) zero projected area; the z-buffer, whose pixels
    there show the neighbouring faces, hides most of it."""
    return np.asarray(np.abs(vis_cos) >= 0.05)


@pytest.mark.parametrize("method", METHODS)
def test_agrees_with_exact_ray_casting_of_the_scene(method: str) -> None:
    scene = default_scene()
    mesh = _scene_mesh()
    cams = default_photo_cameras(scene)  # seed 002's five directions, with lens distortion
    vis = visibility(mesh, cams, method=method)
    assert vis.visible.shape == (mesh.n_vertices, 5) and vis.method == method
    for i, cam in enumerate(cams):
        truth, _ = visible_in_camera(scene, cam, mesh.vertices)
        inside = vis.border_distance[:, i] > 0
        assert inside.sum() > 10_000
        assert (inside & ~truth).sum() > 0.05 * inside.sum()  # the view hides a fair share
        # measured: zbuffer 99.49-99.99 %, raycast 99.50-99.99 % per photo
        assert _agreement(vis.visible[:, i], truth, inside) >= 0.99
        assert not vis.visible[~inside, i].any()


def test_zbuffer_and_raycast_agree() -> None:
    mesh = _scene_mesh()
    cams = default_photo_cameras(default_scene())
    a = visibility(mesh, cams, method="zbuffer")
    b = visibility(mesh, cams, method="raycast")
    assert np.mean(a.visible == b.visible) >= 0.998  # measured 99.96 %
    for name in ("pixels", "cos_angle", "depth", "border_distance", "footprint"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True)


@pytest.mark.parametrize(("azimuth", "elevation"), [(90.0, 12.0), (200.0, 10.0), (60.0, 15.0)])
def test_nothing_behind_an_occluder_is_visible_from_low_cameras(
    azimuth: float, elevation: float
) -> None:
    """Low views across the scene: the sphere and box hide parts of the face and the ground,
    the nose hides the far cheek. Every sample hidden by more than 3 tolerances (exact ray
    casting of the analytic scene, and of the mesh itself: a chord mesh lets rays that graze
    a silhouette pass) must be invisible."""
    scene = default_scene()
    mesh = _scene_mesh()
    base = intrinsics(640, 480, fx=700.0, dist=(-0.05, 0.01, 0.0, 0.0, 0.0))
    cam = view_from(
        base, (-0.07, 0.02, 0.03), distance=0.7, azimuth_deg=azimuth, elevation_deg=elevation
    )
    truth, _ = visible_in_camera(scene, cam, mesh.vertices)
    d = mesh.vertices - cam.center
    dist = np.linalg.norm(d, axis=1)
    hits = cast_rays(scene, np.broadcast_to(cam.center, d.shape), d)
    gap = dist - hits.t
    mesh_gap = dist - _RayCaster(mesh).first_hit(cam.center, mesh.vertices)
    for method in METHODS:
        vis = visibility(mesh, [cam], method=method)
        tol = vis.depth_tolerance
        front = (vis.border_distance[:, 0] > 0) & (vis.cos_angle[:, 0] > 0)
        hidden = front & ~truth & (gap > 3 * tol) & (mesh_gap > 3 * tol)
        assert hidden.sum() > 2000
        assert len(np.unique(hits.part[hidden])) == 3  # hidden by the face, sphere and box
        assert not vis.visible[hidden, 0].any(), method
        if method == "zbuffer":  # conservative: also where only the analytic scene hides
            assert not vis.visible[front & ~truth & (gap > 3 * tol), 0].any()
        inside = (vis.border_distance[:, 0] > 0) & _not_grazing(vis.cos_angle[:, 0])
        assert _agreement(vis.visible[:, 0], truth, inside) >= 0.99


@pytest.mark.parametrize("method", METHODS)
def test_noisy_plane_has_no_speckle(method: str) -> None:
    spacing = 0.002
    mesh = _grid(301, spacing, noise=0.3 * spacing)  # noise: 0.3 x the edge length
    middle = np.all(np.abs(mesh.vertices[:, :2]) < 0.15, axis=1)
    base = intrinsics(1162, 778, fx=1.4 * 1162, dist=(-0.05, 0.01, 0.0, 0.0, 0.0))
    for elevation in (90.0, 55.0):
        cam = view_from(base, (0.0, 0.0, 0.0), distance=0.6, elevation_deg=elevation)
        vis = visibility(mesh, [cam], method=method)
        sel = middle & (vis.border_distance[:, 0] > 0)
        assert sel.sum() > 20_000
        assert vis.visible[sel, 0].all()
        # no false occlusion edges in the depth image either: weights are not feathered
        assert (vis.occlusion_distance[sel, 0] == OCCLUSION_DISTANCE_CAP).all()
    # the test can fail: seen obliquely with a tolerance far below the noise, the bumps hide
    # each other
    tight = visibility(mesh, [cam], method=method, depth_tolerance=0.05 * spacing)
    assert not tight.visible[sel, 0].all()


def test_lens_distortion_is_followed() -> None:
    scene = default_scene()
    mesh = _scene_mesh()
    strong = intrinsics(640, 480, fx=500.0, dist=(-0.3, 0.1, 0.002, -0.001, 0.0))
    cams = [
        view_from(strong, (0.0, 0.0, 0.03), distance=0.5, azimuth_deg=az, elevation_deg=45.0)
        for az in (30.0, 150.0)
    ]
    for method in METHODS:
        vis = visibility(mesh, cams, method=method)
        for i, cam in enumerate(cams):
            truth, uv = visible_in_camera(scene, cam, mesh.vertices)
            inside = vis.border_distance[:, i] > 0
            assert np.allclose(vis.pixels[inside, i], uv[inside], atol=1e-9)
            inside &= _not_grazing(vis.cos_angle[:, i])
            assert _agreement(vis.visible[:, i], truth, inside) >= 0.99
            # the corners, where distortion moves pixels by tens of pixels, agree as well
            corner = inside & (np.hypot(uv[:, 0] - 319.5, uv[:, 1] - 239.5) > 300)
            assert corner.sum() > 200
            assert _agreement(vis.visible[:, i], truth, corner) >= 0.99


def test_points_beyond_the_fold_of_the_distortion_are_not_in_frame() -> None:
    # k1 = -0.4: the radial map r (1 - 0.4 r^2) folds over at r = 0.91; a point at r = 1.15
    # lands back inside the image (r_d = 0.54) although it is outside the field of view
    cam = Camera(640, 480, [[400, 0, 319.5], [0, 400, 239.5], [0, 0, 1]], dist=[-0.4, 0, 0, 0, 0])
    far = np.array([1.15 * np.cos(0.6), 1.15 * np.sin(0.6), 1.0])
    assert cam.in_image(cam.project(far[None]))[0]  # the distortion model alone says "in"
    V = far + np.array([[-0.01, -0.01, 0.0], [0.01, -0.01, 0.0], [0.0, 0.01, 0.0]])
    mesh = Mesh(np.vstack([V, far]), [[0, 1, 2]])
    samples = SurfaceSamples(
        far[None], np.array([[0.0, 0.0, -1.0]]), np.ones(1), np.zeros(1, dtype=np.int64)
    )
    for method in METHODS:
        vis = visibility(mesh, [cam], samples, method=method)
        assert not vis.visible[0, 0]
        assert np.isnan(vis.pixels[0, 0]).all() and vis.border_distance[0, 0] <= 0


def test_per_sample_quantities() -> None:
    mesh = _grid(81, 0.01)  # 0.8 m square in z = 0, normals +z: wider than the view
    base = intrinsics(320, 240, fx=300.0)
    cam = view_from(base, (0.0, 0.0, 0.0), distance=0.5, elevation_deg=60.0)
    away = view_from(base, (0.0, 0.0, 0.0), distance=0.5, elevation_deg=-60.0)  # from below
    vis = visibility(mesh, [cam, away])
    pts = mesh.vertices
    uv, z = cam.project(pts, return_depth=True)
    to_cam = cam.center - pts
    cos = to_cam[:, 2] / np.linalg.norm(to_cam, axis=1)
    assert np.allclose(vis.pixels[:, 0], uv) and np.allclose(vis.depth[:, 0], z)
    assert np.allclose(vis.cos_angle[:, 0], cos)
    assert np.allclose(vis.footprint[:, 0], cam.fx / z * cos)
    border = np.minimum.reduce([uv[:, 0] + 0.5, 319.5 - uv[:, 0], uv[:, 1] + 0.5, 239.5 - uv[:, 1]])
    assert np.allclose(vis.border_distance[:, 0], border)
    inside = border > 0
    assert vis.visible[inside, 0].all() and not vis.visible[~inside, 0].any()
    assert (~inside).sum() > 0 and (vis.border_distance[~inside, 0] <= 0).all()
    # seen from below every sample faces away: nothing visible, no footprint
    assert not vis.visible[:, 1].any() and (vis.cos_angle[:, 1] < 0).all()
    assert (vis.footprint[:, 1] == 0).all() and (vis.occlusion_distance[:, 1] == 0).all()
    # behind the camera: NaN pixels, zero border distance and footprint, not visible
    behind = Camera(320, 240, [[300, 0, 159.5], [0, 300, 119.5], [0, 0, 1]], t=[0, 0, -0.1])
    vb = visibility(mesh, [behind])
    assert np.isnan(vb.pixels).all() and not vb.visible.any()
    assert (vb.depth < 0).all() and (vb.footprint == 0).all() and (vb.border_distance == 0).all()


@pytest.mark.parametrize("method", METHODS)
def test_occlusion_distance_is_the_pixel_distance_to_the_occluder_outline(method: str) -> None:
    plane = _grid(161, 0.005)  # 0.8 m square at z = 0: fills the view
    plate = _grid(21, 0.005)  # 0.1 m square plate, 5 cm above
    plate = plate.replace(vertices=plate.vertices + np.array([0.0, 0.0, 0.05]))
    mesh = Mesh(
        np.vstack([plane.vertices, plate.vertices]),
        np.vstack([plane.faces, plate.faces + plane.n_vertices]),
    )
    cam = Camera(
        400,
        400,
        [[400, 0, 199.5], [0, 400, 199.5], [0, 0, 1]],
        R=np.diag([1, -1, -1]),
        t=[0, 0, 0.5],
    )  # at height 0.5 looking straight down
    vis = visibility(mesh, [cam], method=method)
    n = plane.n_vertices
    uv = vis.pixels[:, 0]
    half = 400 * 0.05 / (0.5 - 0.05)  # the plate's outline: a square of this half-size in px
    dx = np.abs(uv[:, 0] - 199.5) - half
    dy = np.abs(uv[:, 1] - 199.5) - half
    outside = np.hypot(np.maximum(dx, 0), np.maximum(dy, 0))
    inside = -np.maximum(dx, dy)
    expected = np.where((dx > 0) | (dy > 0), outside, inside)
    occ = vis.occlusion_distance[:, 0]
    in_square = (dx < 0) & (dy < 0)
    ground_seen = vis.visible[:n, 0] & ~in_square[:n] & (expected[:n] > 2) & (expected[:n] < 50)
    plate_seen = np.zeros(mesh.n_vertices, bool)
    plate_seen[n:] = vis.visible[n:, 0] & (expected[n:] > 2)
    assert ground_seen.sum() > 500 and plate_seen.sum() > 100
    # edge pixels are marked on both sides of the jump: within a pixel and a half
    assert np.abs(occ[:n][ground_seen] - expected[:n][ground_seen]).max() < 1.5
    assert np.abs(occ[plate_seen] - expected[plate_seen]).max() < 1.5
    far = vis.visible[:n, 0] & (expected[:n] > OCCLUSION_DISTANCE_CAP + 2)
    far &= vis.border_distance[:n, 0] > 0
    assert far.sum() > 100 and (occ[:n][far] == OCCLUSION_DISTANCE_CAP).all()
    # the plane under the plate is hidden
    under = in_square[:n] & (expected[:n] > 1)
    assert under.sum() > 100 and not vis.visible[:n][under, 0].any()


def test_default_tolerance_and_bad_input() -> None:
    mesh = _grid(11, 0.01)
    edges = np.concatenate([[0.01] * 2, [0.01 * np.sqrt(2)]])  # per triangle: 2 sides, 1 diagonal
    assert default_depth_tolerance(mesh) == pytest.approx(2 * np.median(edges))
    cam = view_from(intrinsics(64, 48), (0.0, 0.0, 0.0), distance=0.5, elevation_deg=90.0)
    vis = visibility(mesh, [cam], vertex_samples(mesh), depth_tolerance=0.001)
    assert vis.depth_tolerance == 0.001
    with pytest.raises(ValidationError, match="no faces"):
        visibility(Mesh(mesh.vertices, np.zeros((0, 3), np.int64)), [cam])
    with pytest.raises(ValidationError, match="at least one camera"):
        visibility(mesh, [])
    with pytest.raises(ValidationError, match="'zbuffer' or 'raycast'"):
        visibility(mesh, [cam], method="splat")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="depth_tolerance"):
        visibility(mesh, [cam], depth_tolerance=0.0)
    with pytest.raises(ValidationError, match="SurfaceSamples"):
        visibility(mesh, [cam], mesh.vertices)  # type: ignore[arg-type]


def test_map_coordinates_keep_their_precision() -> None:
    """A scene 4,000 km from the origin (UTM-like): float32 ray casting would be off by ~0.25 m;
    both methods give the same answer as at the origin."""
    mesh = _scene_mesh()
    cams = list(default_photo_cameras(default_scene()))[:2]
    offset = np.array([512_345.0, 4_012_345.0, 250.0])
    moved = mesh.replace(vertices=mesh.vertices + offset)
    moved_cams = [c.replace(t=c.t - c.R @ offset) for c in cams]
    for method in METHODS:
        here = visibility(mesh, cams, method=method)
        there = visibility(moved, moved_cams, method=method)
        assert np.mean(here.visible == there.visible) > 0.9999
        assert np.allclose(here.depth, there.depth, atol=1e-6)
