"""Reader speed against the reference libraries on the same files, same run.

Run: ``.venv/bin/python benchmarks/bench_io.py [DATA_DIR]`` (default ``../shared/data``).
Prints, per file, the best-of-5 wall time of meshwright's reader and of the reference reader
(Open3D for PLY/PCD point clouds, trimesh for OBJ meshes, numpy.loadtxt for XYZ) and the ratio
meshwright / reference (< 1 means meshwright is faster).
"""

from __future__ import annotations

import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def best_of(fn: Callable[[], Any], repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    import open3d as o3d
    import trimesh

    from meshwright.io import load

    data = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared" / "data"
    cases: list[tuple[str, Path, Callable[[Path], Any]]] = [
        ("ply ascii", data / "scans/stanford_bunny/bun000.ply", o3d.io.read_point_cloud),
        (
            "ply mesh",
            data / "scans/stanford_bunny/reconstruction/bun_zipper.ply",
            o3d.io.read_triangle_mesh,
        ),
        ("pcd binary", data / "scans/open3d_fragments/cloud_bin_0.pcd", o3d.io.read_point_cloud),
        (
            "pcd compressed",
            data / "scans/pcl/table_scene_mug_stereo_textured.pcd",
            o3d.io.read_point_cloud,
        ),
        (
            "obj",
            data / "meshes/common3d/stanford-bunny.obj",
            lambda p: trimesh.load(p, process=False),
        ),
        (
            "xyz",
            data / "scans/known_geometry/Gym_Ball_iPad_1.xyz",
            lambda p: np.genfromtxt(p, invalid_raise=False),
        ),
    ]
    print(f"{'case':<16} {'file':<40} {'meshwright s':>13} {'reference s':>12} {'ratio':>7}")
    for name, path, reference in cases:
        if not path.exists():
            print(f"{name:<16} {path.name:<40} missing")
            continue
        ours = best_of(lambda p=path: load(p))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = best_of(lambda p=path, r=reference: r(str(p)))
        print(f"{name:<16} {path.name:<40} {ours:>13.4f} {ref:>12.4f} {ours / ref:>7.2f}")


if __name__ == "__main__":
    main()
