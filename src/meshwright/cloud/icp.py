"""Pairwise ICP (point-to-point, point-to-plane, robust kernels) and alignment checks.

ICP itself is Open3D's ``registration_icp`` (legacy, float64, the fast one here) or its tensor
``registration.icp`` (float32, reports iterations and convergence), selectable; meshwright
wraps it so inputs and outputs are :class:`PointCloud` and :class:`RigidTransform`.

Written here (no library does it): :func:`check_alignment`, the failure detection that does
not trust fitness / RMSE alone. It measures, for an alignment ``source -> target``:

- overlap both ways: the fraction of source points with a target point within
  ``max_distance`` and the same from the target side;
- the residual distribution: point-to-plane residuals of the correspondences against
  ``max_distance`` (a true alignment leaves residuals at the noise level; a wrong one that
  happens to touch leaves residuals spread over the whole capture radius);
- normal agreement: the fraction of correspondences whose normals agree within 30 degrees,
  against a bar that accounts for the normals' own noise: on sparse or noisy scans even
  neighbouring points of one scan disagree, so the bar is the lower of 60 % and three
  quarters of the agreement between nearest neighbours within each scan (measured on the
  corresponding points), and never below 40 % (random directions agree 13 % of the time).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from scipy.spatial import cKDTree

from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform

Method = Literal["point_to_point", "point_to_plane"]
Kernel = Literal["none", "tukey", "huber"]
Backend = Literal["legacy", "tensor"]

MIN_POINTS = 10
NORMAL_ANGLE_DEG = 30.0
# the normal-agreement bar follows the normals' own consistency (see the module docstring)
NORMAL_BAR_SHARE = 0.75
NORMAL_BAR_FLOOR = 0.4


@dataclass(frozen=True)
class AlignmentCheck:
    """Evidence that an alignment ``source -> target`` is right (see the module docstring).

    Attributes:
        overlap_source: fraction (0..1) of source points with a target point within max_distance.
        overlap_target: fraction (0..1) of target points with a source point within max_distance.
        residual_median: median point-to-plane residual of the correspondences, cloud unit.
        residual_ratio: residual_median / max_distance (about 0.5 for a random touch).
        normal_agreement: fraction (0..1) of correspondences whose normals agree within 30 deg.
        ok: whether every check passed.
        reasons: one line per failed check (empty when ok).
        normal_consistency: fraction (0..1) of the corresponding points whose normal agrees
            within 30 deg with that of their nearest neighbour in the same scan (the lower of
            the two scans): how noisy the normals are.
        normal_required: the agreement bar applied (0..1).
    """

    overlap_source: float
    overlap_target: float
    residual_median: float
    residual_ratio: float
    normal_agreement: float
    ok: bool
    reasons: tuple[str, ...] = ()
    normal_consistency: float = float("nan")
    normal_required: float = float("nan")


@dataclass(frozen=True)
class RegistrationResult:
    """A pairwise registration ``source -> target`` and its quality.

    Attributes:
        transform: rigid motion taking source points into the target frame.
        fitness: Open3D fitness (fraction of source points with a correspondence).
        inlier_rmse: RMS distance of the correspondences, cloud unit.
        correspondences: number of correspondences in the last iteration.
        iterations: ICP iterations run (None where the backend does not report them).
        converged: whether ICP met its relative fitness / RMSE criteria (None: not reported).
        check: the failure checks, or None if they were not run.
        ok: the registration may be trusted (checks passed; False if not run).
        reasons: why it may not be trusted.
        information: (6, 6) float64 information matrix (Open3D's, for pose graphs; zeros
            when not computed).
    """

    transform: RigidTransform
    fitness: float
    inlier_rmse: float
    correspondences: int
    iterations: int | None
    converged: bool | None
    check: AlignmentCheck | None = None
    ok: bool = False
    reasons: tuple[str, ...] = ()
    information: np.ndarray = field(default_factory=lambda: np.zeros((6, 6)))


def check_cloud(cloud: PointCloud, name: str, *, min_points: int = MIN_POINTS) -> None:
    """Raise a clear error for a cloud registration cannot use (too few or identical points)."""
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`{name}` must be a PointCloud, got {type(cloud).__name__}")
    if len(cloud) < min_points:
        raise TooFewPointsError(
            f"`{name}` has {len(cloud)} points; registration needs at least {min_points}"
        )
    extent = float(np.ptp(cloud.points, axis=0).max())
    if extent <= 0.0:
        raise TooFewPointsError(f"`{name}`: all points are identical; nothing to register")


@contextmanager
def quiet_open3d() -> Iterator[None]:
    """Silence Open3D's console warnings (its results are checked here instead)."""
    import open3d as o3d

    level = o3d.utility.get_verbosity_level()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    try:
        yield
    finally:
        o3d.utility.set_verbosity_level(level)


