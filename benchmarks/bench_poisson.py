"""Screened Poisson time and peak memory: meshwright vs Open3D vs pymeshlab, same oriented cloud.

Run: ``.venv/bin/python benchmarks/bench_poisson.py [DEPTH] [DATA_DIR]`` (default depth 8, data
folder ``../shared/data``).

Input: the six Stanford bunny scans merged with the bun.conf poses (p_world = R(q)^T p + t),
normals by PCA (k = 20) turned towards each scanner (+z of the scan frame): 218k oriented points,
prepared once and saved to a temporary ``.npz`` that every run reads.

Each method runs in its own subprocess, which loads the cloud, notes its peak resident memory
(``ru_maxrss``), reconstructs, and reports the wall time of the reconstruction and the peak
memory after it (the growth over the loaded baseline is what the method needed):

- ``meshwright``: :func:`meshwright.surface.poisson.poisson_mesh` with its default trimming
  (density, then distance), i.e. the full call a user makes;
- ``open3d``: ``TriangleMesh.create_from_point_cloud_poisson`` alone (no trimming);
- ``pymeshlab``: ``generate_surface_reconstruction_screened_poisson`` (same depth, scale 1.1).

Every run also prints the mesh's deviation from ``reconstruction/bun_zipper.ply`` (RMS and max,
mesh vertices -> zipper surface), so speed is compared at known accuracy. Ratios are
meshwright / other (< 1: meshwright is faster or smaller). Both libraries run on all cores.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("meshwright", "open3d", "pymeshlab")


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def prepare(data: Path, out: Path) -> int:
    from scipy.spatial.transform import Rotation

    from meshwright.cloud.normals import estimate_normals, orient_normals_towards
    from meshwright.core.pointcloud import PointCloud
    from meshwright.core.transform import RigidTransform
    from meshwright.io import load

    folder = data / "scans" / "stanford_bunny"
    clouds = []
    for line in (folder / "bun.conf").read_text().splitlines():
        f = line.split()
        if f and f[0] == "bmesh":
            R = Rotation.from_quat(np.array(f[5:9], float)).as_matrix()
            pose = RigidTransform(R.T, np.array(f[2:5], float))
            scan = orient_normals_towards(estimate_normals(load(folder / f[1]), k=20), [0, 0, 10])
            clouds.append(scan.transformed(pose).replace(attributes={}, unit="m"))
    merged = PointCloud.concatenate(clouds)
    np.savez(out, points=merged.points, normals=merged.normals)
    return len(merged)


def run_one(method: str, cloud_file: Path, depth: int, data: Path) -> dict[str, float]:
    """Body of a subprocess: reconstruct with ``method`` and measure it."""
    arrays = np.load(cloud_file)
    points, normals = arrays["points"], arrays["normals"]
    if method == "meshwright":
        import open3d  # noqa: F401  (loaded before timing, as in the Open3D run)

        from meshwright.core.pointcloud import PointCloud
        from meshwright.surface.poisson import poisson_mesh

        cloud = PointCloud(points, normals=normals, unit="m")
        # warm-up on 2,000 points: loads the modules poisson_mesh imports lazily, so their
        # memory is not counted as the method's (the Open3D run loads only open3d)
        poisson_mesh(cloud.select(np.arange(0, len(cloud), len(cloud) // 2000)), depth=5)
        base = _peak_mib()
        t0 = time.perf_counter()
        mesh, _ = poisson_mesh(cloud, depth=depth)
        seconds = time.perf_counter() - t0
        vertices, faces = mesh.vertices, mesh.faces
    elif method == "open3d":
        import open3d as o3d

        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        pcd.normals = o3d.utility.Vector3dVector(normals)
        base = _peak_mib()
        t0 = time.perf_counter()
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            out, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
                pcd, depth=depth, scale=1.1
            )
        seconds = time.perf_counter() - t0
        vertices, faces = np.asarray(out.vertices), np.asarray(out.triangles)
    else:
        import pymeshlab

        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=points, v_normals_matrix=normals))
        base = _peak_mib()
        t0 = time.perf_counter()
        ms.generate_surface_reconstruction_screened_poisson(depth=depth, scale=1.1)
        seconds = time.perf_counter() - t0
        result = ms.current_mesh()
        vertices, faces = result.vertex_matrix(), result.face_matrix()
    peak = _peak_mib()
    from meshwright.evaluate.distances import distance_statistics, point_to_mesh_distances
    from meshwright.io import load

    zipper = load(data / "scans" / "stanford_bunny" / "reconstruction" / "bun_zipper.ply")
    dev = distance_statistics(point_to_mesh_distances(np.asarray(vertices, np.float64), zipper))
    return {
        "seconds": seconds,
        "peak_mib": peak,
        "growth_mib": peak - base,
        "faces": float(len(faces)),
        "rms_mm": dev["rms"] * 1e3,
        "max_mm": dev["max"] * 1e3,
    }


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        method, cloud_file, depth, data = sys.argv[2], Path(sys.argv[3]), sys.argv[4], sys.argv[5]
        print(json.dumps(run_one(method, cloud_file, int(depth), Path(data))))
        return
    depth = int(sys.argv[1]) if len(sys.argv) > 1 else 8
    data = Path(sys.argv[2]) if len(sys.argv) > 2 else ROOT.parent / "shared" / "data"
    with tempfile.TemporaryDirectory() as tmp:
        cloud_file = Path(tmp) / "bunny_oriented.npz"
        n = prepare(data, cloud_file)
        print(f"screened Poisson depth {depth} on {n} oriented bunny points (metres)")
        results = {}
        for method in METHODS:
            proc = subprocess.run(
                [
                    sys.executable,
                    __file__,
                    "--child",
                    method,
                    str(cloud_file),
                    str(depth),
                    str(data),
                ],
                capture_output=True,
                text=True,
                check=True,
            )
            results[method] = json.loads(proc.stdout.strip().splitlines()[-1])
            r = results[method]
            print(
                f"  {method:10s} {r['seconds']:7.2f} s  peak {r['peak_mib']:7.0f} MiB "
                f"(+{r['growth_mib']:5.0f})  {int(r['faces']):8d} faces  "
                f"to zipper RMS {r['rms_mm']:.3f} mm, max {r['max_mm']:.2f} mm"
            )
    ours = results["meshwright"]
    for other in METHODS[1:]:
        r = results[other]
        print(
            f"  meshwright / {other}: time {ours['seconds'] / r['seconds']:.2f}, "
            f"memory growth {ours['growth_mib'] / max(r['growth_mib'], 1.0):.2f}"
        )


if __name__ == "__main__":
    main()
