"""Visibility speed at seed 002's scale, and agreement with the analytic ground truth.

Run: ``.venv/bin/python benchmarks/bench_visibility.py [RESOLUTION]`` (default 0.00105 m:
~247k vertices, ~493k triangles of meshwright.synth's default scene; seed 002's face scan has
261,760 vertices and ~485k triangles) with five 1162 x 778 photos (seed 002's set-up,
``default_photo_cameras``). Prints the best-of-3 wall time (and the CPU time) of
:func:`meshwright.texture.visibility.visibility` per method, the depth-image rasterisation alone,
the ray casting alone with Open3D's ``RaycastingScene`` and with trimesh's Embree binding on the
same rays, and the agreement of each method with the analytic ground truth
(``synth.raycast.visible_in_camera``) over the vertices inside each photo.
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


def cpu_of(fn: Callable[[], Any]) -> float:
    """CPU seconds of one call (all threads): a figure that a busy machine distorts less."""
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def main() -> None:
    from meshwright.geometry.raster import depth_buffer
    from meshwright.synth.photos import default_photo_cameras
    from meshwright.synth.raycast import visible_in_camera
    from meshwright.synth.scene import default_scene
    from meshwright.texture.visibility import _RayCaster, visibility

    res = float(sys.argv[1]) if len(sys.argv) > 1 else 0.00105
    scene = default_scene()
    mesh = scene.mesh(res)
    cams = default_photo_cameras(scene, width=1162, height=778)
    print(f"mesh: {mesh.n_vertices} vertices, {mesh.n_faces} triangles; 5 photos 1162x778")
    visibility(mesh, cams[:1])  # compile the numba kernels
    results = {}
    for method in ("zbuffer", "raycast"):
        t, vis = best_of(lambda m=method: visibility(mesh, cams, method=m))  # type: ignore[misc]
        cpu = cpu_of(lambda m=method: visibility(mesh, cams, method=m))  # type: ignore[misc]
        results[method] = vis
        print(f"  visibility {method:8s} {t:6.3f} s wall, {cpu:6.3f} s CPU")

    def raster_all() -> None:
        for cam in cams:
            uv, z = cam.project(mesh.vertices, return_depth=True)
            depth_buffer(uv, z, mesh.faces, width=cam.width, height=cam.height)

    t, _ = best_of(raster_all)
    print(f"  depth images alone (5 photos) {t:6.3f} s")

    caster = _RayCaster(mesh)
    t, _ = best_of(lambda: [caster.first_hit(c.center, mesh.vertices) for c in cams])
    print(f"  rays to every vertex, Open3D RaycastingScene {t:6.3f} s")
    try:
        tm = mesh.to_trimesh()
        from trimesh.ray.ray_pyembree import RayMeshIntersector

        inter = RayMeshIntersector(tm)

        def embree() -> None:
            for c in cams:
                d = mesh.vertices - c.center
                d /= np.linalg.norm(d, axis=1, keepdims=True)
                inter.intersects_first(np.broadcast_to(c.center, d.shape), d)

        t, _ = best_of(embree)
        print(f"  rays to every vertex, trimesh Embree (first hit) {t:6.3f} s")
    except Exception as exc:  # pragma: no cover - optional binding
        print(f"  trimesh Embree unavailable: {exc}")

    truth = np.stack([visible_in_camera(scene, c, mesh.vertices)[0] for c in cams], axis=1)
    for method, vis in results.items():
        inside = vis.border_distance > 0
        agree = [
            100.0 * np.mean(vis.visible[inside[:, i], i] == truth[inside[:, i], i])
            for i in range(len(cams))
        ]
        print(
            f"  {method:8s} agreement with ground truth per photo (%): "
            + " ".join(f"{a:.3f}" for a in agree)
        )
    same = np.mean(results["zbuffer"].visible == results["raycast"].visible)
    print(f"  zbuffer vs raycast agreement {100.0 * same:.3f} %")


if __name__ == "__main__":
    main()
