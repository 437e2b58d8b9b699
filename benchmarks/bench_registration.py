"""Registration timings against Open3D's plain pipeline on the same input, same run.

Run: ``.venv/bin/python benchmarks/bench_registration.py`` (needs ``../shared/data``).

On the Stanford bunny scans (voxel down-sampled to 1 mm), best of 3 where cheap:

1. ICP bun045 -> bun000 from a 3 deg / 3 mm perturbed guess, point-to-plane, Tukey kernel:
   :func:`meshwright.cloud.icp.icp` (bare, and with its failure checks + information matrix)
   vs Open3D's legacy ``registration_icp`` with the same estimation, kernel and criteria.
2. Global registration bun045 -> bun000: :func:`register_global` (with / without the reverse
   consistency check) vs Open3D's tutorial pipeline (down-sample, normals, FPFH, RANSAC,
   point-to-plane ICP).
3. Six scans: :func:`register_scans` vs Open3D's tutorial multiway registration built on the
   same pairwise pipeline (all pairs, odometry chain certain, the rest loop closures, LM),
   with the worst pose error of each against bun.conf.

Prints seconds and meshwright / Open3D ratios (below 1 means meshwright is faster).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import open3d as o3d
from scipy.spatial.transform import Rotation

from meshwright.cloud.global_registration import auto_voxel, register_global
from meshwright.cloud.icp import _with_normals, icp
from meshwright.cloud.multiscan import register_scans
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.io import load

reg = o3d.pipelines.registration
NAMES = ["bun000.ply", "bun045.ply", "bun090.ply", "bun180.ply", "bun270.ply", "bun315.ply"]


def best_of(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def gt_poses(folder: Path) -> list[RigidTransform]:
    poses = {}
    for line in (folder / "bun.conf").read_text().splitlines():
        f = line.split()
        if f and f[0] == "bmesh":
            R = Rotation.from_quat(np.array(f[5:9], float)).as_matrix()
            poses[f[1]] = RigidTransform(R.T, np.array(f[2:5], float))
    base = poses[NAMES[0]].inverse()
    return [base @ poses[n] for n in NAMES]


def error(a: RigidTransform, b: RigidTransform) -> tuple[float, float]:
    d = a.inverse() @ b
    return float(np.degrees(d.rotation_angle())), float(np.linalg.norm(d.t))


def o3d_prepare(pc: o3d.geometry.PointCloud, voxel: float) -> tuple[Any, Any]:
    down = pc.voxel_down_sample(voxel)
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    f = reg.compute_fpfh_feature(down, o3d.geometry.KDTreeSearchParamHybrid(5 * voxel, 100))
    return down, f


def o3d_pair(src: Any, tgt: Any, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Open3D's tutorial global registration + point-to-plane ICP; (T, information)."""
    (s, fs), (t, ft) = src, tgt
    o3d.utility.random.seed(0)
    d = 1.5 * voxel
    r = reg.registration_ransac_based_on_feature_matching(
        s,
        t,
        fs,
        ft,
        True,
        d,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [
            reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
            reg.CorrespondenceCheckerBasedOnDistance(d),
        ],
        reg.RANSACConvergenceCriteria(100000, 0.999),
    )
    r = reg.registration_icp(s, t, d, r.transformation, reg.TransformationEstimationPointToPlane())
    info = reg.get_information_matrix_from_point_clouds(s, t, d, r.transformation)
    return np.asarray(r.transformation), info


def o3d_multiway(clouds: list[PointCloud], voxel: float) -> list[RigidTransform]:
    prepared = [o3d_prepare(c.to_open3d(), voxel) for c in clouds]
    graph = reg.PoseGraph()
    odometry = np.eye(4)
    graph.nodes.append(reg.PoseGraphNode(odometry))
    n = len(clouds)
    for s in range(n):
        for t in range(s + 1, n):
            T, info = o3d_pair(prepared[s], prepared[t], voxel)
            if t == s + 1:
                odometry = T @ odometry
                graph.nodes.append(reg.PoseGraphNode(np.linalg.inv(odometry)))
                graph.edges.append(reg.PoseGraphEdge(s, t, T, info, uncertain=False))
            else:
                graph.edges.append(reg.PoseGraphEdge(s, t, T, info, uncertain=True))
    reg.global_optimization(
        graph,
        reg.GlobalOptimizationLevenbergMarquardt(),
        reg.GlobalOptimizationConvergenceCriteria(),
        reg.GlobalOptimizationOption(
            max_correspondence_distance=1.5 * voxel, edge_prune_threshold=0.25, reference_node=0
        ),
    )
    out = []
    for node in graph.nodes:
        M = np.asarray(node.pose)
        U, _, Vt = np.linalg.svd(M[:3, :3])
        out.append(RigidTransform(U @ Vt, M[:3, 3]))
    return out


