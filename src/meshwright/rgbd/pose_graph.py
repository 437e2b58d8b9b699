"""Keyframes, loop closure and pose-graph optimisation of an RGB-D trajectory.

Tracking frame to frame (or frame to model) drifts; when the camera comes back to a place it
saw long ago the drift shows as a gap between two keyframes that see the same surface. This
module

1. picks keyframes (:func:`select_keyframes`: every ``every`` frames, or earlier after a large
   motion),
2. lists loop candidates (:func:`loop_candidates`: keyframes close in pose, position and
   viewing direction, but far apart in time and in the path travelled between them),
3. verifies each candidate by registering the two keyframes' maps with
   :func:`meshwright.rgbd.odometry.track` (hybrid point-to-plane + photometric ICP) from the
   current relative pose; a loop is accepted when tracking succeeds with enough overlap,
4. optimises the pose graph of the keyframes (odometry edges between consecutive keyframes,
   loop edges marked uncertain) with Open3D's ``global_optimization`` (Levenberg-Marquardt
   with a robust line process that prunes wrong loops, Choi et al. 2015),
5. moves every other frame with its keyframes: the correction of the two keyframes around a
   frame is interpolated (rotation by slerp, translation linearly) and applied on the right,
   so the motion between a frame and its keyframe is kept.

Only the glue is hand-written; the optimiser is Open3D's.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from meshwright.core.errors import ValidationError
from meshwright.rgbd.odometry import FrameMaps, frame_maps, track

__all__ = ["close_loops", "loop_candidates", "optimise_trajectory", "select_keyframes"]


def _check_poses(poses: Any) -> np.ndarray:
    P = np.asarray(poses, dtype=np.float64)
    if P.ndim != 3 or P.shape[1:] != (4, 4) or len(P) == 0:
        raise ValidationError(f"poses must be an (n, 4, 4) array, got shape {P.shape}")
    if not np.all(np.isfinite(P)):
        raise ValidationError("poses hold non-finite values")
    return P


def _angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


def select_keyframes(
    poses: Any, *, every: int = 10, max_translation: float = 0.3, max_rotation_deg: float = 20.0
) -> list[int]:
    """Keyframe indices: the first frame, then every ``every`` frames or sooner once the camera
    moved ``max_translation`` metres or turned ``max_rotation_deg`` from the last keyframe; the
    last frame is always one."""
    P = _check_poses(poses)
    if every < 1:
        raise ValidationError(f"`every` must be >= 1, got {every}")
    keys = [0]
    for i in range(1, len(P)):
        rel = np.linalg.inv(P[keys[-1]]) @ P[i]
        if (
            i - keys[-1] >= every
            or np.linalg.norm(rel[:3, 3]) > max_translation
            or _angle_deg(rel[:3, :3]) > max_rotation_deg
        ):
            keys.append(i)
    if keys[-1] != len(P) - 1:
        keys.append(len(P) - 1)
    return keys


def loop_candidates(
    poses: Any,
    keyframes: Sequence[int],
    *,
    max_distance: float = 0.5,
    max_angle_deg: float = 30.0,
    min_gap: int = 30,
    min_path: float = 1.0,
    path_ratio: float = 3.0,
    max_candidates: int = 3,
) -> list[tuple[int, int]]:
    """Pairs ``(older, newer)`` of keyframes at most ``max_distance`` metres and
    ``max_angle_deg`` of viewing direction apart but at least ``min_gap`` frames apart in time,
    where the camera went away and came back: the path travelled between them is at least
    ``min_path`` metres and ``path_ratio`` times their distance (a camera creeping along a
    wall makes no loops: its old neighbours constrain less than its own tracking). For each
    newer keyframe the ``max_candidates`` nearest older ones."""
    P = _check_poses(poses)
    steps = np.linalg.norm(np.diff(P[:, :3, 3], axis=0), axis=1)
    travelled = np.concatenate([[0.0], np.cumsum(steps)])
    out: list[tuple[int, int]] = []
    for b in keyframes:
        found = []
        for a in keyframes:
            if b - a < min_gap:
                continue
            dist = float(np.linalg.norm(P[a][:3, 3] - P[b][:3, 3]))
            path = float(travelled[b] - travelled[a])
            if path < max(min_path, path_ratio * dist):
                continue
            view = float(np.degrees(np.arccos(np.clip(P[a][:3, 2] @ P[b][:3, 2], -1.0, 1.0))))
            if dist <= max_distance and view <= max_angle_deg:
                found.append((dist + 0.01 * view, a))
        for _, a in sorted(found)[:max_candidates]:
            out.append((int(a), int(b)))
    return out


def _interpolate(P: np.ndarray, keys: list[int], corrected: dict[int, np.ndarray]) -> np.ndarray:
    """Every frame moved with the keyframes around it (right-applied, interpolated)."""
    out = P.copy()
    local = {k: np.linalg.inv(P[k]) for k in keys}
    for i in range(len(P)):
        pos = int(np.searchsorted(keys, i))
        if pos < len(keys) and keys[pos] == i:
            out[i] = corrected[i]
            continue
        a = keys[max(pos - 1, 0)]
        b = keys[min(pos, len(keys) - 1)]
        A = corrected[a] @ local[a] @ P[i]
        if a == b:
            out[i] = A
            continue
        B = corrected[b] @ local[b] @ P[i]
        s = (i - a) / float(b - a)
        rots = Rotation.from_matrix(np.stack([A[:3, :3], B[:3, :3]]))
        out[i][:3, :3] = Slerp([0.0, 1.0], rots)([s]).as_matrix()[0]
        out[i][:3, 3] = (1.0 - s) * A[:3, 3] + s * B[:3, 3]
    return out


def optimise_trajectory(
    poses: Any,
    keyframe_maps: Mapping[int, FrameMaps],
    K: Any,
    *,
    max_distance: float = 0.5,
    max_angle_deg: float = 30.0,
    min_gap: int = 30,
    min_path: float = 1.0,
    path_ratio: float = 3.0,
    min_inlier_fraction: float = 0.3,
    max_correction: float = 0.3,
    max_correspondence_distance: float = 0.03,
    preference_loop_closure: float = 1.0,
    edge_prune_threshold: float = 0.25,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Close loops over keyframes and optimise the pose graph.

    Args:
        poses: (n, 4, 4) camera-to-world poses of all frames (tracked, drifting).
        keyframe_maps: frame index -> :func:`~meshwright.rgbd.odometry.frame_maps` of that
            keyframe (with intensity where there is colour); its keys are the keyframes.
        K: (3, 3) intrinsics of the maps.
        max_distance, max_angle_deg, min_gap, min_path, path_ratio: loop candidates
            (:func:`loop_candidates`).
        min_inlier_fraction: overlap a verified loop needs (share of the newer keyframe's
            pixels that found a correspondence).
        max_correction: largest change (metres; degrees = 100 x this) a loop may make to
            the current relative pose of its two keyframes.
        max_correspondence_distance, preference_loop_closure, edge_prune_threshold: Open3D's
            ``GlobalOptimizationOption`` (line-process scale, weight of the loop edges, pruning).

    Returns:
        ``(poses, info)``: the corrected (n, 4, 4) poses and a dict (``keyframes``,
        ``candidates``, ``verified``, ``accepted`` loop counts, ``loops``: per candidate the
        pair, outcome and reason, ``largest_move_m``).
    """
    import open3d as o3d

    P = _check_poses(poses)
    keys = sorted(int(k) for k in keyframe_maps)
    if any(k < 0 or k >= len(P) for k in keys):
        raise ValidationError(f"keyframe indices must lie in 0..{len(P) - 1}")
    info: dict[str, Any] = {
        "keyframes": len(keys),
        "candidates": 0,
        "verified": 0,
        "accepted": 0,
        "loops": [],
        "largest_move_m": 0.0,
    }
    if len(keys) < 3:
        return P.copy(), info
    pairs = loop_candidates(
        P,
        keys,
        max_distance=max_distance,
        max_angle_deg=max_angle_deg,
        min_gap=min_gap,
        min_path=min_path,
        path_ratio=path_ratio,
    )
    info["candidates"] = len(pairs)
    node = {k: n for n, k in enumerate(keys)}
    graph = o3d.pipelines.registration.PoseGraph()
    for k in keys:
        graph.nodes.append(o3d.pipelines.registration.PoseGraphNode(P[k]))
    # odometry edges keep the tracked relative poses; their information is measured
    for a, b in itertools.pairwise(keys):
        rel = np.linalg.inv(P[a]) @ P[b]
        res = track(None, None, K, keyframe_maps[a], source=keyframe_maps[b], init=rel)
        inf = res.information if res.ok and np.any(res.information) else np.eye(6) * 1e3
        graph.edges.append(
            o3d.pipelines.registration.PoseGraphEdge(node[b], node[a], rel, inf, uncertain=False)
        )
    for a, b in pairs:
        rel = np.linalg.inv(P[a]) @ P[b]
        res = track(
            None,
            None,
            K,
            keyframe_maps[a],
            source=keyframe_maps[b],
            init=rel,
            max_translation=max_correction,
            max_rotation_deg=100.0 * max_correction,
        )
        entry = {
            "older": a,
            "newer": b,
            "inlier_fraction": round(float(res.inlier_fraction), 4),
            "rmse_m": float(res.rmse) if np.isfinite(res.rmse) else None,
            "accepted": False,
            "reason": res.reason,
        }
        if res.ok and res.inlier_fraction < min_inlier_fraction:
            entry["reason"] = (
                f"too little overlap: {res.inlier_fraction:.0%} of the pixels matched "
                f"(at least {min_inlier_fraction:.0%} needed)"
            )
        elif res.ok:
            info["verified"] += 1
            entry["accepted"] = True
            graph.edges.append(
                o3d.pipelines.registration.PoseGraphEdge(
                    node[b], node[a], res.transform, res.information, uncertain=True
                )
            )
        info["loops"].append(entry)
    if info["verified"] == 0:
        return P.copy(), info
    option = o3d.pipelines.registration.GlobalOptimizationOption(
        max_correspondence_distance=max_correspondence_distance,
        edge_prune_threshold=edge_prune_threshold,
        preference_loop_closure=preference_loop_closure,
        reference_node=0,
    )
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        o3d.pipelines.registration.global_optimization(
            graph,
            o3d.pipelines.registration.GlobalOptimizationLevenbergMarquardt(),
            o3d.pipelines.registration.GlobalOptimizationConvergenceCriteria(),
            option,
        )
    # loops the line process kept (pruned edges are removed from the graph)
    kept = {(keys[e.target_node_id], keys[e.source_node_id]) for e in graph.edges if e.uncertain}
    for entry in info["loops"]:
        if entry["accepted"] and (entry["older"], entry["newer"]) not in kept:
            entry["accepted"] = False
            entry["reason"] = "pruned by the pose-graph optimisation (inconsistent loop)"
    info["accepted"] = sum(1 for e in info["loops"] if e["accepted"])
    if info["accepted"] == 0:
        return P.copy(), info
    corrected = {k: np.asarray(graph.nodes[node[k]].pose, dtype=np.float64) for k in keys}
    out = _interpolate(P, keys, corrected)
    info["largest_move_m"] = float(np.max(np.linalg.norm(out[:, :3, 3] - P[:, :3, 3], axis=1)))
    return out, info


