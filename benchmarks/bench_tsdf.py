"""TSDF fusion speed on real Kinect frames: meshwright's TSDFVolume against Open3D's CPU
VoxelBlockGrid, same frames, voxel and truncation, same run.

Run: ``.venv/bin/python benchmarks/bench_tsdf.py [N_FRAMES] [VOXEL]`` (default 200 frames of
``../shared/data/rgbd/7scenes_redkitchen_400_599`` at 0.008 m; truncation 5 voxels, depths up
to 4 m, 7-Scenes' camera-to-world poses, fx = fy = 585, cx = 320, cy = 240).

Each side runs in its own child process (so that the peak memory, ``ru_maxrss``, is its own):
the frames are read and decoded first (not timed), the JIT / library is warmed up on a
throw-away volume, then the N frames are integrated and timed (meshwright's time includes the
uint16 millimetre -> float32 metre conversion; Open3D takes the uint16 image and the depth scale).
Both children run with ``OMP_WAIT_POLICY=PASSIVE`` unless set (see ``rgbd.tsdf``). The load
average before and after is printed: on a shared machine the absolute rates move with it, the
ratio much less. Prints frames/s of both and the ratio meshwright / Open3D (> 1: meshwright
is faster), the peak resident memory of each process and the volume's own memory, then
meshwright's raycast time at 640 x 480 and 320 x 240 (the tracking sizes), and the median
distance between the two meshes both ways.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"
SEQ = DATA / "7scenes_redkitchen_400_599"
K = np.array([[585.0, 0.0, 320.0], [0.0, 585.0, 240.0], [0.0, 0.0, 1.0]])
TRUNC_VOXELS = 5.0
MAX_DEPTH = 4.0


def load_frames(n: int) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    import cv2

    depths, colors, poses = [], [], []
    for path in sorted(SEQ.glob("frame-*.depth.png"))[:n]:
        stem = path.name[: -len(".depth.png")]
        depths.append(cv2.imread(str(path), cv2.IMREAD_UNCHANGED))
        bgr = cv2.imread(str(SEQ / f"{stem}.color.jpg"), cv2.IMREAD_COLOR)
        colors.append(np.ascontiguousarray(bgr[:, :, ::-1]))
        poses.append(np.loadtxt(SEQ / f"{stem}.pose.txt"))
    return depths, colors, poses


def run_meshwright(n: int, voxel: float, out: Path) -> dict[str, Any]:
    from meshwright.rgbd.tsdf import TSDFVolume

    depths, colors, poses = load_frames(n)
    warm = TSDFVolume(voxel, trunc=TRUNC_VOXELS * voxel, max_depth=MAX_DEPTH)
    warm.integrate(depths[0].astype(np.float32) * np.float32(1e-3), K, poses[0], colors[0])
    warm.raycast(K, poses[0], 640, 480)
    warm.extract_mesh()
    vol = TSDFVolume(voxel, trunc=TRUNC_VOXELS * voxel, max_depth=MAX_DEPTH)
    t0 = time.perf_counter()
    for d, c, p in zip(depths, colors, poses, strict=True):
        vol.integrate(d.astype(np.float32) * np.float32(1e-3), K, p, c)
    seconds = time.perf_counter() - t0
    ray: dict[str, float] = {}
    for w, h in ((640, 480), (320, 240)):
        Ks = K.copy()
        Ks[:2] *= w / 640.0
        times = []
        for i in range(0, n, max(1, n // 10)):
            t1 = time.perf_counter()
            vol.raycast(Ks, poses[i], w, h)
            times.append(time.perf_counter() - t1)
        ray[f"{w}x{h}"] = float(np.median(times))
    t2 = time.perf_counter()
    mesh = vol.extract_mesh()
    mesh_s = time.perf_counter() - t2
    np.savez(out, vertices=mesh.vertices, faces=mesh.faces)
    return {
        "seconds": seconds,
        "raycast_s": ray,
        "mesh_s": mesh_s,
        "blocks": vol.n_blocks,
        "volume_bytes": vol.memory_bytes,
        "vertices": mesh.n_vertices,
    }


def run_open3d(n: int, voxel: float, out: Path) -> dict[str, Any]:
    import open3d as o3d
    import open3d.core as o3c

    depths, colors, poses = load_frames(n)
    dev = o3c.Device("CPU:0")
    intr = o3c.Tensor(K, o3c.float64)
    dimgs = [o3d.t.geometry.Image(o3c.Tensor(d)) for d in depths]
    cimgs = [o3d.t.geometry.Image(o3c.Tensor(c)) for c in colors]  # uint16 depth + uint8
    extr = [o3c.Tensor(np.linalg.inv(p), o3c.float64) for p in poses]

    def make() -> Any:
        return o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color"),
            attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
            attr_channels=((1), (1), (3)),
            voxel_size=voxel,
            block_resolution=16,
            block_count=12000,
            device=dev,
        )

    def fuse(vbg: Any, i: int) -> None:
        blocks = vbg.compute_unique_block_coordinates(
            dimgs[i], intr, extr[i], 1000.0, MAX_DEPTH, TRUNC_VOXELS
        )
        vbg.integrate(blocks, dimgs[i], cimgs[i], intr, intr, extr[i], 1000.0, MAX_DEPTH,
                      TRUNC_VOXELS)  # fmt: skip

    warm = make()
    fuse(warm, 0)
    del warm
    vbg = make()
    t0 = time.perf_counter()
    for i in range(n):
        fuse(vbg, i)
    seconds = time.perf_counter() - t0
    mesh = vbg.extract_triangle_mesh().to_legacy()
    np.savez(out, vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.triangles))
    active = int(vbg.hashmap().size())
    return {
        "seconds": seconds,
        "blocks": active,
        "volume_bytes": 12000 * 16**3 * 20,
        "vertices": len(mesh.vertices),
    }


def child(which: str, n: int, voxel: float, out: str) -> None:
    fn = run_meshwright if which == "meshwright" else run_open3d
    result = fn(n, voxel, Path(out))
    result["peak_rss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print("RESULT " + json.dumps(result))


def spawn(which: str, n: int, voxel: float, out: Path) -> dict[str, Any]:
    # both sides with OpenMP threads that sleep at barriers (meshwright's default; Open3D
    # gets the same so that neither spins against the other processes on a shared machine)
    env = dict(os.environ)
    env.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    proc = subprocess.run(
        [sys.executable, __file__, "--child", which, str(n), str(voxel), str(out)],
        capture_output=True,
        text=True,
        check=True,
        env=env,
    )
    line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return dict(json.loads(line[len("RESULT ") :]))


def mesh_distances(a: Path, b: Path) -> tuple[float, float]:
    from meshwright.core.mesh import Mesh
    from meshwright.evaluate.distances import point_to_mesh_distances

    ma, mb = np.load(a), np.load(b)
    mesh_a = Mesh(ma["vertices"], ma["faces"].astype(np.int64))
    mesh_b = Mesh(mb["vertices"].astype(np.float64), mb["faces"].astype(np.int64))
    d_ab = point_to_mesh_distances(mesh_a.vertices, mesh_b)
    d_ba = point_to_mesh_distances(mesh_b.vertices, mesh_a)
    return float(np.median(d_ab)), float(np.median(d_ba))


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), sys.argv[5])
        return
    import tempfile

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    voxel = float(sys.argv[2]) if len(sys.argv) > 2 else 0.008
    if not SEQ.is_dir():
        sys.exit(f"missing data: {SEQ}")
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        ours = spawn("meshwright", n, voxel, Path(tmp) / "ours.npz")
        theirs = spawn("open3d", n, voxel, Path(tmp) / "open3d.npz")
        d_ab, d_ba = mesh_distances(Path(tmp) / "ours.npz", Path(tmp) / "open3d.npz")
    fps_ours, fps_o3d = n / ours["seconds"], n / theirs["seconds"]
    mib = 2.0**20
    print(f"TSDF integration, {n} frames 640x480, voxel {voxel * 1000:g} mm, trunc "
          f"{TRUNC_VOXELS:g} voxels, max depth {MAX_DEPTH:g} m; {os.cpu_count()} cores, "
          f"load average {load:.1f} -> {os.getloadavg()[0]:.1f}")  # fmt: skip
    print(f"  meshwright {fps_ours:7.1f} frames/s   open3d {fps_o3d:7.1f} frames/s   "
          f"ratio {fps_ours / fps_o3d:.2f}x")  # fmt: skip
    print(f"  peak RSS   meshwright {ours['peak_rss'] / mib:7.0f} MiB   open3d "
          f"{theirs['peak_rss'] / mib:7.0f} MiB")  # fmt: skip
    print(f"  volume     meshwright {ours['volume_bytes'] / mib:7.0f} MiB ({ours['blocks']} "
          f"blocks of 8^3)   open3d {theirs['volume_bytes'] / mib:7.0f} MiB preallocated "
          f"({theirs['blocks']} blocks of 16^3 used)")  # fmt: skip
    for size, s in ours["raycast_s"].items():
        print(f"  raycast {size}: {s * 1000:.1f} ms")
    print(f"  marching cubes: {ours['mesh_s']:.2f} s, {ours['vertices']} vertices "
          f"(open3d {theirs['vertices']})")  # fmt: skip
    print(f"  mesh distance median: meshwright->open3d {d_ab * 1000:.2f} mm, "
          f"open3d->meshwright {d_ba * 1000:.2f} mm")  # fmt: skip


if __name__ == "__main__":
    main()
