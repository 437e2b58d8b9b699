"""Frame preprocessing: depth range, bilateral filter (noise down, edges and holes kept),
intensity, and colour registration through an offset colour camera (exact on synthetic pairs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core import Camera, ValidationError
from meshwright.rgbd.preprocess import intensity_of, prepare_depth, register_color

K = np.array([[500.0, 0.0, 159.5], [0.0, 500.0, 119.5], [0.0, 0.0, 1.0]])


def _step_plane(noise: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """240x320: a plane at 2.0 m left of column 160, 2.15 m right of it, Gaussian noise."""
    rng = np.random.default_rng(seed)
    truth = np.full((240, 320), 2.0, dtype=np.float32)
    truth[:, 160:] = 2.15
    return truth, (truth + rng.normal(0, noise, truth.shape)).astype(np.float32)


def test_bilateral_reduces_noise_and_keeps_the_step() -> None:
    truth, noisy = _step_plane(0.004)
    out = prepare_depth(noisy, min_depth=0.3, max_depth=4.0)
    assert out.dtype == np.float32 and out.shape == truth.shape
    before = float(np.std(noisy - truth))
    after = float(np.std(out - truth))
    assert after < 0.35 * before  # ~0.2x with the default 3 cm / 2 px
    # the step stays where it is: columns on either side keep their level to < 1 mm
    for col in (158, 159, 160, 161):
        assert abs(float(np.mean(out[:, col] - truth[:, col]))) < 1e-3
    # and no pixel is pulled between the two levels
    assert not np.any((out > 2.03) & (out < 2.12))


def test_invalid_pixels_are_neither_filled_nor_mixed_in() -> None:
    truth, noisy = _step_plane(0.004, seed=1)
    noisy[50:90, 40:80] = 0.0  # a hole
    noisy[::7, ::5] = np.nan  # scattered invalid pixels
    out = prepare_depth(noisy, min_depth=0.3, max_depth=4.0)
    valid = np.isfinite(noisy) & (noisy > 0)
    np.testing.assert_array_equal(out > 0, valid)
    rim = np.zeros_like(valid)
    rim[47:93, 37:83] = True
    rim &= valid  # pixels right beside the hole
    assert abs(float(np.mean(out[rim] - truth[rim]))) < 1e-3


def test_depth_range_and_no_filter() -> None:
    _, noisy = _step_plane(0.004)
    out = prepare_depth(noisy, min_depth=0.3, max_depth=2.1, bilateral_sigma_depth=0.0)
    np.testing.assert_array_equal(out[:, :160], noisy[:, :160])
    assert not out[:, 160:].any()  # 2.15 m is beyond max_depth
    with pytest.raises(ValidationError, match=r"`max_depth` \(1 m\) must exceed `min_depth`"):
        prepare_depth(noisy, min_depth=2.0, max_depth=1.0)
    with pytest.raises(ValidationError, match=r"non-empty \(h, w\) image"):
        prepare_depth(np.zeros((4, 4, 3)), min_depth=0.1, max_depth=1.0)


def test_intensity() -> None:
    color = np.zeros((2, 3, 3), dtype=np.uint8)
    color[0, 0] = (255, 255, 255)
    color[0, 1] = (255, 0, 0)
    color[1, 2] = (0, 0, 255)
    grey = intensity_of(color)
    assert grey.dtype == np.float32 and grey.shape == (2, 3)
    np.testing.assert_allclose(grey[0, :2], [1.0, 0.299], atol=1e-6)
    np.testing.assert_allclose(grey[1, 2], 0.114, atol=1e-6)
    assert grey[1, 0] == 0.0


def test_register_color_exact_for_an_offset_camera() -> None:
    """Colour camera 4 cm to the right, plane at 2 m: colour pixel = depth pixel + 10 px."""
    rng = np.random.default_rng(2)
    depth_cam = Camera(320, 240, K)
    color_cam = Camera(320, 240, K, t=[-0.04, 0.0, 0.0])  # x_colour = x_depth - 0.04 m
    depth = np.full((240, 320), 2.0, dtype=np.float32)
    depth[100:110, 50:60] = 0.0
    color = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    out, seen = register_color(color, depth, depth_cam, color_cam, return_valid=True)
    # u_colour = u - 500 * 0.04 / 2 = u - 10
    np.testing.assert_array_equal(out[:, 10:][seen[:, 10:]], color[:, :-10][seen[:, 10:]])
    assert seen[:, 10:].sum() == 240 * 310 - 100  # all but the hole
    assert not seen[:, :10].any() and not out[:, :10].any()  # outside the colour image
    assert not seen[100:110, 50:60].any()


def _bilinear(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    a, b = (u - u0)[:, None], (v - v0)[:, None]
    im = image.astype(np.float64)
    return (
        (1 - a) * (1 - b) * im[v0, u0]
        + a * (1 - b) * im[v0, u0 + 1]
        + (1 - a) * b * im[v0 + 1, u0]
        + a * b * im[v0 + 1, u0 + 1]
    )


def test_register_color_other_resolution_and_subpixel_shift() -> None:
    """A 2x colour camera 3 cm right and 1 cm down of a tilted plane: every depth pixel gets
    the bilinear colour at its exact projection."""
    rng = np.random.default_rng(3)
    depth_cam = Camera(320, 240, K)
    K2 = [[1000.0, 0, 319.5], [0, 1000.0, 239.5], [0, 0, 1]]
    color_cam = Camera(640, 480, K2, t=[-0.03, -0.01, 0.0])
    v, u = np.mgrid[0:240, 0:320].astype(np.float64)
    z = 1.5 + 0.002 * u  # a plane tilted about the y axis
    color = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    out, seen = register_color(color, z.astype(np.float32), depth_cam, color_cam, return_valid=True)
    zf = z.astype(np.float32).astype(np.float64)
    x, y = (u - 159.5) / 500 * zf, (v - 119.5) / 500 * zf
    uu = 1000 * (x - 0.03) / zf + 319.5
    vv = 1000 * (y - 0.01) / zf + 239.5
    inside = (uu >= 0) & (uu < 639) & (vv >= 0) & (vv < 479)
    assert inside.sum() > 0.6 * inside.size
    assert seen[inside].all()
    want = _bilinear(color, uu[inside], vv[inside])
    assert np.abs(out[inside].astype(np.float64) - want).max() <= 1.0  # remap's fixed point
    outside = (uu < -0.5) | (uu >= 639.5) | (vv < -0.5) | (vv >= 479.5)
    assert outside.any() and not seen[outside].any() and not out[outside].any()


def _reprojection_gap(source: object, a: int, b: int, sigma: float) -> float:
    """Median |z_b(project(frame a)) - z| (m) of two posed frames after prepare_depth."""
    from meshwright.io.rgbd_folder import RGBDSource

    assert isinstance(source, RGBDSource)
    da = prepare_depth(source.read_depth(a), min_depth=0.2, max_depth=4.0,
                       bilateral_sigma_depth=sigma)  # fmt: skip
    db = prepare_depth(source.read_depth(b), min_depth=0.2, max_depth=4.0,
                       bilateral_sigma_depth=sigma)  # fmt: skip
    Kd = source.camera.K
    v, u = np.mgrid[0 : da.shape[0] : 2, 0 : da.shape[1] : 2]
    z = da[v, u].astype(np.float64)
    m = z > 0
    pts = np.column_stack([
        (u[m] - Kd[0, 2]) / Kd[0, 0] * z[m], (v[m] - Kd[1, 2]) / Kd[1, 1] * z[m], z[m],
        np.ones(int(m.sum())),
    ])  # fmt: skip
    pa, pb = source.pose(a), source.pose(b)
    assert pa is not None and pb is not None
    q = pts @ (np.linalg.inv(pb) @ pa).T
    ub = np.round(Kd[0, 0] * q[:, 0] / q[:, 2] + Kd[0, 2]).astype(int)
    vb = np.round(Kd[1, 1] * q[:, 1] / q[:, 2] + Kd[1, 2]).astype(int)
    ok = (ub >= 0) & (ub < da.shape[1]) & (vb >= 0) & (vb < da.shape[0])
    gap = db[vb[ok], ub[ok]] - q[ok, 2]
    gap = gap[(db[vb[ok], ub[ok]] > 0) & (np.abs(gap) < 0.05)]
    return float(np.median(np.abs(gap)))


@pytest.mark.slow
def test_bilateral_makes_real_frames_agree(data_dir: Path) -> None:
    """Redwood (ICL-NUIM, simulated Kinect noise, exact poses): two consecutive frames agree
    to ~5 mm raw and ~1.7 mm filtered (median depth gap after reprojection)."""
    from meshwright.io.rgbd_folder import open_rgbd_folder

    folder = data_dir / "rgbd/redwood_livingroom1_5frames"
    assert folder.is_dir(), (
        "redwood_livingroom1_5frames not in the data folder"
    )  # part of ../shared/data
    source = open_rgbd_folder(folder)
    for a, b in ((0, 1), (3, 4)):
        raw = _reprojection_gap(source, a, b, 0.0)
        filtered = _reprojection_gap(source, a, b, 0.03)
        assert raw > 0.003 and filtered < 0.5 * raw
