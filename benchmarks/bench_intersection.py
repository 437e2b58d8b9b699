"""Forward ray intersection throughput (points per second), same input, same run.

Run: ``.venv/bin/python benchmarks/bench_intersection.py [N_POINTS]`` (default 1,000,000).

For 3, 4 and 5 views of N synthetic points (1280x960 cameras on a 120 deg arc, 0.5 px noise,
every point seen by every view) it times, best of 3:

- ``intersect_dense``: meshwright's vectorised seed-000 intersection with per-point covariance,
  sigma0 and residuals, on 1 and on 2 threads;
- ``intersect``: the same from an ``Observations`` list (the general path), 2 threads;
- a per-point Python loop of the same Gauss-Newton iteration (numpy per point, on 2,000
  points, extrapolated);
- OpenCV ``cv2.triangulatePoints``: linear, two views only (the first two), no precision.

and prints points per second and the ratios. A final line times 4 views with strong lens
distortion (``k1 = -0.35``), where the observations are first undistorted by Newton iteration.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.observations import Observations
from meshwright.geometry.intersection import intersect, intersect_dense
from meshwright.synth import intrinsics, orbit_cameras


def best_of(fn: Callable[[], Any], repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def per_point_loop(cams: Sequence[Camera], uv: np.ndarray) -> np.ndarray:
    """The seed's iteration, one point at a time (linear start, Gauss-Newton, Q)."""
    xy = np.stack([c.pixels_to_normalized(p) for c, p in zip(cams, uv, strict=True)])
    out = np.empty((uv.shape[1], 3 + 9 + 1))
    for j in range(uv.shape[1]):
        rows, rhs = [], []
        for c, (x, y) in zip(cams, xy[:, j], strict=True):
            rows += [x * c.R[2] - c.R[0], y * c.R[2] - c.R[1]]
            rhs += [c.t[0] - x * c.t[2], c.t[1] - y * c.t[2]]
        X = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
        for _ in range(10):
            A, l = [], []
            for c, (x, y) in zip(cams, xy[:, j], strict=True):
                p = c.R @ X + c.t
                xh, yh = p[0] / p[2], p[1] / p[2]
                A += [c.fx * (c.R[0] - xh * c.R[2]) / p[2], c.fy * (c.R[1] - yh * c.R[2]) / p[2]]
                l += [c.fx * (x - xh), c.fy * (y - yh)]
            Am, lv = np.array(A), np.array(l)
            Ninv = np.linalg.inv(Am.T @ Am)
            dx = Ninv @ (Am.T @ lv)
            v = Am @ dx - lv
            X = X + dx
            if np.abs(dx).max() < 1e-10:
                break
        out[j] = np.concatenate([X, (v @ v / (2 * len(cams) - 3) * Ninv).ravel(), [v @ v]])
    return out


def opencv_two_view(cams: Sequence[Camera], uv: np.ndarray) -> np.ndarray:
    import cv2

    Xh = cv2.triangulatePoints(cams[0].P, cams[1].P, uv[0].T.copy(), uv[1].T.copy())
    return (Xh[:3] / Xh[3]).T


def scene(
    n_views: int, n: int, dist: Sequence[float] | None = None, seed: int = 0
) -> tuple[list[Camera], np.ndarray, np.ndarray]:
    cam = intrinsics(1280, 960, hfov_deg=70, dist=dist)
    cams = [
        c.replace(name=f"view{i}")
        for i, c in enumerate(
            orbit_cameras(cam, (0, 0, 0), n=n_views, distance=3.0, elevation_deg=30, sweep_deg=120)
        )
    ]
    rng = np.random.default_rng(seed)
    X = rng.uniform(-0.5, 0.5, (n, 3))
    uv = np.stack([c.project(X) for c in cams]) + rng.normal(0.0, 0.5, (n_views, n, 2))
    return cams, X, uv


def main() -> None:
    import cv2

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    n_loop = 2000
    print(f"{n:,} points, 0.5 px noise; points per second (best of 3)")
    header = (
        f"{'views':>5} {'dense 1 thr':>12} {'dense 2 thr':>12} {'Observations':>12} "
        f"{'py loop':>10} {'cv2 2-view':>11} {'vs loop':>8} {'vs cv2':>7} {'rms px':>7}"
    )
    print(header)
    for n_views in (3, 4, 5):
        cams, X, uv = scene(n_views, n)
        t1 = best_of(lambda cams=cams, uv=uv: intersect_dense(cams, uv, workers=1))
        t2 = best_of(lambda cams=cams, uv=uv: intersect_dense(cams, uv, workers=2))
        obs = Observations.from_arrays(uv, camera_names=[c.name for c in cams])
        to = best_of(lambda cams=cams, obs=obs: intersect(cams, obs, workers=2))
        tl = best_of(lambda cams=cams, uv=uv: per_point_loop(cams, uv[:, :n_loop]), 1) / n_loop * n
        tc = best_of(lambda cams=cams, uv=uv: opencv_two_view(cams, uv))
        res = intersect_dense(cams, uv, workers=2)
        loop = per_point_loop(cams, uv[:, :200])
        assert np.allclose(loop[:, :3], res.points[:200], rtol=0, atol=1e-9)
        assert np.allclose(loop[:, 3:12].reshape(-1, 3, 3), res.covariance[:200], rtol=1e-6)
        assert np.abs(opencv_two_view(cams, uv) - X).max() < 0.1
        print(
            f"{n_views:>5} {n / t1:>12,.0f} {n / t2:>12,.0f} {n / to:>12,.0f} {n / tl:>10,.0f} "
            f"{n / tc:>11,.0f} {tl / t2:>7.0f}x {tc / t2:>6.2f}x {res.rms:>7.3f}"
        )
    cams, X, uv = scene(4, n, dist=(-0.35, 0.15, 0.002, -0.001, 0.0))
    td = best_of(lambda: intersect_dense(cams, uv, workers=2))
    print(f"4 views, strong distortion (Newton undistortion included), 2 threads: {n / td:,.0f}")
    print(f"opencv {cv2.__version__}, numpy {np.__version__}")


if __name__ == "__main__":
    main()