def _with_normals(cloud: PointCloud, *, knn: int) -> PointCloud:
    """The cloud with PCA normals (Open3D k-NN), unless it has some already."""
    if cloud.normals is not None:
        return cloud
    import open3d as o3d

    pc = cloud.to_open3d()
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn))
    return cloud.replace(normals=np.asarray(pc.normals).copy())


def _to_tensor(cloud: PointCloud) -> Any:
    import open3d as o3d

    return o3d.t.geometry.PointCloud.from_legacy(cloud.to_open3d())


def icp(
    source: PointCloud,
    target: PointCloud,
    *,
    max_distance: float,
    init: RigidTransform | None = None,
    method: Method = "point_to_plane",
    kernel: Kernel = "tukey",
    kernel_scale: float | None = None,
    max_iterations: int = 50,
    relative_fitness: float = 1e-6,
    relative_rmse: float = 1e-6,
    normal_knn: int = 20,
    check: bool = True,
    backend: Backend = "legacy",
    information: bool = True,
) -> RegistrationResult:
    """Refine ``init`` (source -> target) by ICP.

    Args:
        source: cloud to move, (n, 3) float64 points, unit u.
        target: fixed cloud, (m, 3) float64, unit u; its normals are used for point-to-plane
            (estimated from ``normal_knn`` neighbours when missing).
        max_distance: correspondence capture radius, unit u.
        init: starting guess (identity when None).
        method: "point_to_point" (SVD) or "point_to_plane" (linearised).
        kernel: robust loss on point-to-plane residuals: "none", "tukey" or "huber"
            (Open3D's point-to-point estimation has no kernel: ignored there).
        kernel_scale: kernel parameter, unit u (default max_distance / 3).
        max_iterations: iteration cap (count).
        relative_fitness, relative_rmse: stop when both change less than these (fractions).
        normal_knn: neighbours for normal estimation (count).
        check: also run :func:`check_alignment` (fills ``ok`` and ``reasons``).
        backend: "legacy" (Open3D ``pipelines.registration``, float64, fastest here: 5-7x
            faster than "tensor" on the bunny) or "tensor" (``t.pipelines.registration``,
            float32, reports ``iterations`` and ``converged``; legacy leaves them None).
        information: compute the (6, 6) information matrix for pose graphs (zeros if not).

    Returns:
        a :class:`RegistrationResult`.

    Raises:
        TooFewPointsError: a cloud has fewer than 10 points or all points identical.
        ValidationError: bad option values.
    """
    import open3d as o3d

    check_cloud(source, "source")
    check_cloud(target, "target")
    if not np.isfinite(max_distance) or max_distance <= 0:
        raise ValidationError(f"`max_distance` must be a finite number > 0, got {max_distance}")
    if max_iterations < 1:
        raise ValidationError(f"`max_iterations` must be >= 1, got {max_iterations}")
    if method not in ("point_to_point", "point_to_plane"):
        raise ValidationError(
            f"`method` must be 'point_to_point' or 'point_to_plane', got {method!r}"
        )
    if kernel not in ("none", "tukey", "huber"):
        raise ValidationError(f"`kernel` must be 'none', 'tukey' or 'huber', got {kernel!r}")
    if backend not in ("legacy", "tensor"):
        raise ValidationError(f"`backend` must be 'legacy' or 'tensor', got {backend!r}")
    start = init or RigidTransform.identity()
    if method == "point_to_plane" or check:
        target = _with_normals(target, knn=normal_knn)
    scale = kernel_scale if kernel_scale is not None else max_distance / 3.0
    with quiet_open3d():
        if backend == "legacy":
            M, fitness, rmse, n_corr, iterations, converged = _icp_legacy(
                source,
                target,
                max_distance,
                start,
                method,
                kernel,
                scale,
                (relative_fitness, relative_rmse, int(max_iterations)),
            )
        else:
            M, fitness, rmse, n_corr, iterations, converged = _icp_tensor(
                source,
                target,
                max_distance,
                start,
                method,
                kernel,
                scale,
                (relative_fitness, relative_rmse, int(max_iterations)),
            )
    U, _, Vt = np.linalg.svd(M[:3, :3])
    transform = RigidTransform(U @ Vt, M[:3, 3])
    info = (
        np.asarray(
            o3d.pipelines.registration.get_information_matrix_from_point_clouds(
                source.to_open3d(), target.to_open3d(), float(max_distance), transform.as_matrix()
            ),
            dtype=np.float64,
        )
        if information
        else np.zeros((6, 6))
    )
    result = RegistrationResult(
        transform=transform,
        fitness=fitness,
        inlier_rmse=rmse,
        correspondences=n_corr,
        iterations=iterations,
        converged=converged,
        information=info,
    )
    if not check:
        return result
    chk = check_alignment(source, target, transform, max_distance=max_distance)
    return _with_check(result, chk)