def main() -> None:
    data = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parents[2] / "shared/data"
    folder = data / "scans" / "stanford_bunny"
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    clouds = [
        PointCloud.from_open3d(load(folder / n).to_open3d().voxel_down_sample(0.001)) for n in NAMES
    ]
    truth = gt_poses(folder)
    rel = truth[1]  # bun045 -> bun000 frame
    src, tgt = _with_normals(clouds[1], knn=20), _with_normals(clouds[0], knn=20)
    guess = RigidTransform.from_rotvec(np.radians([0.0, 3.0, 0.0]), [0.003, 0.0, 0.0]) @ rel

    print(f"bunny scans, 1 mm voxel: {[len(c) for c in clouds]} points")
    t_mw, r_mw = best_of(
        lambda: icp(src, tgt, max_distance=0.005, init=guess, check=False, information=False)
    )
    t_mwc, _ = best_of(lambda: icp(src, tgt, max_distance=0.005, init=guess))
    s3, t3 = src.to_open3d(), tgt.to_open3d()
    est = reg.TransformationEstimationPointToPlane(reg.TukeyLoss(0.005 / 3))
    crit = reg.ICPConvergenceCriteria(1e-6, 1e-6, 50)
    t_o3, r_o3 = best_of(lambda: reg.registration_icp(s3, t3, 0.005, guess.as_matrix(), est, crit))
    e_o3 = error(rel, RigidTransform.from_matrix(np.asarray(r_o3.transformation)))
    print(
        f"ICP        meshwright {t_mw:.3f} s (+checks {t_mwc:.3f} s), Open3D {t_o3:.3f} s, "
        f"ratio {t_mw / t_o3:.2f} ({t_mwc / t_o3:.2f} with checks); error "
        f"{error(rel, r_mw.transform)[0]:.3f} vs {e_o3[0]:.3f} deg"
    )

    voxel = auto_voxel(clouds)
    t_g1, g1 = best_of(lambda: register_global(clouds[1], clouds[0], check_reverse=False))
    t_g2, _ = best_of(lambda: register_global(clouds[1], clouds[0]))

    def plain() -> np.ndarray:
        return o3d_pair(
            o3d_prepare(clouds[1].to_open3d(), voxel),
            o3d_prepare(clouds[0].to_open3d(), voxel),
            voxel,
        )[0]

    t_go, T_go = best_of(plain)
    e_go = error(rel, RigidTransform.from_matrix(T_go))
    e_g1 = error(rel, g1.transform)
    print(
        f"global     meshwright {t_g1:.3f} s (+reverse check {t_g2:.3f} s), Open3D {t_go:.3f} s, "
        f"ratio {t_g1 / t_go:.2f} ({t_g2 / t_go:.2f}); error {e_g1[0]:.3f} deg {e_g1[1] * 1e3:.3f} "
        f"mm vs {e_go[0]:.3f} deg {e_go[1] * 1e3:.3f} mm"
    )

    t_m, ms = best_of(lambda: register_scans(clouds), repeat=1)
    t_mo, mo = best_of(lambda: o3d_multiway(clouds, voxel), repeat=1)
    err_m = [error(a, b) for a, b in zip(truth, ms.poses, strict=True)]
    base = mo[0].inverse()
    err_o = [error(a, base @ b) for a, b in zip(truth, mo, strict=True)]
    print(
        f"six scans  meshwright {t_m:.2f} s, Open3D {t_mo:.2f} s, ratio {t_m / t_mo:.2f}; worst "
        f"error {max(e[0] for e in err_m):.3f} deg {max(e[1] for e in err_m) * 1e3:.3f} mm "
        f"(ok={ms.ok}) vs {max(e[0] for e in err_o):.3f} deg "
        f"{max(e[1] for e in err_o) * 1e3:.3f} mm"
    )
    for name, (a, s), (ao, so) in zip(NAMES, err_m, err_o, strict=True):
        print(
            f"  {name}: meshwright {a:.3f} deg {s * 1e3:.3f} mm, "
            f"Open3D {ao:.3f} deg {so * 1e3:.3f} mm"
        )


if __name__ == "__main__":
    main()
