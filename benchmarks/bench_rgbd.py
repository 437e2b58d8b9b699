"""RGB-D tracking and fusion against Open3D on the same real Kinect frames, same run.

Run: ``.venv/bin/python benchmarks/bench_rgbd.py [--stretch 100] [--frames 200]`` (needs
``../shared/data``: ``rgbd/7scenes_redkitchen_400_599``, 200 frames 640x480 with poses).

For every stretch of ``--stretch`` consecutive frames (400-499, 500-599), without the given
poses:

1. meshwright: the RGB-D pipeline's tracking and fusion loop (frame-to-model ICP with a
   photometric term against the raycast of its TSDF, 8 mm voxels), then its loop closure;
2. Open3D hybrid RGB-D odometry (``compute_rgbd_odometry`` with
   ``RGBDOdometryJacobianFromHybridTerm``) chained frame to frame;
3. Open3D dense SLAM (``o3d.t.pipelines.slam``: frame-to-model against the TSDF raycast, 8 mm).

Each runs in its own process (peak memory = that process's maximum resident size). Prints the
ATE (RMS of the camera positions after aligning the first frame) and the relative pose error
per frame against the data set's poses, the frames per second of tracking + fusion, and the
ratios meshwright / best peer (ATE: below 1 is better; the issue's goal is <= 0.75).
Integration speed alone (given poses) is in ``bench_tsdf.py``.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "rgbd" / "7scenes_redkitchen_400_599"
VOXEL = 0.008
DEPTH_MAX = 4.0


def _truth(names: list[str]) -> np.ndarray:
    return np.stack([np.loadtxt(DATA / f"{n}.pose.txt") for n in names])


def _names(first: int, count: int) -> list[str]:
    return [f"frame-{i:06d}" for i in range(400 + first, 400 + first + count)]


def _ate(est: np.ndarray, ref: np.ndarray) -> float:
    A = ref[0] @ np.linalg.inv(est[0])
    al = np.einsum("ij,njk->nik", A, est)
    return float(np.sqrt(np.mean(np.sum((al[:, :3, 3] - ref[:, :3, 3]) ** 2, axis=1))))


def _rpe(est: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    t, r = [], []
    for k in range(len(est) - 1):
        e = np.linalg.inv(np.linalg.inv(ref[k]) @ ref[k + 1]) @ (np.linalg.inv(est[k]) @ est[k + 1])
        t.append(np.linalg.norm(e[:3, 3]))
        r.append(np.degrees(np.arccos(np.clip((np.trace(e[:3, :3]) - 1) / 2, -1, 1))))
    return float(np.sqrt(np.mean(np.square(t)))), float(np.sqrt(np.mean(np.square(r))))


def run_meshwright(first: int, count: int) -> dict[str, Any]:
    from meshwright.io.rgbd_folder import open_rgbd_folder
    from meshwright.pipelines.rgbd import RGBDConfig, _loop_closure
    from meshwright.pipelines.rgbd_fusion import track_and_fuse

    source = open_rgbd_folder(DATA, first=first, count=count)
    config = RGBDConfig(voxel=VOXEL, max_depth=DEPTH_MAX, render=False)
    warm = open_rgbd_folder(DATA, first=first, count=3)
    track_and_fuse(warm, config)  # compiles the kernels outside the timing
    t0 = time.perf_counter()
    fusion = track_and_fuse(source, config)
    seconds = time.perf_counter() - t0
    placed = {r.index: r.pose for r in fusion.placed() if r.pose is not None}
    closed, loops = _loop_closure(fusion, config, source)
    ids = sorted(placed)
    return {
        "poses": np.stack([placed[i] for i in ids]).tolist(),
        "closed": np.stack([closed[i] for i in ids]).tolist(),
        "ids": ids,
        "failed": sum(r.how == "failed" for r in fusion.records),
        "seconds": seconds,
        "loops": {k: v for k, v in loops.items() if isinstance(v, (int, float, bool))},
    }


def run_open3d_odometry(first: int, count: int) -> dict[str, Any]:
    import open3d as o3d

    intr = o3d.camera.PinholeCameraIntrinsic(640, 480, 585.0, 585.0, 320.0, 240.0)
    option = o3d.pipelines.odometry.OdometryOption()
    jac = o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm()

    def rgbd(name: str) -> Any:
        c = o3d.io.read_image(str(DATA / f"{name}.color.jpg"))
        d = o3d.io.read_image(str(DATA / f"{name}.depth.png"))
        return o3d.geometry.RGBDImage.create_from_color_and_depth(
            c, d, depth_scale=1000.0, depth_trunc=DEPTH_MAX, convert_rgb_to_intensity=True
        )

    names = _names(first, count)
    t0 = time.perf_counter()
    prev = rgbd(names[0])
    poses, failed = [np.eye(4)], 0
    for name in names[1:]:
        cur = rgbd(name)
        ok, T, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
            cur, prev, intr, np.eye(4), jac, option
        )
        if not ok:
            failed += 1
            T = np.eye(4)
        poses.append(poses[-1] @ T)
        prev = cur
    return {
        "poses": np.stack(poses).tolist(),
        "ids": list(range(count)),
        "failed": failed,
        "seconds": time.perf_counter() - t0,
    }


def run_open3d_slam(first: int, count: int) -> dict[str, Any]:
    import open3d as o3d
    import open3d.core as o3c

    device = o3c.Device("CPU:0")
    K = o3c.Tensor(np.array([[585.0, 0, 320.0], [0, 585.0, 240.0], [0, 0, 1]]), o3c.Dtype.Float64)
    T = o3c.Tensor(np.eye(4))
    model = o3d.t.pipelines.slam.Model(VOXEL, 16, 40000, T, device)
    names = _names(first, count)
    depth0 = o3d.t.io.read_image(str(DATA / f"{names[0]}.depth.png"))
    frame = o3d.t.pipelines.slam.Frame(depth0.rows, depth0.columns, K, device)
    raycast = o3d.t.pipelines.slam.Frame(depth0.rows, depth0.columns, K, device)
    poses, failed = [], 0
    t0 = time.perf_counter()
    for i, name in enumerate(names):
        depth = o3d.t.io.read_image(str(DATA / f"{name}.depth.png")).to(device)
        color = o3d.t.io.read_image(str(DATA / f"{name}.color.jpg")).to(device)
        frame.set_data_from_image("depth", depth)
        frame.set_data_from_image("color", color)
        if i > 0:
            try:
                result = model.track_frame_to_model(frame, raycast, 1000.0, DEPTH_MAX, 0.07)
                T = T @ result.transformation
            except RuntimeError:
                failed += 1
        poses.append(T.cpu().numpy())
        model.update_frame_pose(i, T)
        model.integrate(frame, 1000.0, DEPTH_MAX, 8.0)
        model.synthesize_model_frame(raycast, 1000.0, 0.1, DEPTH_MAX, 8.0, False)
    return {
        "poses": np.stack(poses).tolist(),
        "ids": list(range(count)),
        "failed": failed,
        "seconds": time.perf_counter() - t0,
    }


RUNNERS = {
    "meshwright": run_meshwright,
    "open3d_hybrid_odometry": run_open3d_odometry,
    "open3d_dense_slam": run_open3d_slam,
}


def _child(name: str, first: int, count: int) -> None:
    out = RUNNERS[name](first, count)
    out["peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print("RESULT " + json.dumps(out))


def _spawn(name: str, first: int, count: int) -> dict[str, Any]:
    res = subprocess.run(
        [sys.executable, __file__, "--child", name, "--first", str(first), "--count", str(count)],
        capture_output=True,
        text=True,
        check=False,
    )
    for line in res.stdout.splitlines():
        if line.startswith("RESULT "):
            return dict(json.loads(line[7:]))
    raise RuntimeError(f"{name} failed:\n{res.stderr[-3000:]}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--stretch", type=int, default=100)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--child")
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--count", type=int, default=100)
    args = ap.parse_args()
    if args.child:
        _child(args.child, args.first, args.count)
        return
    print(f"7-Scenes RedKitchen, {args.frames} frames 640x480, stretches of {args.stretch}")
    for first in range(0, args.frames - args.stretch + 1, args.stretch):
        names = _names(first, args.stretch)
        truth = _truth(names)
        print(f"\nframes {400 + first}-{400 + first + args.stretch - 1}")
        ates = {}
        for name in RUNNERS:
            r = _spawn(name, first, args.stretch)
            ids = r["ids"]
            est = np.asarray(r["poses"])
            ate = _ate(est, truth[ids])
            rpe_t, rpe_r = _rpe(est, truth[ids])
            ates[name] = ate
            fps = args.stretch / r["seconds"]
            line = (
                f"  {name:24s} ATE {100 * ate:5.2f} cm  RPE {1000 * rpe_t:5.1f} mm "
                f"{rpe_r:5.2f} deg  failed {r['failed']:3d}  {fps:5.1f} frames/s  "
                f"peak {r['peak_mib']:6.0f} MiB"
            )
            if "closed" in r:
                closed = np.asarray(r["closed"])
                line += f"  (after loop closure ATE {100 * _ate(closed, truth[ids]):5.2f} cm)"
            print(line)
        best = min(ates["open3d_hybrid_odometry"], ates["open3d_dense_slam"])
        print(f"  ATE ratio meshwright / best peer: {ates['meshwright'] / best:.2f} (goal <= 0.75)")


if __name__ == "__main__":
    main()