def capture_schedule(max_distance: float, stages: int, min_distance: float) -> list[float]:
    """Capture radii of a coarse-to-fine ICP: ``max_distance`` halved ``stages - 1`` times,
    never below ``min_distance`` (repeats dropped). Unit u in, unit u out."""
    if stages < 1:
        raise ValidationError(f"`stages` must be >= 1, got {stages}")
    radii = [float(max_distance)]
    for _ in range(stages - 1):
        nxt = max(radii[-1] / 2.0, float(min_distance))
        if nxt >= radii[-1]:
            break
        radii.append(nxt)
    return radii


def icp_coarse_to_fine(
    source: PointCloud,
    target: PointCloud,
    *,
    max_distance: float,
    stages: int = 3,
    min_distance: float = 0.0,
    init: RigidTransform | None = None,
    **options: Any,
) -> tuple[RegistrationResult, list[float]]:
    """ICP at shrinking capture radii (:func:`capture_schedule`), each from the last result.

    A wide radius pulls in a far initial guess but biases the pose where the scans overlap
    partly (points outside the overlap find wrong partners); a narrow one is unbiased but
    captures only a close guess. Halving the radius combines both: on PCL's bun0/bun4 pair
    from the identity (28 deg apart), point-to-plane at 5 spacings ends 1.15 deg from the
    pose of bun.conf; 5, 2.5 and 1.5 spacings end 0.50 deg from it.

    Args:
        source, target, init: as for :func:`icp`.
        max_distance: first capture radius, unit u.
        stages: number of radii (1: plain ICP).
        min_distance: smallest radius, unit u (e.g. 1.5 point spacings).
        options: further :func:`icp` options; the checks run at the last radius only.

    Returns:
        (result of the last stage with its checks, the radii used).
    """
    radii = capture_schedule(max_distance, stages, min_distance)
    check = bool(options.pop("check", True))
    start = init
    result: RegistrationResult | None = None
    for k, radius in enumerate(radii):
        last = k == len(radii) - 1
        result = icp(
            source,
            target,
            max_distance=radius,
            init=start,
            check=check and last,
            **{**options, "information": bool(options.get("information", True)) and last},
        )
        start = result.transform
    assert result is not None
    return result, radii


