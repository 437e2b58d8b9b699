"""Global registration without an initial guess: FPFH + RANSAC, then ICP, then checks.

Open3D does the work (voxel down-sampling, normals, FPFH, ``registration_ransac_based_on_
feature_matching``, seeded with ``o3d.utility.random.seed`` so runs repeat). Written here: the
consistency check, which registers the pair a second time in the reverse direction and
requires the two estimates to agree (a wrong RANSAC solution rarely repeats), on top of the
checks of :func:`meshwright.cloud.icp.check_alignment`.

Sparse scans: every radius (normals 2, FPFH 5, RANSAC and ICP capture 1.5) is a multiple of
a working length, the voxel or, where a scan is sparser than its voxel (a voxel below the
point spacing does not thin it), 1.25 point spacings. With radii in voxels alone, PCL's
397-point bunny scans (6 mm spacing, 4.2 mm voxel) got normals from about six neighbours,
too noisy for the normal check (57 % agreement for the true pose); with radii scaled to the
spacing they agree to 94 %. Dense scans are unchanged (a voxel grid leaves about 0.65
voxels between points, below the 1 / 1.25 = 0.8 where the spacing takes over).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from meshwright.cloud.icp import (
    RegistrationResult,
    _with_check,
    _with_normals,
    check_alignment,
    check_cloud,
    icp,
    quiet_open3d,
)
from meshwright.cloud.spacing import extent, point_spacing
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform

GlobalMethod = Literal["ransac", "fgr", "auto"]
# Fine ICP starts from a coarse ICP solution: it needs few iterations, and relative changes
# below 1e-5 move the bunny poses by less than 0.001 deg.
FINE_TOLERANCE = 1e-5
FINE_ITERATIONS = 30
# a scan sparser than its voxel works at this many point spacings (see the module docstring)
SPARSE_FACTOR = 1.25
# fewest points the coarse (feature) level may keep: FPFH + RANSAC need a few dozen
MIN_COARSE_POINTS = 20


def working_length(points: np.ndarray, voxel: float) -> float:
    """The length radii are scaled by: ``max(voxel, 1.25 x point spacing)`` (unit u).

    Args:
        points: (n, 3) float64 points after down-sampling at ``voxel``, unit u.
        voxel: the down-sampling voxel, unit u.
    """
    return max(float(voxel), SPARSE_FACTOR * point_spacing(points))


def auto_voxel(clouds: list[PointCloud], *, divisions: float = 15.0) -> float:
    """A down-sampling voxel size: the largest RMS radius about the centroid / ``divisions``.

    The RMS radius (unlike a bounding box) does not change when a cloud is rotated, so the
    choice, and with it the whole registration, is invariant to rigid motions of the input.
    For the bunny scans (RMS radius 56-64 mm) this gives about 4.2 mm.

    Args:
        clouds: point clouds, (n_i, 3) float64, unit u.
        divisions: RMS radius / voxel.

    Returns:
        voxel size, unit u.
    """
    radius = max(
        float(np.sqrt(np.mean(np.sum((c.points - c.points.mean(axis=0)) ** 2, axis=1))))
        for c in clouds
    )
    if radius <= 0:
        raise TooFewPointsError("clouds have zero extent; cannot choose a voxel size")
    return radius / divisions


def downsample_with_features(cloud: PointCloud, voxel: float) -> tuple[PointCloud, Any]:
    """Voxel down-sample (Open3D), estimate normals (radius 2 working lengths) and FPFH (5).

    The working length is :func:`working_length`: the voxel, or 1.25 point spacings where
    the scan is sparser than the voxel.

    Returns:
        ``(PointCloud with normals, open3d Feature)``.
    """
    coarse, features, _ = _coarse_level(cloud, voxel)
    return coarse, features


def _coarse_level(cloud: PointCloud, voxel: float) -> tuple[PointCloud, Any, float]:
    import open3d as o3d

    pc = cloud.to_open3d().voxel_down_sample(voxel)
    length = working_length(np.asarray(pc.points), voxel)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.0 * length, max_nn=30))
    fpfh = o3d.pipelines.registration.compute_fpfh_feature(
        pc, o3d.geometry.KDTreeSearchParamHybrid(radius=5.0 * length, max_nn=100)
    )
    return PointCloud.from_open3d(pc, unit=cloud.unit), fpfh, length


def ransac_fpfh(
    source: PointCloud,
    target: PointCloud,
    *,
    voxel: float,
    seed: int = 0,
    max_iterations: int = 100_000,
    confidence: float = 0.999,
) -> RigidTransform:
    """Coarse source -> target motion from FPFH matches and RANSAC (no initial guess).

    Args:
        source, target: (n, 3) float64 clouds, unit u.
        voxel: down-sampling voxel, unit u; the RANSAC inlier distance is 1.5 working
            lengths (:func:`working_length`).
        seed: random seed (Open3D's global generator is seeded with it).
        max_iterations, confidence: RANSAC stopping rule.
    """
    s, fs, ls = _coarse_level(source, voxel)
    t, ft, lt = _coarse_level(target, voxel)
    return _ransac(s, fs, t, ft, max(ls, lt), seed, max_iterations, confidence)


def _ransac(
    s: PointCloud,
    fs: Any,
    t: PointCloud,
    ft: Any,
    voxel: float,
    seed: int,
    max_iterations: int = 100_000,
    confidence: float = 0.999,
) -> RigidTransform:
    import open3d as o3d

    reg = o3d.pipelines.registration
    if len(s) < 3 or len(t) < 3:
        raise TooFewPointsError(
            f"voxel {voxel:.4g} leaves {len(s)} / {len(t)} points; use a smaller voxel"
        )
    o3d.utility.random.seed(int(seed))
    dist = 1.5 * voxel
    with quiet_open3d():
        out = reg.registration_ransac_based_on_feature_matching(
            s.to_open3d(),
            t.to_open3d(),
            fs,
            ft,
            True,
            dist,
            reg.TransformationEstimationPointToPoint(False),
            3,
            [
                reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
                reg.CorrespondenceCheckerBasedOnDistance(dist),
            ],
            reg.RANSACConvergenceCriteria(int(max_iterations), float(confidence)),
        )
    M = np.asarray(out.transformation, dtype=np.float64)
    U, _, Vt = np.linalg.svd(M[:3, :3])
    return RigidTransform(U @ Vt, M[:3, 3])


@dataclass(frozen=True)
class PreparedScan:
    """A scan ready for global registration (see :func:`prepare_scan`).

    Attributes:
        coarse: voxel down-sampled cloud with normals, unit u.
        features: Open3D FPFH features of ``coarse``.
        fine: cloud down-sampled at the refinement voxel, with normals.
        voxel, fine_voxel: the two voxel sizes, unit u.
        length, fine_length: the working lengths of the two levels (:func:`working_length`:
            the voxel, or 1.25 point spacings where the scan is sparser), unit u; the
            capture radii are 1.5 of them.
    """

    coarse: PointCloud
    features: Any
    fine: PointCloud
    voxel: float
    fine_voxel: float
    length: float = 0.0
    fine_length: float = 0.0


def check_voxel(cloud: PointCloud, voxel: float, *, name: str = "the scan") -> int:
    """Refuse a scan too small to register, or a ``voxel`` that leaves too few of its points.

    Args:
        cloud: the scan, (n, 3) float64, unit u.
        voxel: the coarse (feature) voxel, unit u.
        name: how messages name the scan (its file name in the CLI).

    Returns:
        the number of points the voxel keeps.

    Raises:
        TooFewPointsError: the scan has fewer than 20 points or all points identical.
        ValidationError: fewer than 20 points remain after down-sampling at ``voxel``.
    """
    check_cloud(cloud, name, min_points=MIN_COARSE_POINTS)
    kept = len(cloud.to_open3d().voxel_down_sample(float(voxel)).points)
    if kept < MIN_COARSE_POINTS:
        raise ValidationError(
            f"`voxel` {voxel:.4g} leaves {kept} of {len(cloud):,} points of {name} "
            f"(registration needs at least {MIN_COARSE_POINTS}); it spans "
            f"{extent(cloud.points):.4g} with point spacing {point_spacing(cloud.points):.4g}: "
            "use a smaller voxel"
        )
    return kept


def prepare_scan(cloud: PointCloud, *, voxel: float, fine_voxel: float) -> PreparedScan:
    """Down-sample ``cloud`` at ``voxel`` (with FPFH) and at ``fine_voxel`` (unit u).

    Raises:
        ValidationError: a voxel that is not a finite length > 0, or a ``voxel`` so coarse
            that fewer than 20 points remain (a clear error instead of a failure deep in
            Open3D's feature matching; see :func:`check_voxel`).
        TooFewPointsError: a scan of fewer than 20 points.
    """
    for name, size in (("voxel", voxel), ("fine_voxel", fine_voxel)):
        if not (np.isfinite(size) and size > 0):
            raise ValidationError(f"`{name}` must be a finite length > 0, got {size!r}")
    check_voxel(cloud, voxel)
    coarse, features, length = _coarse_level(cloud, voxel)
    fine = PointCloud.from_open3d(cloud.to_open3d().voxel_down_sample(fine_voxel), unit=cloud.unit)
    if len(fine) >= 20:
        fine = _with_normals(fine, knn=20)
    fine_length = working_length(fine.points, fine_voxel)
    return PreparedScan(
        coarse, features, fine, float(voxel), float(fine_voxel), length, fine_length
    )


def _transform_gap(a: RigidTransform, b: RigidTransform) -> tuple[float, float]:
    d = a.inverse() @ b
    return float(np.degrees(d.rotation_angle())), float(np.linalg.norm(d.t))


def register_global(
    source: PointCloud,
    target: PointCloud,
    *,
    voxel: float | None = None,
    refine_voxel: float | None = None,
    seed: int = 0,
    check_reverse: bool = True,
    max_angle_gap_deg: float = 2.0,
    method: GlobalMethod = "ransac",
) -> RegistrationResult:
    """Register ``source`` onto ``target`` without an initial guess, with failure detection.

    Steps: FPFH + RANSAC at ``voxel``, point-to-plane ICP (Tukey kernel) at ``voxel`` then at
    ``refine_voxel``, :func:`check_alignment` at ``refine_voxel``, and (if ``check_reverse``)
    the same for target -> source, whose inverse must agree within ``max_angle_gap_deg`` and
    two ``voxel``.

    Args:
        source, target: (n, 3) / (m, 3) float64 clouds, unit u.
        voxel: coarse voxel, unit u (default: :func:`auto_voxel`).
        refine_voxel: fine voxel for the last ICP, unit u (default voxel / 3).
        seed: RANSAC seed.
        check_reverse: run the reverse registration as a consistency check.
        max_angle_gap_deg: largest allowed rotation gap between forward and reverse, degrees.
        method: coarse step: "ransac" (FPFH + RANSAC, seeded) or "fgr" (Fast Global
            Registration on the same features: deterministic, faster on pairs that do not
            overlap, where RANSAC runs all its iterations), or "auto": FGR, and where its
            result fails the checks, RANSAC.

    Returns:
        a :class:`RegistrationResult` (source -> target) whose ``ok`` / ``reasons`` say
        whether to trust it.

    Raises:
        TooFewPointsError: a cloud is empty, tiny or all one point.
    """
    check_cloud(source, "source")
    check_cloud(target, "target")
    v = auto_voxel([source, target]) if voxel is None else float(voxel)
    if not np.isfinite(v) or v <= 0:
        raise ValidationError(f"`voxel` must be a finite number > 0, got {voxel}")
    fine = v / 3.0 if refine_voxel is None else float(refine_voxel)
    return register_prepared(
        prepare_scan(source, voxel=v, fine_voxel=fine),
        prepare_scan(target, voxel=v, fine_voxel=fine),
        seed=seed,
        check_reverse=check_reverse,
        max_angle_gap_deg=max_angle_gap_deg,
        method=method,
    )


def register_prepared(
    source: PreparedScan,
    target: PreparedScan,
    *,
    seed: int = 0,
    check_reverse: bool = True,
    max_angle_gap_deg: float = 2.0,
    method: GlobalMethod = "ransac",
) -> RegistrationResult:
    """:func:`register_global` on scans already prepared by :func:`prepare_scan`.

    The reverse registration runs only when the forward one passed its checks, and only to
    the coarse level (RANSAC + ICP at ``voxel``): that is enough to see whether the solution
    repeats, at a third of the cost of a second full registration.
    """
    v = max(source.length, target.length)
    if method not in ("ransac", "fgr", "auto"):
        raise ValidationError(f"`method` must be 'ransac', 'fgr' or 'auto', got {method!r}")
    forward = _one_way(source, target, seed, method)
    if not check_reverse or not forward.ok:
        return forward
    backward = _one_way(target, source, seed + 1, method, fine=False)
    angle, shift = _transform_gap(forward.transform, backward.transform.inverse())
    reasons = list(forward.reasons)
    if angle > max_angle_gap_deg or shift > 2.0 * v:
        reasons.append(
            f"forward and reverse registration disagree by {angle:.2f} deg and {shift:.4g} "
            f"(allowed {max_angle_gap_deg} deg, {2.0 * v:.4g}): the solution does not repeat"
        )
    return replace(forward, ok=not reasons, reasons=tuple(reasons))


def _fgr(s: PointCloud, fs: Any, t: PointCloud, ft: Any, voxel: float) -> RigidTransform:
    import open3d as o3d

    reg = o3d.pipelines.registration
    with quiet_open3d():
        out = reg.registration_fgr_based_on_feature_matching(
            s.to_open3d(),
            t.to_open3d(),
            fs,
            ft,
            reg.FastGlobalRegistrationOption(maximum_correspondence_distance=1.5 * voxel),
        )
    M = np.asarray(out.transformation, dtype=np.float64)
    U, _, Vt = np.linalg.svd(M[:3, :3])
    return RigidTransform(U @ Vt, M[:3, 3])


def _one_way(
    source: PreparedScan,
    target: PreparedScan,
    seed: int,
    method: GlobalMethod = "ransac",
    *,
    fine: bool = True,
) -> RegistrationResult:
    length = max(source.length, target.length)
    if method in ("fgr", "auto"):
        coarse = _fgr(source.coarse, source.features, target.coarse, target.features, length)
        result = _refine(source, target, coarse, fine=fine)
        if result.ok or method == "fgr":
            return result
    coarse = _ransac(
        source.coarse,
        source.features,
        target.coarse,
        target.features,
        length,
        seed,
    )
    return _refine(source, target, coarse, fine=fine)


def _refine(
    source: PreparedScan, target: PreparedScan, coarse: RigidTransform, *, fine: bool = True
) -> RegistrationResult:
    capture = 1.5 * max(source.length, target.length)
    mid = icp(
        source.coarse,
        target.coarse,
        max_distance=capture,
        init=coarse,
        check=False,
        information=False,
    )
    rough = check_alignment(source.coarse, target.coarse, mid.transform, max_distance=capture)
    if not rough.ok or not fine:  # no use refining a pair that already fails coarsely
        return _with_check(mid, rough)
    d = 1.5 * max(source.fine_length, target.fine_length)
    result = icp(
        source.fine,
        target.fine,
        max_distance=d,
        init=mid.transform,
        check=False,
        relative_fitness=FINE_TOLERANCE,
        relative_rmse=FINE_TOLERANCE,
        max_iterations=FINE_ITERATIONS,
    )
    chk = check_alignment(source.fine, target.fine, result.transform, max_distance=d)
    return _with_check(result, chk)
