"""Voxel down-sampling and outlier removal against Open3D on the same 1M points, same run.

Run: ``.venv/bin/python benchmarks/bench_cloud_filters.py [n_points]``.
Input: ``n`` points (default 1,000,000) sampled on the synthetic default scene (metres) with
colours and normals. For each operation it prints the best-of-3 wall time of meshwright and of
Open3D and their ratio (Open3D time / meshwright time: > 1 means meshwright is faster), and
checks that both give the same output size. Open3D's time includes nothing but its call (the
conversion ``to_open3d`` is done once beforehand), meshwright's includes building the output
``PointCloud``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from meshwright.cloud.downsample import voxel_downsample
from meshwright.cloud.outliers import remove_radius, remove_statistical
from meshwright.synth import default_scene


def best_of(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    best, result = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main(n: int) -> None:
    cloud = default_scene().sample_surface(n, seed=0)
    o3d_cloud = cloud.to_open3d()
    print(f"{n} points, default scene (m), colours + normals")
    print(f"{'operation':<34}{'meshwright s':>14}{'open3d s':>12}{'ratio':>8}  sizes")
    rows: list[tuple[str, Callable[[], int], Callable[[], int]]] = []

    def ours_voxel(v: float) -> Callable[[], int]:
        return lambda: len(voxel_downsample(cloud, v)[0])

    def open3d_voxel(v: float) -> Callable[[], int]:
        return lambda: len(o3d_cloud.voxel_down_sample(v).points)

    for voxel in (0.002, 0.005, 0.02):
        rows.append(
            (f"voxel_downsample {voxel * 1000:g} mm", ours_voxel(voxel), open3d_voxel(voxel))
        )
    small = cloud.select(np.arange(min(n, 200_000)))
    o3d_small = small.to_open3d()
    rows.append(
        (
            f"statistical k=20 ({len(small)} pts)",
            lambda: int(remove_statistical(small, k=20, std_ratio=2.0)[1].sum()),
            # Open3D counts the point itself among its neighbours: k + 1 matches ours
            lambda: len(o3d_small.remove_statistical_outlier(21, 2.0)[1]),
        )
    )
    rows.append(
        (
            f"radius 5 mm, 4 nbrs ({len(small)} pts)",
            lambda: int(remove_radius(small, 0.005, min_neighbors=4)[1].sum()),
            # Open3D counts other points only, as meshwright does
            lambda: len(o3d_small.remove_radius_outlier(4, 0.005)[1]),
        )
    )
    for name, ours, theirs in rows:
        t_ours, n_ours = best_of(ours)
        t_theirs, n_theirs = best_of(theirs)
        print(
            f"{name:<34}{t_ours:>14.3f}{t_theirs:>12.3f}{t_theirs / t_ours:>8.2f}  "
            f"{n_ours} / {n_theirs}"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000)
