"""Laser stripe extraction time per image against a plain OpenCV/numpy baseline.

Run: ``.venv/bin/python benchmarks/bench_laser_stripe.py [DATA_DIR]`` (default ../shared/data).
Images: the 1920x1080 red-line images of ``laser/line_laser_plane_calib/light_picture`` and the
640x480 green-line frames of ``laser/turntable_scanner/scan_frames_every2nd``. For each size,
the best-of-3 mean time per image of :func:`meshwright.laser.extract_stripes` for each method
(channel and direction chosen automatically, and fixed), and of the baseline: grey image,
argmax per column (row), 7-pixel centre of mass around it. Printed as ms and as ratios to the
baseline.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from meshwright.laser import extract_stripes


def baseline(image: np.ndarray, rows: bool) -> np.ndarray:
    """Argmax per column (row for a vertical line) of the grey image, then a centroid."""
    g = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    if rows:
        g = np.ascontiguousarray(g.T)
    r = np.clip(np.argmax(g, axis=0), 3, g.shape[0] - 4)
    off = np.arange(-3, 4)
    v = g[r[:, None] + off[None, :], np.arange(g.shape[1])[:, None]]
    v = v - v.min(axis=1, keepdims=True)
    return r + (v @ off) / np.maximum(v.sum(axis=1), 1e-6)


def per_image(fn: Callable[[np.ndarray], object], images: list[np.ndarray]) -> float:
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for im in images:
            fn(im)
        best = min(best, (time.perf_counter() - t0) / len(images))
    return best


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parents[2] / "shared" / "data"
    sets = {
        "1920x1080 red line": (root / "laser/line_laser_plane_calib/light_picture", False),
        "640x480 green line": (root / "laser/turntable_scanner/scan_frames_every2nd", True),
    }
    for title, (folder, rows) in sets.items():
        paths = sorted(folder.glob("*.jpg"))[:12]
        images = [cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB) for p in paths]
        fixed = {"direction": "rows" if rows else "columns", "channel": "grey"}
        t_base = per_image(lambda im: baseline(im, rows), images)  # noqa: B023
        print(f"{title}: {len(images)} images; baseline argmax + centroid {t_base * 1e3:.1f} ms")
        for method in ("gaussian", "centroid", "steger"):
            t_auto = per_image(lambda im: extract_stripes(im, method=method), images)  # noqa: B023
            t_fix = per_image(lambda im: extract_stripes(im, method=method, **fixed), images)  # noqa: B023
            print(
                f"  {method:9s} auto {t_auto * 1e3:6.1f} ms ({t_auto / t_base:4.1f} x baseline)"
                f"   fixed channel/direction {t_fix * 1e3:6.1f} ms ({t_fix / t_base:4.1f} x)"
            )


if __name__ == "__main__":
    main()
