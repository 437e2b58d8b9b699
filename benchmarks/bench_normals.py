"""Normal estimation speed and agreement against Open3D on the same input, same run.

Run: ``.venv/bin/python benchmarks/bench_normals.py [N]`` (default 1,000,000 points).
Input: N points sampled on meshwright.synth's default scene (a ground disc with objects).
Prints the best-of-3 wall time of :func:`meshwright.cloud.normals.estimate_normals` (k = 20,
with curvature) and of Open3D's ``estimate_normals(KDTreeSearchParamKNN(20))``, the ratio
meshwright / Open3D (< 1: meshwright is faster), and the median / 99th percentile angle between
the two results (sign ignored). Then consistent orientation on 20k points: meshwright's MST
propagation against Open3D's ``orient_normals_consistent_tangent_plane(10)``, with the fraction
of normals agreeing with the scene's ground-truth sign.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def best_of(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", a, b)), 0.0, 1.0)))


def main() -> None:
    import open3d as o3d

    from meshwright.cloud.normals import estimate_normals, orient_normals_consistent
    from meshwright.synth.scene import default_scene

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    truth = default_scene().sample_surface(n, seed=0)
    bare = truth.replace(normals=None)
    assert truth.normals is not None

    t_ours, ours = best_of(lambda: estimate_normals(bare, k=20))

    def open3d_normals() -> np.ndarray:
        pcd = bare.to_open3d()
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(20))
        return np.asarray(pcd.normals)

    t_o3d, theirs = best_of(open3d_normals)
    ang = _angles(ours.normals, theirs)
    truth_err = _angles(ours.normals, truth.normals)
    print(f"normals k=20 on {n} points")
    print(f"  meshwright {t_ours:7.3f} s   open3d {t_o3d:7.3f} s   ratio {t_ours / t_o3d:.2f}")
    print(f"  angle to open3d: median {np.median(ang):.2e} deg, p99 {np.percentile(ang, 99):.2e}")
    print(f"  angle to ground truth: median {np.median(truth_err):.3f} deg")

    m = 20_000
    small = default_scene().sample_surface(m, seed=1)
    true_normals = small.normals
    assert true_normals is not None
    est = estimate_normals(small.replace(normals=None), k=20)
    t_ours, oriented = best_of(lambda: orient_normals_consistent(est, k=10), repeat=1)

    def open3d_orient() -> np.ndarray:
        pcd = est.to_open3d()
        pcd.orient_normals_consistent_tangent_plane(10)
        return np.asarray(pcd.normals)

    t_o3d, o3d_oriented = best_of(open3d_orient, repeat=1)

    def agree(normals: np.ndarray) -> float:
        dots = np.einsum("ij,ij->i", normals, true_normals)
        frac = float(np.mean(dots > 0))
        return max(frac, 1.0 - frac)  # one global flip is allowed

    print(f"consistent orientation on {m} points")
    print(f"  meshwright {t_ours:7.3f} s   open3d {t_o3d:7.3f} s   ratio {t_ours / t_o3d:.2f}")
    print(
        f"  agreement with true signs: meshwright {agree(oriented.normals):.4f}, "
        f"open3d {agree(o3d_oriented):.4f}"
    )


if __name__ == "__main__":
    main()