_Outcome = tuple[np.ndarray, float, float, int, int | None, bool | None]


def _icp_legacy(
    source: PointCloud,
    target: PointCloud,
    max_distance: float,
    start: RigidTransform,
    method: Method,
    kernel: Kernel,
    scale: float,
    criteria: tuple[float, float, int],
) -> _Outcome:
    import open3d as o3d

    reg = o3d.pipelines.registration
    if method == "point_to_plane":
        losses = {"tukey": reg.TukeyLoss, "huber": reg.HuberLoss}
        estimation = (
            reg.TransformationEstimationPointToPlane()
            if kernel == "none"
            else reg.TransformationEstimationPointToPlane(losses[kernel](scale))
        )
    else:
        estimation = reg.TransformationEstimationPointToPoint()
    out = reg.registration_icp(
        source.to_open3d(),
        target.to_open3d(),
        float(max_distance),
        start.as_matrix(),
        estimation,
        reg.ICPConvergenceCriteria(*criteria),
    )
    n_corr = len(np.asarray(out.correspondence_set))
    M = np.asarray(out.transformation, dtype=np.float64)
    return M, float(out.fitness), float(out.inlier_rmse), n_corr, None, None


def _icp_tensor(
    source: PointCloud,
    target: PointCloud,
    max_distance: float,
    start: RigidTransform,
    method: Method,
    kernel: Kernel,
    scale: float,
    criteria: tuple[float, float, int],
) -> _Outcome:
    import open3d as o3d

    reg = o3d.t.pipelines.registration
    if method == "point_to_plane":
        rk = reg.robust_kernel
        methods = {
            "tukey": rk.RobustKernelMethod.TukeyLoss,
            "huber": rk.RobustKernelMethod.HuberLoss,
        }
        estimation = (
            reg.TransformationEstimationPointToPlane()
            if kernel == "none"
            else reg.TransformationEstimationPointToPlane(rk.RobustKernel(methods[kernel], scale))
        )
    else:
        estimation = reg.TransformationEstimationPointToPoint()
    out = reg.icp(
        _to_tensor(source),
        _to_tensor(target),
        float(max_distance),
        start.as_matrix(),
        estimation,
        reg.ICPConvergenceCriteria(*criteria),
    )
    M = out.transformation.numpy().astype(np.float64)
    n_corr = _count_correspondences(out.correspondence_set.numpy())
    return (
        M,
        float(out.fitness),
        float(out.inlier_rmse),
        n_corr,
        int(out.num_iterations),
        bool(out.converged),
    )


def _count_correspondences(cs: np.ndarray) -> int:
    # Open3D's tensor API gives (n,) target indices with -1 for none, or (k, 2) pairs
    return int(np.count_nonzero(cs.reshape(-1) >= 0)) if cs.ndim == 1 else len(cs)


def _with_check(result: RegistrationResult, chk: AlignmentCheck) -> RegistrationResult:
    from dataclasses import replace

    return replace(result, check=chk, ok=chk.ok, reasons=chk.reasons)


