"""The z-buffer rasteriser: coverage rule, depth order, exact depths and weights, no pinholes."""

from __future__ import annotations

import numpy as np

from meshwright.core.camera import Camera
from meshwright.geometry.raster import depth_buffer, rasterize_triangles
from meshwright.synth.viewpoints import intrinsics, view_from


def _grid(n: int, size: float, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(n*n, 3) vertices of a size x size square grid at height z and its (2 (n-1)^2, 3) faces."""
    x = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(x, x)
    V = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, z)])
    i = np.arange(n - 1)
    I, J = np.meshgrid(i, i)
    a = (J * n + I).ravel()
    F = np.concatenate(
        [np.column_stack([a, a + 1, a + n + 1]), np.column_stack([a, a + n + 1, a + n])]
    )
    return V, F


def _window_clip(xy: np.ndarray, z_ndc: np.ndarray, w: np.ndarray, width: int, height: int):
    """Clip coordinates whose window position is ``xy`` (pixels, centres at +0.5)."""
    x_ndc = 2.0 * xy[..., 0] / width - 1.0
    y_ndc = 1.0 - 2.0 * xy[..., 1] / height
    return np.stack([x_ndc * w, y_ndc * w, z_ndc * w, w], axis=-1)


def test_pixel_centre_rule_and_nearest_wins_in_any_order() -> None:
    width, height = 20, 10
    # an axis-aligned rectangle from x = 2.5 to 8.5 (pixel centres 2.5 .. 8.5 lie on or inside)
    # and y = 1.2 to 4.0: rows whose centres 1.5, 2.5, 3.5 are inside
    quad = np.array([[2.5, 1.2], [8.5, 1.2], [8.5, 4.0], [2.5, 4.0]])
    tris = np.array([quad[[0, 1, 2]], quad[[0, 2, 3]]])
    ones = np.ones(tris.shape[:2])
    far = _window_clip(tris, 0.5 * ones, ones, width, height)
    # a nearer triangle over the middle of the rectangle
    near_tri = np.array([[[4.0, 0.0], [7.0, 0.0], [5.5, 9.0]]])
    near = _window_clip(near_tri, -0.5 * np.ones((1, 3)), np.ones((1, 3)), width, height)
    a = rasterize_triangles(np.concatenate([far, near]), width=width, height=height)
    b = rasterize_triangles(np.concatenate([near, far]), width=width, height=height)
    covered = a.index >= 0
    expected = np.zeros((height, width), dtype=bool)
    expected[1:4, 2:9] = True
    near_cover = np.zeros_like(expected)
    for i in range(height):
        for j in range(width):
            cx, cy = j + 0.5, i + 0.5
            # inside the near triangle: between its two slanted edges and below y = 0
            t = cy / 9.0
            near_cover[i, j] = 4.0 + 1.5 * t <= cx <= 7.0 - 1.5 * t
    assert np.array_equal(covered, expected | near_cover)
    assert np.allclose(a.depth[near_cover], -0.5)
    assert np.allclose(a.depth[expected & ~near_cover], 0.5)
    assert np.array_equal(a.depth, b.depth)
    assert np.array_equal(a.index == 2, b.index == 0)  # the near triangle wins in both orders


def test_perspective_correct_weights_and_depth_of_a_tilted_plane() -> None:
    cam = view_from(intrinsics(64, 48, fx=60.0), (0.0, 0.0, 0.0), distance=1.0, elevation_deg=60)
    V = np.array([[-3.0, -0.45, 0.0], [3.0, -0.45, 0.0], [0.0, 5.0, 0.0]])  # covers the image
    uv, z = cam.project(V, return_depth=True)
    img = depth_buffer(uv, z, np.array([[0, 1, 2]]), width=64, height=48)
    assert (img.face == 0).all()
    # exact depth: the ray through every pixel centre meets the plane z = 0
    jj, ii = np.meshgrid(np.arange(64.0), np.arange(48.0))
    pix = np.column_stack([jj.ravel(), ii.ravel()])
    origin, d = cam.rays(pix)
    t = -origin[:, 2] / d[:, 2]
    hit = origin + t[:, None] * d
    true_z = cam.world_to_camera(hit)[:, 2]
    assert np.abs(img.depth.ravel() - true_z).max() < 1e-12
    # the clip-space path: perspective-correct barycentrics give back the hit points
    n, f = 0.1, 10.0
    xy = uv + 0.5
    z_ndc = (f + n) / (f - n) - 2 * f * n / ((f - n) * z)
    clip = _window_clip(xy[None], z_ndc[None], z[None], 64, 48)
    frags = rasterize_triangles(clip, width=64, height=48)
    recon = frags.weights.reshape(-1, 3) @ V
    assert np.abs(recon - hit).max() < 1e-12


def test_shared_edges_leave_no_pinholes_and_lens_distortion_is_followed() -> None:
    V, F = _grid(301, 1.2)  # edges of ~1 px: many pixel centres fall on shared edges
    base = intrinsics(200, 160, fx=150.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
    cam = view_from(base, (0.0, 0.0, 0.0), distance=0.35, elevation_deg=55)
    uv, z = cam.project(V, return_depth=True)
    img = depth_buffer(uv, z, F, width=cam.width, height=cam.height)
    empty = ~np.isfinite(img.depth)
    assert not empty.any()  # the grid fills the image
    # depth = the analytic ray / plane hit through each pixel, lens distortion included
    jj, ii = np.meshgrid(np.arange(200.0), np.arange(160.0))
    origin, d = cam.rays(np.column_stack([jj.ravel(), ii.ravel()]))
    hit = origin + (-origin[:, 2] / d[:, 2])[:, None] * d
    true_z = cam.world_to_camera(hit)[:, 2]
    err = np.abs(img.depth.ravel() - true_z) / true_z
    assert err.max() < 1e-4  # 2e-5: corners exact, edges straightened between them
    pinhole = cam.replace(dist=np.zeros(5))  # rasterised without the distortion: far off
    uv0, z0 = pinhole.project(V, return_depth=True)
    ignored = depth_buffer(uv0, z0, F, width=cam.width, height=cam.height).depth.ravel()
    assert np.nanmax(np.abs(ignored - true_z) / true_z) > 1e-2
    # faces with a corner behind the camera are left out, not drawn across the image
    behind = Camera(32, 24, [[30, 0, 15.5], [0, 30, 11.5], [0, 0, 1]])
    pts = np.array([[-1.0, -1.0, 1.0], [1.0, -1.0, 1.0], [0.0, 1.0, -1.0]])
    uv2, z2 = behind.project(pts, return_depth=True)
    assert (depth_buffer(uv2, z2, np.array([[0, 1, 2]]), width=32, height=24).face < 0).all()
