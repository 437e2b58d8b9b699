"""The Kinect-thesis chain (seed 001) at its scale: 3 RGB-D frames -> 2.5D mesh, end to end.

Run: ``.venv/bin/python benchmarks/bench_kinect_scale.py [TARGET_POINTS]`` (default 440,000).

Input: 3 synthetic 640 x 480 RGB-D frames of meshwright.synth's default scene (Kinect noise),
rendered before any timing. Frames 1 and 2 get a pose error (1 deg, 1 cm: the "noisy initial
poses" of odometry) that ICP must remove. The chain, timed step by step, as seed 001 does it:

1. frames -> world clouds (back-projection with the noisy poses);
2. registration: point-to-plane ICP of frame 1 onto frame 0, then of frame 2 onto frames 0
   and 1 (registered), on 2 cm voxel copies, then applied to the full clouds;

3. merge and voxel down-sample to about TARGET_POINTS (the voxel size is found beforehand);
4. 2.5D Delaunay over the fitted plane with a max-edge filter (5 voxel sizes).

meshwright: rgbd.frame_to_pointcloud, cloud.icp.icp, cloud.downsample.voxel_downsample,
surface.delaunay.delaunay_25d (Triangle). Reference, same steps, same run: Open3D
(create_from_depth_image, registration_icp, voxel_down_sample) + scipy's Qhull Delaunay and a
numpy max-edge filter. Prints each step's best-of-2 time, the totals and the ratio
meshwright / reference (< 1: meshwright is faster), the ICP rotation errors against the known
perturbation and the triangle counts. The thesis took 29.8 s in MATLAB for this chain.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

VOXEL_ICP = 0.02  # metres: coarse copies for ICP (faster and, here, more accurate than 5 mm)
ICP_DISTANCE = 0.03  # metres
CAMERA_DISTANCE = 1.05  # metres: the scene fills ~2/3 of each 640 x 480 frame
EDGE_VOXELS = 5.0


def best_of(fn: Callable[[], Any], repeat: int = 2) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def _frames() -> tuple[list[Any], list[Any], list[Any]]:
    """3 frames with perturbed cameras, the perturbations (world-frame rigid motions) and the
    frames with their true cameras."""
    from meshwright.core.transform import RigidTransform
    from meshwright.synth.rgbd import kinect_camera, rgbd_sequence
    from meshwright.synth.scene import default_scene
    from meshwright.synth.viewpoints import orbit_cameras

    scene = default_scene()
    cams = orbit_cameras(
        kinect_camera(),
        scene.center(),
        n=3,
        distance=CAMERA_DISTANCE,
        elevation_deg=70.0,
        start_deg=-30.0,
        sweep_deg=60.0,
    )
    seq = rgbd_sequence(scene, cams, seed=0)
    frames, errors = [], []
    for i, frame in enumerate(seq.frames):
        err = (
            RigidTransform.identity()
            if i == 0
            else RigidTransform.from_rotvec(
                np.radians([0.6, -0.5, 0.6]) * (1 if i == 1 else -1), [0.01, -0.006, 0.004]
            )
        )
        # the camera believes it sits at err^-1 of the truth: points come out moved by err
        cam = frame.camera
        pose = cam.pose @ err.inverse()
        frames.append(frame.replace(camera=cam.replace(R=pose.R, t=pose.t)))
        errors.append(err)
    return frames, errors, list(seq.frames)


def _voxel_for(cloud: Any, target: int) -> float:
    """Voxel edge (m) giving about ``target`` points (bisection, untimed)."""
    from meshwright.cloud.downsample import voxel_downsample

    lo, hi = 1e-4, 2e-2
    for _ in range(14):
        mid = float(np.sqrt(lo * hi))
        n = len(voxel_downsample(cloud, mid)[0])
        lo, hi = (mid, hi) if n > target else (lo, mid)
    return float(np.sqrt(lo * hi))


def meshwright_chain(frames: list[Any], voxel: float) -> dict[str, Any]:
    from meshwright.cloud.downsample import voxel_downsample
    from meshwright.cloud.icp import icp, quiet_open3d
    from meshwright.core.pointcloud import PointCloud
    from meshwright.rgbd.clouds import frame_to_pointcloud
    from meshwright.surface.delaunay import delaunay_25d

    out: dict[str, Any] = {}
    t0 = time.perf_counter()
    clouds = [frame_to_pointcloud(f, frame_index=i) for i, f in enumerate(frames)]
    t1 = time.perf_counter()
    small = [voxel_downsample(c, VOXEL_ICP)[0] for c in clouds]
    moved = [clouds[0]]
    transforms = []
    target = small[0]
    with quiet_open3d():
        for c, s in zip(clouds[1:], small[1:], strict=True):
            res = icp(s, target, max_distance=ICP_DISTANCE, check=False, information=False)
            transforms.append(res.transform)
            moved.append(c.transformed(res.transform))
            target = PointCloud.concatenate([target, s.transformed(res.transform)])
    t2 = time.perf_counter()
    merged, _ = voxel_downsample(PointCloud.concatenate(moved), voxel)
    t3 = time.perf_counter()
    mesh = delaunay_25d(merged, max_edge=EDGE_VOXELS * voxel)
    t4 = time.perf_counter()
    out.update(
        clouds=t1 - t0,
        register=t2 - t1,
        downsample=t3 - t2,
        mesh=t4 - t3,
        total=t4 - t0,
        raw=sum(len(c) for c in clouds),
        points=len(merged),
        faces=mesh.n_faces,
        removed=mesh.meta["removed_max_edge"],
        transforms=transforms,
    )
    return out


def reference_chain(frames: list[Any], voxel: float) -> dict[str, Any]:
    import open3d as o3d
    from scipy.spatial import Delaunay

    reg = o3d.pipelines.registration
    out: dict[str, Any] = {}
    t0 = time.perf_counter()
    clouds = []
    for f in frames:
        cam = f.camera
        intr = o3d.camera.PinholeCameraIntrinsic(
            cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy
        )
        ext = np.eye(4)
        ext[:3, :3], ext[:3, 3] = cam.R, cam.t
        depth = o3d.geometry.Image(np.asarray(f.depth, dtype=np.float32))
        clouds.append(
            o3d.geometry.PointCloud.create_from_depth_image(
                depth, intr, ext, depth_scale=1.0, depth_trunc=1e9
            )
        )
    t1 = time.perf_counter()
    small = [c.voxel_down_sample(VOXEL_ICP) for c in clouds]
    transforms = []
    target = o3d.geometry.PointCloud(small[0])
    for c, s in zip(clouds[1:], small[1:], strict=True):
        target.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(20))
        res = reg.registration_icp(
            s,
            target,
            ICP_DISTANCE,
            np.eye(4),
            reg.TransformationEstimationPointToPlane(),
            reg.ICPConvergenceCriteria(max_iteration=50),
        )
        transforms.append(res.transformation)
        c.transform(res.transformation)
        target += s.transform(res.transformation)
    t2 = time.perf_counter()
    merged = o3d.geometry.PointCloud()
    for c in clouds:
        merged += c
    merged = merged.voxel_down_sample(voxel)
    t3 = time.perf_counter()
    pts = np.asarray(merged.points)
    centroid = pts.mean(axis=0)
    q = pts - centroid
    _, vecs = np.linalg.eigh(q.T @ q)
    uv = q @ vecs[:, 1:]
    tri = Delaunay(uv).simplices
    corners = pts[tri]
    longest = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
    faces = tri[longest <= EDGE_VOXELS * voxel]
    t4 = time.perf_counter()
    out.update(
        clouds=t1 - t0,
        register=t2 - t1,
        downsample=t3 - t2,
        mesh=t4 - t3,
        total=t4 - t0,
        raw=sum(len(c.points) for c in clouds),
        points=len(pts),
        faces=len(faces),
        transforms=transforms,
    )
    return out


def _rotation_error_deg(estimate: np.ndarray, truth: Any) -> float:
    """Angle (deg) of estimate o truth: ICP should undo the perturbation."""
    M = estimate @ truth.as_matrix()
    return float(np.degrees(np.arccos(np.clip((np.trace(M[:3, :3]) - 1) / 2, -1.0, 1.0))))


def main() -> None:
    from meshwright.core.pointcloud import PointCloud
    from meshwright.rgbd.clouds import frame_to_pointcloud

    target = int(sys.argv[1]) if len(sys.argv) > 1 else 440_000
    t0 = time.perf_counter()
    frames, errors, true_frames = _frames()
    print(f"rendered 3 frames in {time.perf_counter() - t0:.1f} s (untimed)")
    merged = PointCloud.concatenate([frame_to_pointcloud(f) for f in true_frames])

    voxel = _voxel_for(merged, target)
    meshwright_chain(frames, voxel)  # warm-up: numba compile, imports
    reference_chain(frames, voxel)
    t_ours, ours = best_of(lambda: meshwright_chain(frames, voxel))
    t_ref, ref = best_of(lambda: reference_chain(frames, voxel))
    print(
        f"raw points {ours['raw']} (open3d {ref['raw']}), voxel {voxel * 1000:.3f} mm -> "
        f"{ours['points']} points (open3d {ref['points']}), max edge {EDGE_VOXELS} voxels"
    )
    print(f"{'step':12s} {'meshwright':>11s} {'scipy+o3d':>11s} {'ratio':>7s}")
    for step in ("clouds", "register", "downsample", "mesh", "total"):
        a, b = ours[step], ref[step]
        print(f"{step:12s} {a:10.3f}s {b:10.3f}s {a / b:7.2f}")
    print(f"best-of-2 end to end: meshwright {t_ours:.3f} s, reference {t_ref:.3f} s")
    print(
        f"triangles: meshwright {ours['faces']} ({ours['removed']} removed by max edge), "
        f"reference {ref['faces']}"
    )
    for i, err in enumerate(errors[1:], start=1):
        a = _rotation_error_deg(ours["transforms"][i - 1].as_matrix(), err)
        b = _rotation_error_deg(ref["transforms"][i - 1], err)
        print(
            f"frame {i}: perturbation {np.degrees(err.rotation_angle()):.2f} deg, "
            f"after ICP meshwright {a:.3f} deg, open3d {b:.3f} deg"
        )
    print("goal: <= 1.5 s end to end (seed 001's MATLAB chain: 29.8 s)")


if __name__ == "__main__":
    main()
