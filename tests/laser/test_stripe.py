"""Laser stripe extraction: subpixel accuracy against known centres, real images, bad input."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.laser import StripePoints, extract_stripes

H, W = 240, 320
X = np.arange(W, dtype=np.float64)


def _centre(x: np.ndarray, offset: float = 0.0) -> np.ndarray:
    return 100.3 + offset + 0.15 * x + 6.0 * np.sin(x / 40.0)


def _render(
    noise: float, *, offsets=(0.0,), width=2.0, amp=150.0, seed=0, blur=6.0, tex=30.0
) -> np.ndarray:
    """Gaussian-profile lines of known subpixel centre on an ambient gradient and a checker
    texture (blurred by ``blur`` px; 0 = sharp), with sensor noise, uint8."""
    rng = np.random.default_rng(seed)
    yy = np.arange(H, dtype=np.float64)[:, None]
    tex = tex * (((yy // 24) + (X[None, :] // 24)) % 2)
    img = (
        30.0 + 0.1 * yy + 0.05 * X[None, :] + (cv2.GaussianBlur(tex, (0, 0), blur) if blur else tex)
    )
    for o in offsets:
        img = img + amp * np.exp(-0.5 * ((yy - _centre(X, o)[None, :]) / width) ** 2)
    img = img + rng.normal(0.0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def _errors(sp: StripePoints, offset: float = 0.0) -> np.ndarray:
    """Distance across the line of each found centre from the true curve, pixels."""
    u, v = sp.uv.T
    slope = 0.15 + 6.0 / 40.0 * np.cos(u / 40.0)
    return (v - _centre(u, offset)) / np.sqrt(1.0 + slope**2)


@pytest.mark.parametrize("method", ["gaussian", "centroid", "steger"])
def test_subpixel_centres_on_textured_background(method: str) -> None:
    sp = extract_stripes(_render(3.0), method=method)
    assert sp.direction == "columns"
    assert len(sp) >= 0.95 * W
    rms = float(np.sqrt(np.mean(_errors(sp) ** 2)))
    assert rms < 0.1, rms
    assert np.all((sp.confidence >= 0) & (sp.confidence <= 1))
    assert np.all(sp.stripe == 0)


@pytest.mark.parametrize("method", ["gaussian", "centroid", "steger"])
def test_sigma_matches_the_noise_scatter(method: str) -> None:
    errs = [_errors(extract_stripes(_render(5.0, tex=0.0, seed=s), method=method)) for s in (1, 2)]
    sps = extract_stripes(_render(5.0, tex=0.0, seed=1), method=method)
    rms = float(np.sqrt(np.mean(np.concatenate(errs) ** 2)))
    assert 0.5 < rms / float(np.median(sps.sigma)) < 2.0, (rms, np.median(sps.sigma))


def test_fits_beat_centroid_under_noise() -> None:
    rms = {}
    for m in ("gaussian", "centroid", "steger"):
        errs = [_errors(extract_stripes(_render(8.0, seed=s), method=m)) for s in range(3)]
        rms[m] = float(np.sqrt(np.mean(np.concatenate(errs) ** 2)))
    assert rms["gaussian"] < rms["centroid"], rms
    assert rms["steger"] < rms["centroid"], rms


def test_vertical_line_is_read_per_row() -> None:
    img = np.ascontiguousarray(_render(2.0).T)
    sp = extract_stripes(img, method="gaussian")
    assert sp.direction == "rows"
    swapped = StripePoints(sp.uv[:, ::-1], sp.sigma, sp.confidence, sp.stripe)
    assert np.sqrt(np.mean(_errors(swapped) ** 2)) < 0.1


def test_two_stripes_separated_and_assigned() -> None:
    img = _render(3.0, offsets=(0.0, 70.0))
    sp = extract_stripes(img, max_stripes=2)
    for j, off in enumerate((0.0, 70.0)):
        part = sp.select(sp.stripe == j)
        assert len(part) >= 0.9 * W
        assert np.sqrt(np.mean(_errors(part, off) ** 2)) < 0.1
    assert np.sum(sp.stripe == -1) < 0.05 * W


def test_colour_channel_auto_picks_the_laser() -> None:
    grey = _render(2.0, amp=0.0)
    line = _render(2.0, amp=120.0, seed=1)
    rgb = np.stack([grey, line, grey], axis=2)  # green laser
    sp = extract_stripes(rgb)
    assert sp.channel == "green"
    assert np.sqrt(np.mean(_errors(sp) ** 2)) < 0.1


def test_background_frame_removes_the_scene() -> None:
    # A sharp texture under the line biases every estimator (the top-hat cannot tell a step
    # under the peak from the peak); the frame without the laser removes it.
    scene = _render(0.0, amp=0.0, blur=0.0)
    bright = np.zeros_like(scene)
    bright[20:23, :] = 200  # a thin bright scene feature (not the laser)
    bg = np.clip(scene.astype(int) + bright, 0, 255).astype(np.uint8)
    img = np.clip(_render(2.0, blur=0.0).astype(int) + bright, 0, 255).astype(np.uint8)
    for m in ("gaussian", "centroid", "steger"):
        sp = extract_stripes(img, background=bg, method=m)
        assert len(sp) >= 0.95 * W
        assert np.sqrt(np.mean(_errors(sp) ** 2)) < 0.1, m


def test_image_without_stripe_finds_nothing() -> None:
    sp = extract_stripes(_render(3.0, amp=0.0))
    assert len(sp) < 0.02 * W


@pytest.mark.parametrize(
    ("image", "message"),
    [
        ("light0.jpg", "must be an image array"),
        (np.zeros((0, 0), np.uint8), "empty or too small"),
        (np.zeros((20, 20), bool), "integer or floating dtype"),
        (np.zeros((20, 20), complex), "integer or floating dtype"),
        (np.zeros((20, 20, 2), np.uint8), "grey (h, w) or colour"),
        (np.full((20, 20), np.nan), "NaN or infinite"),
    ],
)
def test_bad_input(image: object, message: str) -> None:
    with pytest.raises(ValidationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        extract_stripes(image)


def test_bad_options() -> None:
    img = _render(2.0)
    with pytest.raises(ValidationError, match="`method` must be gaussian, centroid or steger"):
        extract_stripes(img, method="fft")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="needs a colour image"):
        extract_stripes(img, channel="red")
    with pytest.raises(ValidationError, match="`background` has shape"):
        extract_stripes(img, background=img[:100])
    with pytest.raises(ValidationError, match="`max_stripes` must be an integer >= 1"):
        extract_stripes(img, max_stripes=0)


def _read(path: Path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


def _smooth_share(sp: StripePoints, tol: float = 0.3) -> float:
    """Share of points within ``tol`` px of a local quadratic through their +-10 px neighbours."""
    u, v = (sp.uv if sp.direction == "columns" else sp.uv[:, ::-1]).T
    o = np.argsort(u)
    u, v = u[o], v[o]
    ok = []
    for i in range(len(u)):
        m = np.abs(u - u[i]) <= 10
        if m.sum() >= 8:
            p = np.polyfit(u[m] - u[i], v[m], 2)
            ok.append(abs(v[i] - p[-1]) < tol)
    return float(np.mean(ok))


@pytest.mark.slow
def test_real_green_line_turntable(data_dir: Path) -> None:
    folder = data_dir / "laser" / "turntable_scanner" / "scan_frames_every2nd"
    for name in ("step_num1.jpg", "step_num101.jpg"):
        sp = extract_stripes(_read(folder / name), method="steger")
        assert sp.direction == "rows"
        assert sp.channel in ("green", "grey")
        assert len(sp) > 300
        assert _smooth_share(sp) > 0.8


@pytest.mark.slow
def test_real_red_line_on_circle_grid(data_dir: Path) -> None:
    root = data_dir / "laser" / "line_laser_plane_calib"
    for k in (0, 5):
        img = _read(root / "light_picture" / f"light{k}.jpg")
        bg = _read(root / "calib_picture" / f"calib{k}.jpg")
        sp = extract_stripes(img, background=bg, method="steger")
        assert sp.direction == "columns"
        assert len(sp) > 400
        assert _smooth_share(sp) > 0.8
        # The same pose without the laser, minus itself: nothing at all on the board.
        assert len(extract_stripes(bg, background=bg)) == 0


@pytest.fixture(scope="module")
def sphere_scan():
    from meshwright.synth import laser_scan, laser_sensor, sphere_scene

    sensor = laser_sensor(width=480, height=360, fx=1050.0)
    return laser_scan(sphere_scene(), sensor, n_images=5, noise=2.0, seed=0)


@pytest.mark.parametrize("method", ["gaussian", "centroid", "steger"])
def test_synthetic_scan_against_projected_truth(sphere_scan, method: str) -> None:
    """Stripe images of a sphere (synth.laser): centres against the exact stripe pixels."""
    errs = []
    for k in (1, 2, 3):
        sp = extract_stripes(sphere_scan.images[k], method=method)
        assert sp.direction == "rows"
        p = sphere_scan.pixels[k][np.argsort(sphere_scan.pixels[k][:, 1])]
        u, v = sp.uv.T
        inside = (v > p[0, 1]) & (v < p[-1, 1])
        assert inside.sum() > 80
        errs.append(u[inside] - np.interp(v[inside], p[:, 1], p[:, 0]))
    e = np.abs(np.concatenate(errs))
    assert np.median(e) < 0.05, np.median(e)
    assert np.percentile(e, 90) < 0.15, np.percentile(e, 90)


@pytest.mark.slow
def test_real_red_line_without_background_follows_the_colour(data_dir: Path) -> None:
    """No background frame: the red laser found by its colour, its centres where the
    background-subtracted extraction puts them (median over the 12 poses)."""
    root = data_dir / "laser" / "line_laser_plane_calib"
    agree = []
    for k in range(12):
        img = _read(root / "light_picture" / f"light{k}.jpg")
        bg = _read(root / "calib_picture" / f"calib{k}.jpg")
        a = extract_stripes(img, method="steger")
        b = extract_stripes(img, background=bg, method="steger")
        assert a.direction == "columns"
        pos = np.full(img.shape[1] + 1, np.nan)
        pos[np.round(b.uv[:, 0]).astype(int)] = b.uv[:, 1]
        d = np.abs(a.uv[:, 1] - pos[np.round(a.uv[:, 0]).astype(int)])
        agree.append(np.mean(d[np.isfinite(d)] < 1.0))
    assert np.median(agree) > 0.8, agree
