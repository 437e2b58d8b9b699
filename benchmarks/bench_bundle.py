"""Bundle adjustment solvers on the same synthetic self-calibration problems, same run.

Run: ``.venv/bin/python benchmarks/bench_bundle.py [--large]``.
A ring of cameras (640 x 480, f = 554 px, k1 = -0.2) around a random point cloud, 0.5 px
noise; start: poses perturbed by ~2 deg and ~3 cm, focal +3 %, k1 = 0, points by ~2 cm.
Shared intrinsics f, cx, cy, k1, k2 are refined. For each solver it prints the wall time of the
solve (best of 3), residual and Jacobian evaluations, the time of the covariance, sigma0 and
the focal error:

- ``schur_lm``: Levenberg-Marquardt with exact Schur-complement steps, analytic Jacobian;
- ``scipy_trf``: ``scipy.optimize.least_squares`` sparse trf (LSMR), analytic Jacobian;
- ``scipy_trf + fd``: the same with 2-point finite differences grouped by ``jac_sparsity``;
- ``pycolmap``: COLMAP's Ceres bundle adjuster (camera model RADIAL = f, cx, cy, k1, k2, gauge
  TWO_CAMS_FROM_WORLD) and its ``estimate_ba_covariance``, only if ``pycolmap`` is importable
  (not a meshwright dependency: ``pip install pycolmap``, ~134 MB installed). Its covariances
  are cofactors (unit weight): multiplied by meshwright's sigma0 they equal meshwright's.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from scipy.spatial.transform import Rotation

from meshwright.core.camera import Camera
from meshwright.core.observations import Observations
from meshwright.geometry.bundle import bundle_adjust
from meshwright.synth import intrinsics, orbit_cameras


def ring_problem(
    n_cameras: int, n_points: int, *, seed: int = 0
) -> tuple[tuple[Camera, ...], list[Camera], np.ndarray, Observations]:
    """True cameras, perturbed start cameras, start points and noisy observations."""
    rng = np.random.default_rng(seed)
    cam = intrinsics(640, 480, dist=(-0.2, 0.0, 0.0, 0.0, 0.0))
    cams = orbit_cameras(cam, (0, 0, 0.25), n=n_cameras, distance=1.6, elevation_deg=30.0)
    X = rng.uniform([-0.5, -0.5, 0.0], [0.5, 0.5, 0.6], (n_points, 3))
    uv = np.stack([c.project(X) for c in cams])
    seen = np.stack([c.in_image(u) for c, u in zip(cams, uv, strict=True)])
    uv[~seen] = np.nan
    uv += rng.normal(0.0, 0.5, uv.shape)
    obs = Observations.from_arrays(uv, camera_names=[c.name for c in cams])
    start = []
    for c in cams:
        R = Rotation.from_rotvec(rng.normal(0, np.radians(2.0) / np.sqrt(3), 3)).as_matrix() @ c.R
        C = c.center + rng.normal(0, 0.03 / np.sqrt(3), 3)
        K = c.K.copy()
        K[0, 0] *= 1.03
        K[1, 1] *= 1.03
        start.append(c.replace(R=R, t=-R @ C, K=K, dist=np.zeros(5)))
    return cams, start, X + rng.normal(0, 0.02, X.shape), obs


def colmap_run(
    truth: tuple[Camera, ...], start: list[Camera], X0: np.ndarray, obs: Observations
) -> str:
    """Solve the same problem with pycolmap; returns a table row tail."""
    import pycolmap

    rec = pycolmap.Reconstruction()
    c0 = start[0]
    params = [c0.fx, c0.cx + 0.5, c0.cy + 0.5, 0.0, 0.0]  # COLMAP: pixel centre at 0.5
    rec.add_camera_with_trivial_rig(
        pycolmap.Camera(
            model="RADIAL", width=c0.width, height=c0.height, params=params, camera_id=1
        )
    )
    tracks: dict[int, list[tuple[int, int]]] = {}
    for i, c in enumerate(start):
        sel = obs.camera_index == i
        uv = obs.uv[sel] + 0.5
        points2d = pycolmap.Point2DList([pycolmap.Point2D(u) for u in uv])
        image = pycolmap.Image(name=c.name, points2D=points2d, camera_id=1, image_id=i + 1)
        rec.add_image_with_trivial_frame(image, pycolmap.Rigid3d(pycolmap.Rotation3d(c.R), c.t))
        for k, j in enumerate(obs.point_index[sel]):
            tracks.setdefault(int(j), []).append((i + 1, k))
    for j, elements in tracks.items():
        track = pycolmap.Track()
        for image_id, k in elements:
            track.add_element(image_id, k)
        rec.add_point3D(X0[j], track)
    options = pycolmap.BundleAdjustmentOptions()
    options.refine_focal_length = options.refine_principal_point = True
    options.refine_extra_params = True
    options.print_summary = False
    config = pycolmap.BundleAdjustmentConfig()
    for i in range(len(start)):
        config.add_image(i + 1)
    config.fix_gauge(pycolmap.BundleAdjustmentGauge.TWO_CAMS_FROM_WORLD)
    t0 = time.perf_counter()
    adjuster = pycolmap.create_default_ceres_bundle_adjuster(options, config, rec)
    adjuster.solve()
    t_solve = time.perf_counter() - t0
    cov = pycolmap.estimate_ba_covariance(pycolmap.BACovarianceOptions(), rec, adjuster)
    t_total = time.perf_counter() - t0
    f = rec.cameras[1].params[0]
    std_f = float(np.sqrt(cov.get_other_params_cov(rec.cameras[1].params)[0, 0]))
    return (
        f"{t_solve:8.3f} {t_total:8.3f} {'':>5} {'':>5} {'':>7} "
        f"{100 * (f / truth[0].fx - 1):8.4f}  cofactor std f {std_f:.4f} px"
    )


def main() -> None:
    sizes = [(20, 150), (20, 400), (50, 1000)]
    if "--large" in sys.argv:
        sizes.append((100, 5000))
    solvers = [
        ("schur_lm", "schur_lm", "analytic"),
        ("scipy_trf", "scipy_trf", "analytic"),
        ("scipy_trf + fd", "scipy_trf", "finite_difference"),
    ]
    print(
        f"{'cameras x points':>17} {'obs':>7}  {'solver':<15} {'solve s':>8} {'total s':>8} "
        f"{'nfev':>5} {'njev':>5} {'sigma0':>7} {'f err %':>8}"
    )
    for n_cam, n_pts in sizes:
        truth, start, X0, obs = ring_problem(n_cam, n_pts)
        for label, solver, jac in solvers:
            if n_pts > 1000 and jac == "finite_difference":
                continue
            best_solve, best_total = np.inf, np.inf
            for _ in range(3):
                t0 = time.perf_counter()
                res = bundle_adjust(
                    start,
                    X0,
                    obs,
                    intrinsics="shared",
                    refine=("f", "cx", "cy", "k1", "k2"),
                    solver=solver,  # type: ignore[arg-type]
                    jacobian=jac,  # type: ignore[arg-type]
                )
                best_total = min(best_total, time.perf_counter() - t0)
                best_solve = min(best_solve, res.time_s)
            f_err = 100 * (res.cameras[0].fx / truth[0].fx - 1)
            extra = f"  std f {res.intrinsics_std()['f']:.4f} px" if solver == "schur_lm" else ""
            print(
                f"{n_cam:>8} x {n_pts:<6} {len(obs):>7}  {label:<15} {best_solve:8.3f} "
                f"{best_total:8.3f} {res.nfev:5d} {res.njev:5d} {res.sigma0:7.4f} {f_err:8.4f}"
                + extra
            )
        try:
            import pycolmap  # noqa: F401
        except ImportError:
            continue
        rows = [colmap_run(truth, start, X0, obs) for _ in range(3)]
        row = min(rows, key=lambda r: float(r.split()[0]))
        print(f"{n_cam:>8} x {n_pts:<6} {len(obs):>7}  {'pycolmap':<15} {row}")


if __name__ == "__main__":
    main()
