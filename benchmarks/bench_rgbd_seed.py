"""The Kinect thesis' tables 2 and 3 on synthetic scans of its objects and rooms (seed 001).

Run: ``.venv/bin/python benchmarks/bench_rgbd_seed.py [NAME ...]`` (default: all five).

Input: :mod:`meshwright.synth.seed_objects`: a chair (1 scan), a bucket (3 scans at 0, 135 and
225 deg), a sofa (4 scans), room 1 (2 scans) and room 2 (3 scans) at the thesis' sizes, 640 x
480 Kinect v1 frames with depth noise, true poses (the thesis placed its scans by hand; the
RGB-D pipeline tracks them). Rendering and back-projection are not timed.

Timed: :func:`meshwright.rgbd.seed_model.seed_model` from the posed clouds (the frames'
back-projection is printed beside it) to the coloured
mesh (stitch, grid down-sampling, depth threshold and statistical outliers, isolation in object
mode, 2.5D Delaunay, triangles removed by normal and long edge), best of 2, on this machine's
2 cores, against the thesis' MATLAB runtimes. Objects at the default 7 mm grid (the thesis kept
18-20 % of the points), rooms at 3 mm (the thesis kept 93 % and 69 %: "down sampled a bit").

Accuracy (which the thesis does not give): the distance from 50,000 points spread over the
seed mesh to the true scene surface (median, 95th percentile), and the coverage: the share of
the object surface the scans saw (exact depth of the object's pixels) lying within 1 cm of the
mesh. Each sample is run the thesis' way (one 2.5D Delaunay of the stitched cloud on its
best-fit base plane) and per view (each scan triangulated in its own image, then joined).
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

ROOM_VOXEL = 0.003  # metres
REPEAT = 2


def _scan_clouds(name: str) -> tuple[Any, list[Any]]:
    from meshwright.rgbd.clouds import frame_to_pointcloud
    from meshwright.synth.seed_objects import seed_scan

    s = seed_scan(name, seed=0)
    clouds = [frame_to_pointcloud(f, frame_index=i) for i, f in enumerate(s.sequence.frames)]
    return s, clouds


def _seen_surface(s: Any) -> np.ndarray:
    """Exact points of what the scans saw of the model (object parts, or everything)."""
    from meshwright.rgbd.clouds import frame_to_pointcloud

    pts = []
    for i, f in enumerate(s.sequence.frames):
        labels = s.sequence.labels[i]
        mine = np.isin(labels, s.object_parts) if s.object_parts else labels >= 0
        depth = np.where(mine & (f.depth > 0), s.sequence.depth_clean[i], 0.0)
        pts.append(frame_to_pointcloud(f.replace(depth=depth)).points)
    out = np.concatenate(pts)
    rng = np.random.default_rng(0)
    return out[rng.choice(len(out), min(len(out), 30000), replace=False)]


def run(name: str, triangulation: str) -> dict[str, Any]:
    from meshwright.evaluate.distances import point_to_mesh_distances
    from meshwright.rgbd.clouds import frame_to_pointcloud
    from meshwright.rgbd.seed_model import DEFAULT_VOXEL, seed_model
    from meshwright.surface.deviation import sample_surface_points

    s, clouds = _scan_clouds(name)
    t0 = time.perf_counter()
    for i, f in enumerate(s.sequence.frames):
        frame_to_pointcloud(f, frame_index=i)
    backproject = time.perf_counter() - t0
    obj = s.row.kind == "object"
    voxel = DEFAULT_VOXEL if obj else ROOM_VOXEL
    best, mesh, info = np.inf, None, {}
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        mesh, info = seed_model(
            clouds, voxel=voxel, object_mode=obj, poses=s.poses, triangulation=triangulation
        )
        best = min(best, time.perf_counter() - t0)
    assert mesh is not None
    truth = s.scene.mesh(0.005)
    d = point_to_mesh_distances(sample_surface_points(mesh, 50000, seed=1), truth)
    cover = float(np.mean(point_to_mesh_distances(_seen_surface(s), mesh) < 0.01))
    return {
        "name": name,
        "row": s.row,
        "voxel": voxel,
        "info": info,
        "time": best,
        "backproject": backproject,
        "median": float(np.median(d)),
        "p95": float(np.percentile(d, 95)),
        "coverage": cover,
    }


def main() -> None:
    from meshwright.synth.seed_objects import NAMES, thesis_dimensions_text

    names = sys.argv[1:] or list(NAMES)
    _scan_clouds("chair")  # warm-up: numba compilation, imports
    results = []
    for name in names:
        for tri in ("stitched", "per_view"):
            t0 = time.perf_counter()
            r = run(name, tri)
            r["triangulation"] = tri
            results.append(r)
            print(f"  {name} {tri}: done in {time.perf_counter() - t0:.1f} s (all included)")
    head = (
        f"{'sample':7s} {'mesh':9s} {'scans':>5s} {'size':>24s} {'raw pts':>15s} "
        f"{'sampled (share)':>26s} {'triangles':>17s} {'runtime s':>15s} {'ratio':>6s} "
        f"{'err med/p95 mm':>15s} {'cover':>6s}"
    )
    print("\nours / thesis (Kinect thesis tables 2 and 3); ratio = our runtime / thesis runtime")
    print(head)
    print("-" * len(head))
    for r in results:
        row, info = r["row"], r["info"]
        share = info["sampled_points"] / info["raw_points"]
        thesis_share = row.sampled_points / row.raw_points
        print(
            f"{r['name']:7s} {r['triangulation']:9s} {row.scans:5d} "
            f"{thesis_dimensions_text(row):>24s} "
            f"{info['raw_points']:7d}/{row.raw_points:7d} "
            f"{info['sampled_points']:7d}/{row.sampled_points:6d} "
            f"({100 * share:4.1f}/{100 * thesis_share:4.1f}%) "
            f"{info['triangles']:7d}/{row.triangles:6d} "
            f"{r['time']:6.2f}/{row.runtime_s:6.2f} {r['time'] / row.runtime_s:6.3f} "
            f"{1000 * r['median']:6.2f}/{1000 * r['p95']:6.2f}   {r['coverage']:6.3f}"
        )
    print("\nstages (s), best run:")
    for r in results:
        stages = ", ".join(f"{k} {v:.3f}" for k, v in r["info"]["stages_s"].items())
        stages += f" (frames to clouds, not in the runtime: {r['backproject']:.3f})"
        print(
            f"  {r['name']:7s} {r['triangulation']:9s} voxel {1000 * r['voxel']:.0f} mm: {stages}"
        )


if __name__ == "__main__":
    main()
