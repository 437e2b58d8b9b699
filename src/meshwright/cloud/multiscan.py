"""Multi-scan registration: pairwise global registration, pose graph, checks per scan.

:func:`register_scans` registers every pair of scans without an initial guess
(:func:`meshwright.cloud.global_registration.register_global`), keeps the pairs whose failure
checks pass, picks the most connected scan as the reference, builds initial poses along a
maximum-overlap spanning tree, and optimises an Open3D ``PoseGraph`` (Levenberg-Marquardt,
with the ICP information matrices; edges Open3D finds inconsistent are pruned). The graph is
then refined once more: each kept pair is re-run by ICP from the optimised relative pose and
the graph re-optimised. Poses are finally expressed in the frame of scan 0 (or, when scan 0
could not be placed, in the frame of the reference scan: ``MultiScanResult.frame`` says which).

Written here (no library does it): pair selection, reference choice, spanning-tree
initialisation, the cycle-consistency check of kept edges after optimisation, and the report.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from meshwright.cloud.global_registration import (
    GlobalMethod,
    auto_voxel,
    check_voxel,
    prepare_scan,
    register_prepared,
)
from meshwright.cloud.icp import RegistrationResult, check_cloud, icp, quiet_open3d
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.progress import track
from meshwright.core.transform import RigidTransform


@dataclass(frozen=True)
class PairReport:
    """One candidate pair ``(source, target)`` of a multi-scan registration.

    Attributes:
        source, target: scan indices.
        result: the pairwise registration (source -> target) with its checks.
        used: whether the edge went into the pose graph and survived it.
        gap_deg, gap_shift: after optimisation, how far the final poses disagree with this
            edge (degrees, cloud unit): the cycle-consistency check.
    """

    source: int
    target: int
    result: RegistrationResult
    used: bool
    gap_deg: float
    gap_shift: float


@dataclass(frozen=True)
class MultiScanResult:
    """Poses of N scans in the frame of scan ``frame`` (scan 0 whenever it was placed).

    Attributes:
        poses: N rigid motions, each taking scan i's points into scan ``frame``'s frame,
            ``p_frame = T @ p_scan`` (identity for scans that could not be placed; see
            ``placed``).
        placed: (N,) bool: scan i is connected to the reference through trusted pairs.
        reference: index of the scan chosen as reference (the most connected).
        pairs: every candidate pair with its registration and checks.
        voxel: coarse voxel used, cloud unit.
        ok: every scan placed and every used edge consistent.
        reasons: what went wrong, one line each.
        frame: index of the scan whose frame the poses are in: 0, or the reference when
            scan 0 could not be placed.
    """

    poses: tuple[RigidTransform, ...]
    placed: np.ndarray
    reference: int
    pairs: tuple[PairReport, ...]
    voxel: float
    ok: bool
    reasons: tuple[str, ...]
    frame: int = 0


def _gap(T_st: RigidTransform, P_s: RigidTransform, P_t: RigidTransform) -> tuple[float, float]:
    d = (P_t.inverse() @ P_s).inverse() @ T_st
    return float(np.degrees(d.rotation_angle())), float(np.linalg.norm(d.t))


def _spanning_tree(
    n: int, edges: list[tuple[int, int, float, RigidTransform]], root: int
) -> tuple[dict[int, RigidTransform], set[tuple[int, int]]]:
    """Poses (scan -> root frame) along a maximum-weight spanning tree (Prim), tree edges."""
    poses = {root: RigidTransform.identity()}
    tree: set[tuple[int, int]] = set()
    while True:
        best: tuple[float, int, RigidTransform, tuple[int, int]] | None = None
        for s, t, w, T in edges:  # T maps s into t
            if (s in poses) == (t in poses):
                continue
            if best is not None and w <= best[0]:
                continue
            if t in poses:
                best = (w, s, poses[t] @ T, (s, t))
            else:
                best = (w, t, poses[s] @ T.inverse(), (s, t))
        if best is None:
            return poses, tree
        poses[best[1]] = best[2]
        tree.add(best[3])


def _optimise(
    n_nodes: list[int],
    poses: dict[int, RigidTransform],
    edges: list[tuple[int, int, RigidTransform, np.ndarray]],
    root: int,
    max_distance: float,
    tree: set[tuple[int, int]],
) -> tuple[dict[int, RigidTransform], list[bool]]:
    import open3d as o3d

    reg = o3d.pipelines.registration
    order = list(n_nodes)
    index = {scan: k for k, scan in enumerate(order)}
    graph = reg.PoseGraph()
    for scan in order:
        graph.nodes.append(reg.PoseGraphNode(poses[scan].as_matrix()))
    for s, t, T, info in edges:
        # Open3D edge (i, j, T): T maps node i's points into node j's frame
        graph.edges.append(
            reg.PoseGraphEdge(index[s], index[t], T.as_matrix(), info, uncertain=(s, t) not in tree)
        )
    option = reg.GlobalOptimizationOption(
        max_correspondence_distance=max_distance,
        edge_prune_threshold=0.25,
        preference_loop_closure=1.0,
        reference_node=index[root],
    )
    with quiet_open3d():
        reg.global_optimization(
            graph,
            reg.GlobalOptimizationLevenbergMarquardt(),
            reg.GlobalOptimizationConvergenceCriteria(),
            option,
        )
    out = {}
    for scan in order:
        M = np.asarray(graph.nodes[index[scan]].pose, dtype=np.float64)
        U, _, Vt = np.linalg.svd(M[:3, :3])
        out[scan] = RigidTransform(U @ Vt, M[:3, 3])
    kept = {(order[e.source_node_id], order[e.target_node_id]) for e in graph.edges}
    return out, [(s, t) in kept for s, t, _, _ in edges]


def pairs_to_retry(
    n: int, results: dict[tuple[int, int], RegistrationResult], *, min_edges: int = 2
) -> list[tuple[int, int]]:
    """Failed pairs worth a second, more robust attempt.

    A failed pair ``(i, j)`` is retried when scan i or j has fewer than ``min_edges`` trusted
    pairs, or when i and j lie in different connected parts of the trusted-pair graph. Pairs
    that do not overlap (the expensive case for RANSAC, which then runs all its iterations)
    are skipped once the scans on both sides are well connected.

    Args:
        n: number of scans.
        results: pairwise results keyed by ``(i, j)``.
        min_edges: trusted pairs a scan needs before its failed pairs are left alone.

    Returns:
        the pairs to retry, in the order of ``results``.
    """
    degree = np.zeros(n, dtype=np.int64)
    part = list(range(n))

    def root(k: int) -> int:
        while part[k] != k:
            part[k] = part[part[k]]
            k = part[k]
        return k

    for (i, j), r in results.items():
        if r.ok:
            degree[i] += 1
            degree[j] += 1
            part[root(i)] = root(j)
    return [
        (i, j)
        for (i, j), r in results.items()
        if not r.ok and (min(degree[i], degree[j]) < min_edges or root(i) != root(j))
    ]


def register_scans(
    clouds: Sequence[PointCloud],
    *,
    voxel: float | None = None,
    pairs: Sequence[tuple[int, int]] | None = None,
    seed: int = 0,
    max_gap_deg: float = 1.0,
    method: GlobalMethod = "auto",
    retry_min_edges: int = 1,
) -> MultiScanResult:
    """Register N scans with no initial guess and no manual reference.

    Args:
        clouds: N >= 2 scans, each (n_i, 3) float64 points in its own frame, one unit u.
        voxel: coarse voxel, unit u (default: :func:`auto_voxel`, RMS radius / 15); ICP
            refinement runs at voxel / 3.
        pairs: candidate pairs ``(i, j)`` (default: all pairs).
        seed: RANSAC seed (runs repeat exactly; FGR needs none).
        method: pairwise coarse step (see :func:`register_global`): "auto" (default: FGR on
            every pair, then RANSAC on the failed pairs that :func:`pairs_to_retry` selects,
            i.e. only where a scan is still poorly connected: non-overlapping pairs, where
            RANSAC runs all its iterations, are not retried once both sides are connected),
            "ransac" (RANSAC on every pair) or "fgr" (FGR only: it missed a true pair once
            the scans were rotated, leaving a scan unplaced); wrong coarse estimates of any
            are caught by the pairwise checks.
        retry_min_edges: with "auto", failed pairs of a scan with fewer trusted pairs than
            this are retried by RANSAC (1: only to connect scans; 2: also to give every
            scan a second, redundant pair, 2.4x the time on the six bunny scans).
        max_gap_deg: a used edge whose relative pose disagrees with the optimised poses by
            more than this (degrees) or by more than one voxel is reported as inconsistent.

    Returns:
        a :class:`MultiScanResult`: poses into scan 0's frame (the reference's where scan 0
        could not be placed), per-pair overlap and checks.

    Raises:
        ValidationError: fewer than two clouds or bad pair indices.
        TooFewPointsError: an empty or degenerate scan.
    """
    scans = list(clouds)
    n = len(scans)
    if n < 2:
        raise ValidationError(f"`clouds` must hold at least 2 scans, got {n}")
    for i, c in enumerate(scans):
        check_cloud(c, f"clouds[{i}]")
    v = auto_voxel(scans) if voxel is None else float(voxel)
    if not np.isfinite(v) or v <= 0:
        raise ValidationError(f"`voxel` must be a finite number > 0, got {voxel}")
    fine = v / 3.0
    cand = [(i, j) for i in range(n) for j in range(i + 1, n)] if pairs is None else list(pairs)
    for i, j in cand:
        if not (0 <= i < n and 0 <= j < n) or i == j:
            raise ValidationError(f"`pairs` holds an invalid pair ({i}, {j}) for {n} scans")

    if method not in ("ransac", "fgr", "auto"):
        raise ValidationError(f"`method` must be 'ransac', 'fgr' or 'auto', got {method!r}")
    for i, c in enumerate(scans):
        check_voxel(c, v, name=f"scan {i}")
    prepared = [
        prepare_scan(c, voxel=v, fine_voxel=fine)
        for c in track(scans, "down-sampling scans, features")
    ]
    # radii of the pose graph and of the second ICP round: the scans' working lengths (the
    # voxels, or 1.25 point spacings where a scan is sparser than its voxel)
    coarse_len = max(p.length for p in prepared)
    fine = max(p.fine_length for p in prepared)
    results: dict[tuple[int, int], RegistrationResult] = {}
    first = "fgr" if method == "auto" else method
    for i, j in track(cand, "registering pairs"):
        results[(i, j)] = register_prepared(prepared[j], prepared[i], seed=seed, method=first)
    if method == "auto":
        retry = pairs_to_retry(n, results, min_edges=retry_min_edges)
        for i, j in track(retry, "RANSAC on unresolved pairs"):
            results[(i, j)] = register_prepared(prepared[j], prepared[i], seed=seed)
    # result (i, j) maps scan j into scan i
    good = [(j, i, r) for (i, j), r in results.items() if r.ok]
    degree = np.zeros(n)
    for s, t, r in good:
        w = min(r.check.overlap_source, r.check.overlap_target) if r.check else 0.0
        degree[s] += 1 + 1e-3 * w
        degree[t] += 1 + 1e-3 * w
    reference = int(np.argmax(degree))
    weights = [
        (s, t, min(r.check.overlap_source, r.check.overlap_target) if r.check else 0.0, r.transform)
        for s, t, r in good
    ]
    init, tree = _spanning_tree(n, weights, reference)
    placed_scans = sorted(init)
    edges = [(s, t, r.transform, r.information) for s, t, r in good if s in init and t in init]
    poses, kept = init, [True] * len(edges)
    if len(placed_scans) > 1:
        poses, kept = _optimise(placed_scans, init, edges, reference, 1.5 * fine, tree)
        # second round: ICP from the optimised relative poses, finer information matrices
        fine_clouds = {k: prepared[k].fine for k in placed_scans}
        refined = []
        for (s, t, _, _), keep in zip(edges, kept, strict=True):
            if not keep:
                continue
            rel = poses[t].inverse() @ poses[s]
            r = icp(fine_clouds[s], fine_clouds[t], max_distance=1.5 * fine, init=rel, check=False)
            refined.append((s, t, r.transform, r.information))
        poses, kept2 = _optimise(placed_scans, poses, refined, reference, 1.5 * fine, tree)
        kept_pairs = {(s, t) for (s, t, _, _), k in zip(refined, kept2, strict=True) if k}
    else:
        kept_pairs = set()

    reasons: list[str] = []
    placed = np.array([k in poses for k in range(n)])
    frame = 0 if placed[0] else reference
    if not placed[0]:
        reasons.append(
            f"scan 0 is not connected to the reference by any trusted pair: poses are in the "
            f"frame of scan {reference}"
        )
    base = poses[frame].inverse()
    final = tuple(
        (base @ poses[k]) if placed[k] and k != frame else RigidTransform.identity()
        for k in range(n)
    )
    for k in np.flatnonzero(~placed):
        reasons.append(f"scan {k} could not be placed: no pair with it passed the checks")
    reports = []
    for (i, j), r in results.items():
        s, t = j, i
        used = (s, t) in kept_pairs
        if placed[s] and placed[t]:
            gd, gs = _gap(r.transform, final[s], final[t])
        else:
            gd, gs = float("nan"), float("nan")
        if used and (gd > max_gap_deg or gs > coarse_len):
            reasons.append(
                f"pair {s}->{t}: optimised poses disagree with the pair by {gd:.2f} deg, "
                f"{gs:.4g} (cycle inconsistency)"
            )
        reports.append(PairReport(s, t, r, used, gd, gs))
    if not good:
        reasons.append("no pair of scans passed the failure checks")
    if not any(placed):  # pragma: no cover - the reference is always placed
        raise TooFewPointsError("no scan could be placed")
    return MultiScanResult(
        poses=final,
        placed=placed,
        reference=reference,
        pairs=tuple(reports),
        voxel=v,
        ok=not reasons,
        reasons=tuple(reasons),
        frame=frame,
    )