def check_alignment(
    source: PointCloud,
    target: PointCloud,
    transform: RigidTransform,
    *,
    max_distance: float,
    min_overlap: float = 0.1,
    max_residual_ratio: float = 0.3,
    min_normal_agreement: float = 0.6,
    normal_knn: int = 20,
) -> AlignmentCheck:
    """Check an alignment ``source -> target`` beyond fitness and RMSE (see module docstring).

    Args:
        source, target: clouds, (n, 3) and (m, 3) float64, unit u (normals estimated if absent).
        transform: source -> target motion under test.
        max_distance: correspondence radius, unit u.
        min_overlap: least overlap fraction required on both sides (0..1).
        max_residual_ratio: largest allowed median point-to-plane residual / max_distance.
        min_normal_agreement: least fraction of correspondences with normals within 30 deg
            where the normals are clean; lowered to 3/4 of the normals' own consistency
            between neighbours (never below 0.4) where they are noisy.
        normal_knn: neighbours for normal estimation (count).

    Returns:
        an :class:`AlignmentCheck` with ``ok`` and ``reasons``.
    """
    src = _with_normals(source, knn=normal_knn).transformed(transform)
    tgt = _with_normals(target, knn=normal_knn)
    assert src.normals is not None and tgt.normals is not None
    tree_t, tree_s = cKDTree(tgt.points), cKDTree(src.points)
    d_st, i_st = tree_t.query(src.points, distance_upper_bound=max_distance)
    d_ts, _ = tree_s.query(tgt.points, distance_upper_bound=max_distance)
    hit = np.isfinite(d_st)
    overlap_s = float(hit.mean())
    overlap_t = float(np.isfinite(d_ts).mean())
    reasons: list[str] = []
    cos_bar = np.cos(np.radians(NORMAL_ANGLE_DEG))
    consistency = float("nan")
    required = float(min_normal_agreement)
    if hit.sum() < MIN_POINTS:
        residual_median = float("nan")
        ratio = float("nan")
        agreement = 0.0
        reasons.append(f"only {int(hit.sum())} correspondences within {max_distance:.4g}")
    else:
        j = i_st[hit]
        diff = src.points[hit] - tgt.points[j]
        plane = np.abs(np.einsum("ij,ij->i", diff, tgt.normals[j]))
        residual_median = float(np.median(plane))
        ratio = residual_median / max_distance
        cosang = np.abs(np.einsum("ij,ij->i", src.normals[hit], tgt.normals[j]))
        agreement = float(np.mean(cosang >= cos_bar))
        consistency = min(
            _neighbour_consistency(src, tree_s, np.flatnonzero(hit), cos_bar),
            _neighbour_consistency(tgt, tree_t, np.unique(j), cos_bar),
        )
        required = max(
            min(required, NORMAL_BAR_SHARE * consistency), min(required, NORMAL_BAR_FLOOR)
        )
    if min(overlap_s, overlap_t) < min_overlap:
        reasons.append(
            f"overlap {overlap_s:.1%} (source) / {overlap_t:.1%} (target) is below "
            f"{min_overlap:.0%}"
        )
    if np.isfinite(ratio) and ratio > max_residual_ratio:
        reasons.append(
            f"median residual {residual_median:.4g} is {ratio:.2f} of the capture radius "
            f"(a true alignment stays below {max_residual_ratio:.2f}): surfaces only touch"
        )
    if agreement < required:
        noisy = (
            f", lowered from {min_normal_agreement:.0%} because neighbouring normals within "
            f"one scan agree only {consistency:.0%}"
            if required < min_normal_agreement
            else ""
        )
        reasons.append(
            f"only {agreement:.0%} of correspondences have normals within "
            f"{NORMAL_ANGLE_DEG:.0f} deg (need {required:.0%}{noisy})"
        )
    return AlignmentCheck(
        overlap_source=overlap_s,
        overlap_target=overlap_t,
        residual_median=residual_median,
        residual_ratio=ratio,
        normal_agreement=agreement,
        ok=not reasons,
        reasons=tuple(reasons),
        normal_consistency=consistency,
        normal_required=required,
    )


def _neighbour_consistency(
    cloud: PointCloud, tree: cKDTree, index: np.ndarray, cos_bar: float
) -> float:
    """Fraction of the points ``index`` whose normal agrees within the angle bar with that of
    their nearest (distinct) neighbour in ``cloud``: the normals' own noise level."""
    assert cloud.normals is not None
    if len(cloud) < 2 or len(index) == 0:
        return 1.0
    _, nn = tree.query(cloud.points[index], k=2)
    other = np.where(nn[:, 0] == index, nn[:, 1], nn[:, 0])
    cos = np.abs(np.einsum("ij,ij->i", cloud.normals[index], cloud.normals[other]))
    return float(np.mean(cos >= cos_bar))