def close_loops(
    poses: Mapping[int, np.ndarray],
    keyframes: Sequence[Mapping[str, Any]],
    K: Any,
    *,
    voxel: float = 0.008,
    **options: Any,
) -> tuple[dict[int, np.ndarray], dict[str, Any]]:
    """:func:`optimise_trajectory` for a pipeline's records.

    Args:
        poses: frame index -> camera-to-world pose of every placed frame.
        keyframes: dicts with ``index``, ``depth`` and ``intensity`` (or ``maps``, the
            keyframe's :class:`~meshwright.rgbd.odometry.FrameMaps`).
        K: (3, 3) intrinsics.
        voxel: the fusion voxel, metres (sets the line-process scale, 4 voxels).
        options: passed on to :func:`optimise_trajectory`.

    Returns:
        ``(poses, info)`` with the same keys as ``poses``.
    """
    order = sorted(int(i) for i in poses)
    if not order:
        return {}, {"keyframes": 0, "candidates": 0, "verified": 0, "accepted": 0, "loops": []}
    pos = {i: n for n, i in enumerate(order)}
    P = np.stack([np.asarray(poses[i], dtype=np.float64) for i in order])
    maps: dict[int, FrameMaps] = {}
    for kf in keyframes:
        i = int(kf["index"])
        if i not in pos:
            continue
        m = kf.get("maps")
        maps[pos[i]] = m if m is not None else frame_maps(kf["depth"], kf.get("intensity"), K)
    options.setdefault("max_correspondence_distance", 4.0 * voxel)
    # min_gap counts frames of the placed sequence
    out, info = optimise_trajectory(P, maps, K, **options)
    for entry in info["loops"]:
        entry["older"] = order[entry["older"]]
        entry["newer"] = order[entry["newer"]]
    return {i: out[pos[i]] for i in order}, info
