"""RGB-D tracking: KinectFusion ICP with a photometric term (frame-to-frame or frame-to-model).

:func:`track` aligns a new depth frame (the source) with model maps (the target): the vertex,
normal and intensity maps of a previous frame (:func:`frame_maps`) or the raycast of a TSDF
volume at the reference pose (``TSDFVolume.raycast``), both in the reference camera frame.

The method (Newcombe et al., *KinectFusion*, ISMAR 2011, sec. 3.5): projective data
association (source vertices moved by the current estimate and projected into the target
maps), point-to-plane residuals, distance and normal-angle gates, a coarse-to-fine pyramid and
Gauss-Newton on se(3). Beside it the photometric term of the hybrid RGB-D odometry
(Steinbruecker et al. 2011, Kerl et al. 2013, as Open3D's
``RGBDOdometryJacobianFromHybridTerm``): the intensity difference ``I_ref(pi(T p)) - I_new(p)``
with the reference image gradients, on the same correspondences, weighted against the geometric
residual by their noise scales. Both residuals get Huber weights. It fixes the directions depth
alone leaves free (a wall, a floor). The normal equations are accumulated in numba
(:mod:`._odometry_kernels`).

Failures are detected and named: no valid depth, too few correspondences (inlier fraction),
a large residual, ill-conditioned normal equations, an implausible motion from the initial
guess. ``TrackResult.ok`` is then False and ``reason`` says why.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Protocol

import cv2
import numba
import numpy as np

from meshwright.core.errors import ValidationError
from meshwright.rgbd import _odometry_kernels as _k

__all__ = [
    "FrameMaps",
    "ModelMaps",
    "TrackResult",
    "frame_maps",
    "intensity_from_color",
    "track",
    "track_sequence",
]

#: depth steps larger than this fraction of the depth are edges (no normal, no averaging)
_MAX_JUMP = 0.05
#: kernels on fewer pixels run on one thread: a parallel region costs a thread hand-over,
#: and on a busy machine (other processes on the cores) each one waits for a time slice
#: (measured: a 160 x 120 reduction 1.2 ms on one thread, 16 ms on two beside one busy core)
_SERIAL_BELOW = 50_000


@contextmanager
def _threads_for(pixels: int) -> Iterator[None]:
    """One numba thread for small kernels, the configured count otherwise."""
    if pixels >= _SERIAL_BELOW:
        yield
        return
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(before)


class ModelMaps(Protocol):
    """What :func:`track` reads from a target: maps in the reference camera frame."""

    @property
    def depth(self) -> np.ndarray: ...
    @property
    def vertex(self) -> np.ndarray: ...
    @property
    def normal(self) -> np.ndarray: ...
    @property
    def valid(self) -> np.ndarray: ...


@dataclass(frozen=True, eq=False)
class FrameMaps:
    """Vertex, normal and intensity maps of one depth frame, in its camera frame.

    Attributes:
        depth: (h, w) float32 depth, metres; 0 = invalid.
        vertex: (h, w, 3) float32 camera-frame points, metres; NaN where invalid.
        normal: (h, w, 3) float32 unit normals facing the camera; NaN where unknown.
        intensity: (h, w) float32 in [0, 1], or None.
        valid: (h, w) bool, depth and normal known.
        K: (3, 3) float64 intrinsics the maps were computed with.
    """

    depth: np.ndarray
    vertex: np.ndarray
    normal: np.ndarray
    intensity: np.ndarray | None
    valid: np.ndarray
    K: np.ndarray
    _pyramid: dict[int, list[tuple[Any, ...]]] = field(
        default_factory=dict, repr=False, compare=False
    )

    @property
    def color(self) -> None:
        return None


@dataclass(frozen=True)
class TrackResult:
    """Outcome of :func:`track`.

    Attributes:
        transform: (4, 4) source camera -> reference camera (``cam_to_world_new =
            cam_to_world_ref @ transform``).
        rmse: point-to-plane rms residual of the inliers at the finest level, metres.
        inlier_fraction: share of the source pixels with valid depth that found a
            correspondence at the finest level.
        photometric_rmse: rms intensity residual (intensities in [0, 1]); NaN without it.
        iterations: Gauss-Newton iterations over all levels.
        converged: the last level's update fell below the tolerance.
        ok: the result passed the failure checks.
        reason: why not (empty when ok).
        information: (6, 6) geometric information matrix ``sum J^T J`` of the point-to-plane
            residuals at the result, order (rotation, translation) as Open3D's pose graph.
        condition: condition number of the final normal equations.
    """

    transform: np.ndarray
    rmse: float
    inlier_fraction: float
    photometric_rmse: float
    iterations: int
    converged: bool
    ok: bool
    reason: str
    information: np.ndarray
    condition: float = float("nan")


def intensity_from_color(color: np.ndarray) -> np.ndarray:
    """(h, w) float32 intensity in [0, 1] of an (h, w, 3) uint8 RGB image (or pass-through)."""
    c = np.asarray(color)
    if c.ndim == 2:
        out = c.astype(np.float32)
        return out / 255.0 if c.dtype == np.uint8 else out
    if c.ndim != 3 or c.shape[2] != 3:
        raise ValidationError(f"colour must be (h, w, 3) RGB, got shape {c.shape}")
    if c.dtype != np.uint8:
        c = np.clip(c, 0, 255).astype(np.uint8)
    return cv2.cvtColor(c, cv2.COLOR_RGB2GRAY).astype(np.float32) / np.float32(255.0)


def _check_K(K: Any) -> np.ndarray:
    Km = np.asarray(K, dtype=np.float64)
    if Km.shape != (3, 3) or not np.all(np.isfinite(Km)) or Km[0, 0] <= 0 or Km[1, 1] <= 0:
        raise ValidationError(f"`K` must be a finite (3, 3) intrinsics matrix, got {Km.tolist()}")
    return Km


def _check_depth(depth: Any) -> np.ndarray:
    d = np.asarray(depth)
    if d.ndim != 2 or d.size == 0:
        raise ValidationError(f"depth must be an (h, w) image, got shape {d.shape}")
    d = np.ascontiguousarray(d, dtype=np.float32)
    return np.where(np.isfinite(d), d, np.float32(0.0)).astype(np.float32, copy=False)


def frame_maps(
    depth: Any,
    intensity: Any,
    K: Any,
    *,
    min_depth: float = 0.1,
    max_depth: float = 10.0,
    bilateral: tuple[float, float] | None = None,
) -> FrameMaps:
    """Vertex, normal and intensity maps of one frame (the target of frame-to-frame tracking).

    Args:
        depth: (h, w) depth, metres, 0 = invalid.
        intensity: (h, w) intensity in [0, 1], an (h, w, 3) uint8 RGB image, or None.
        K: (3, 3) intrinsics, pixels.
        min_depth, max_depth: depths outside count as invalid, metres.
        bilateral: ``(sigma_depth m, sigma_space px)`` of the bilateral filter applied to the
            depth before the vertex and normal maps (KinectFusion), or None.
    """
    d = _check_depth(depth)
    Km = _check_K(K)
    if bilateral is not None:
        sd, ss = bilateral
        filtered = cv2.bilateralFilter(d, int(2 * round(ss) + 1), float(sd), float(ss))
        d = np.where(d > 0, filtered, np.float32(0.0)).astype(np.float32)
    vertex = _k.vertex_map(d, Km[0, 0], Km[1, 1], Km[0, 2], Km[1, 2], min_depth, max_depth)
    normal = _k.normal_map(vertex, _MAX_JUMP)
    valid = np.isfinite(normal[..., 0])
    inten = None
    if intensity is not None:
        inten = intensity_from_color(intensity)
        if inten.shape != d.shape:
            raise ValidationError(
                f"intensity image is {inten.shape[1]} x {inten.shape[0]} px but the depth is "
                f"{d.shape[1]} x {d.shape[0]} px"
            )
    d = np.where(np.isfinite(vertex[..., 2]), d, np.float32(0.0))
    return FrameMaps(d, vertex, normal, inten, valid, Km)


def _model_intensity(model: Any) -> np.ndarray | None:
    inten = getattr(model, "intensity", None)
    if inten is None:
        color = getattr(model, "color", None)
        if color is None:
            return None
        inten = intensity_from_color(color)
    inten = np.asarray(inten, dtype=np.float32)
    valid = np.asarray(model.valid, dtype=bool)
    if not isinstance(model, FrameMaps):
        inten = np.where(valid, inten, np.float32(np.nan))
    return inten


def _gradients(img: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed intensity derivatives per pixel (Sobel / 8 after a 3 x 3 Gaussian)."""
    filled = np.where(np.isfinite(img), img, np.float32(0.0)).astype(np.float32)
    smooth = cv2.GaussianBlur(filled, (3, 3), 0)
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    bad = ~np.isfinite(img)
    if bad.any():
        # a derivative next to a missing intensity is unknown
        bad = cv2.dilate(bad.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        gx[bad] = np.nan
        gy[bad] = np.nan
        smooth = np.where(bad, np.float32(np.nan), smooth)
    return gx, gy, smooth


def _level_K(K: np.ndarray, level: int) -> np.ndarray:
    """Intrinsics of pyramid level ``level`` (2 x 2 block averages: centre at 2u + 0.5)."""
    Kl = K.copy()
    for _ in range(level):
        Kl[0, 0] /= 2.0
        Kl[1, 1] /= 2.0
        Kl[0, 2] = (Kl[0, 2] - 0.5) / 2.0
        Kl[1, 2] = (Kl[1, 2] - 0.5) / 2.0
    return Kl


def _pyramid(
    vertex: np.ndarray, normal: np.ndarray, intensity: np.ndarray | None, levels: int
) -> list[tuple[Any, ...]]:
    """[(vertex, normal, intensity, gx, gy)] finest first; normals recomputed on coarse levels."""
    h, w = vertex.shape[:2]
    inten = np.full((h, w), np.nan, np.float32) if intensity is None else intensity
    out: list[tuple[Any, ...]] = []
    v, n, i = vertex, normal, inten
    for lev in range(levels):
        if lev > 0:
            with _threads_for(v.shape[0] * v.shape[1] // 4):
                v, i = _k.downsample(v, i, _MAX_JUMP)
                n = _k.normal_map(v, _MAX_JUMP)
        if intensity is None:
            out.append((v, n, i, i, i, False))
        else:
            gx, gy, smooth = _gradients(i)
            out.append((v, n, smooth, gx, gy, True))
    return out


def _target_pyramid(model: Any, levels: int) -> list[tuple[Any, ...]]:
    if isinstance(model, FrameMaps):
        cached = model._pyramid.get(levels)
        if cached is None:
            cached = _pyramid(model.vertex, model.normal, model.intensity, levels)
            model._pyramid[levels] = cached
        return cached
    for name in ("vertex", "normal", "valid"):
        if getattr(model, name, None) is None:
            raise ValidationError(
                f"the model maps have no `{name}`; pass FrameMaps or a TSDF raycast"
            )
    valid = np.asarray(model.valid, dtype=bool)
    vertex = np.where(valid[..., None], np.asarray(model.vertex, np.float32), np.nan)
    normal = np.where(valid[..., None], np.asarray(model.normal, np.float32), np.nan)
    return _pyramid(
        vertex.astype(np.float32), normal.astype(np.float32), _model_intensity(model), levels
    )


def _exp_se3(xi: np.ndarray) -> np.ndarray:
    """4 x 4 of the increment (omega, v): Rodrigues rotation, translation v."""
    w = xi[:3]
    th = float(np.linalg.norm(w))
    T = np.eye(4)
    if th > 1e-12:
        k = w / th
        Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        T[:3, :3] = np.eye(3) + np.sin(th) * Kx + (1 - np.cos(th)) * (Kx @ Kx)
    T[:3, 3] = xi[3:]
    return T


def _fail(T: np.ndarray, reason: str, iters: int = 0, **stats: float) -> TrackResult:
    return TrackResult(
        transform=T,
        rmse=float(stats.get("rmse", np.nan)),
        inlier_fraction=float(stats.get("inlier_fraction", 0.0)),
        photometric_rmse=float(stats.get("photometric_rmse", np.nan)),
        iterations=iters,
        converged=False,
        ok=False,
        reason=reason,
        information=np.zeros((6, 6)),
        condition=float(stats.get("condition", np.nan)),
    )


def track(
    depth: Any,
    intensity: Any,
    K: Any,
    model: ModelMaps | FrameMaps,
    *,
    init: Any = None,
    levels: int = 3,
    iterations: tuple[int, ...] = (10, 4, 2),
    photometric_weight: float | None = None,
    distance_threshold: float = 0.08,
    normal_angle_deg: float = 30.0,
    geometric_sigma: float = 0.005,
    photometric_sigma: float = 0.05,
    depth_weight: bool = True,
    fine_stride: int = 2,
    min_inlier_fraction: float = 0.25,
    max_rmse: float = 0.03,
    max_condition: float = 1e6,
    max_translation: float = 0.3,
    max_rotation_deg: float = 30.0,
    source: FrameMaps | None = None,
    tolerance: float = 1e-5,
) -> TrackResult:
    """Pose of a new RGB-D frame relative to model maps (hybrid point-to-plane + photometric ICP).

    Args:
        depth: (h, w) depth of the new frame, metres, 0 = invalid (ignored with ``source``).
        intensity: its (h, w) intensity in [0, 1] or (h, w, 3) uint8 RGB, or None
            (geometry only).
        K: (3, 3) intrinsics of the new frame and of the model maps, pixels.
        model: target maps in the reference camera frame: :func:`frame_maps` of a previous
            frame or a TSDF raycast (``depth, vertex, normal, valid`` and ``intensity`` or
            ``color``); intensity comes from its colour when it has no ``intensity``.
        init: (4, 4) initial source -> reference transform (default identity).
        levels: pyramid levels (2 x 2 block averages).
        iterations: Gauss-Newton iterations per level, coarse to fine (the last ``levels``
            entries are used; missing coarse entries repeat the first).
        photometric_weight: weight of the photometric term against the geometric one (0 =
            geometric ICP only), after both are divided by their noise scales. None: 1 against
            :class:`FrameMaps` (frame to frame / keyframe), 2 against any other model (a TSDF
            raycast, whose averaged surface constrains less than a frame's own depth; on the
            7-Scenes frames 400-599 frame-to-model ATE 6.2 / 2.7 cm at 1, 3.7 / 2.8 cm at 2).
        distance_threshold: correspondence gate on the 3D distance, metres.
        normal_angle_deg: correspondence gate on the normal angle, degrees.
        geometric_sigma: noise scale and Huber threshold of the point-to-plane residual, m.
        photometric_sigma: the same for the intensity residual.
        depth_weight: weight geometric residuals by ``1 / z^2`` (Kinect noise grows as z^2).
        fine_stride: use every n-th pixel (rows and columns) on the finest level.
        min_inlier_fraction, max_rmse, max_condition, max_translation, max_rotation_deg:
            failure checks (share of valid source pixels with a correspondence; point-to-plane
            rms, metres; condition number of the normal equations; change from ``init``,
            metres and degrees).
        source: the new frame's :func:`frame_maps`, to skip recomputing them.
        tolerance: stop a level when the update is below this (radians / metres).

    Returns:
        :class:`TrackResult` (``transform`` maps the new camera frame to the reference one).
    """
    Km = _check_K(K)
    T0 = np.eye(4) if init is None else np.asarray(init, dtype=np.float64)
    if T0.shape != (4, 4) or not np.all(np.isfinite(T0)):
        raise ValidationError("`init` must be a finite (4, 4) transform")
    if levels < 1:
        raise ValidationError(f"`levels` must be >= 1, got {levels}")
    if source is None:
        source = frame_maps(depth, intensity, Km)
    tgt_shape = np.asarray(model.vertex).shape[:2]
    if tgt_shape != source.vertex.shape[:2]:
        raise ValidationError(
            f"the model maps are {tgt_shape[1]} x {tgt_shape[0]} px but the frame is "
            f"{source.vertex.shape[1]} x {source.vertex.shape[0]} px"
        )
    n_valid_src = int(np.count_nonzero(source.valid))
    if n_valid_src == 0:
        return _fail(T0.copy(), "the frame has no valid depth")
    if not np.any(np.asarray(model.valid)):
        return _fail(T0.copy(), "the model maps are empty (nothing to track against)")
    tgt = _target_pyramid(model, levels)
    # cached on the frame's maps: the same pyramid serves when the frame becomes the target
    src = _target_pyramid(source, levels)
    its = list(iterations)[-levels:]
    while len(its) < levels:
        its.insert(0, its[0])
    cos_thr = float(np.cos(np.radians(normal_angle_deg)))
    w_geo = 1.0 / geometric_sigma**2
    if photometric_weight is None:
        photometric_weight = 1.0 if isinstance(model, FrameMaps) else 2.0
    photo_on = photometric_weight > 0 and src[0][5] and tgt[0][5]
    w_photo = photometric_weight / photometric_sigma**2 if photo_on else 0.0

    T = T0.copy()
    total_iters = 0
    converged = False
    acc = np.zeros(_k.N_ACC)
    H = np.eye(6)
    for lev in range(levels - 1, -1, -1):
        sv, sn, si = src[lev][0], src[lev][1], src[lev][2]
        tv, tn, ti, tgx, tgy = tgt[lev][:5]
        Kl = _level_K(Km, lev)
        stride = fine_stride if lev == 0 else 1
        converged = False
        n_it = its[levels - 1 - lev]
        for k in range(n_it + (1 if lev == 0 else 0)):
            with _threads_for(sv.shape[0] * sv.shape[1] // (stride * stride)):
                rows = _k.reduce_hybrid(
                    sv, sn, si, T, tv, tn, ti, tgx, tgy,
                    Kl[0, 0], Kl[1, 1], Kl[0, 2], Kl[1, 2],
                    distance_threshold, cos_thr, geometric_sigma, photometric_sigma,
                    w_geo, w_photo, depth_weight, stride, lev == 0 and (converged or k == n_it),
                )  # fmt: skip
            acc = rows.sum(axis=0)
            if acc[_k.OFF_STATS + 1] < 6:
                break
            if lev == 0 and (converged or k == n_it):
                break  # the extra pass only refreshes the statistics at the final pose
            H = _k.unpack_symmetric(acc[: _k.N_H])
            b = acc[_k.OFF_B : _k.OFF_B + 6]
            try:
                xi = -np.linalg.solve(H, b)
            except np.linalg.LinAlgError:
                break
            if not np.all(np.isfinite(xi)):
                break
            T = _exp_se3(xi) @ T
            total_iters += 1
            if np.max(np.abs(xi)) < tolerance:
                converged = True
                if lev > 0:
                    break
    n_inl = acc[_k.OFF_STATS + 1]
    n_src = max(acc[_k.OFF_STATS], 1.0)
    stats: dict[str, float] = {
        "inlier_fraction": n_inl / n_src,
        "rmse": float(np.sqrt(acc[_k.OFF_STATS + 2] / n_inl)) if n_inl > 0 else float("nan"),
        "photometric_rmse": float(np.sqrt(acc[_k.OFF_STATS + 4] / acc[_k.OFF_STATS + 3]))
        if acc[_k.OFF_STATS + 3] > 0
        else float("nan"),
    }
    if n_inl < 6:
        return _fail(
            T0.copy(),
            "no overlap with the model: too few correspondences "
            f"({int(n_inl)} of {int(n_src)} pixels with depth)",
            total_iters,
            **stats,
        )
    H = _k.unpack_symmetric(acc[: _k.N_H])
    if not (np.all(np.isfinite(H)) and np.all(np.isfinite(T))):
        return _fail(T0.copy(), "the solution diverged (non-finite pose)", total_iters, **stats)
    ev = np.linalg.eigvalsh(H)
    cond = float(ev[-1] / ev[0]) if ev[0] > 0 else float("inf")
    stats["condition"] = cond
    info = _k.unpack_symmetric(acc[_k.OFF_HG : _k.OFF_HG + _k.N_H])
    delta = np.linalg.inv(T0) @ T
    move = float(np.linalg.norm(delta[:3, 3]))
    turn = float(np.degrees(np.arccos(np.clip((np.trace(delta[:3, :3]) - 1) / 2, -1, 1))))
    reason = ""
    if not np.all(np.isfinite(T)):
        reason = "the solution diverged (non-finite pose)"
    elif stats["inlier_fraction"] < min_inlier_fraction:
        reason = (
            f"too few correspondences: {stats['inlier_fraction']:.0%} of the pixels with depth "
            f"matched the model (at least {min_inlier_fraction:.0%} needed)"
        )
    elif stats["rmse"] > max_rmse:
        reason = (
            f"point-to-plane rms residual {stats['rmse'] * 1000:.1f} mm exceeds "
            f"{max_rmse * 1000:.1f} mm"
        )
    elif cond > max_condition:
        reason = (
            f"ill-conditioned normal equations (condition number {cond:.3g} > "
            f"{max_condition:.3g}): the depth and intensity constrain too few directions"
        )
    elif move > max_translation or turn > max_rotation_deg:
        reason = (
            f"implausible motion: {move * 100:.1f} cm and {turn:.1f} deg from the initial guess "
            f"(limits {max_translation * 100:.3g} cm, {max_rotation_deg:.3g} deg)"
        )
    return TrackResult(
        transform=T,
        rmse=stats["rmse"],
        inlier_fraction=float(stats["inlier_fraction"]),
        photometric_rmse=stats["photometric_rmse"],
        iterations=total_iters,
        converged=converged,
        ok=not reason,
        reason=reason,
        information=info,
        condition=cond,
    )


def track_sequence(
    frames: Iterable[tuple[Any, Any]],
    K: Any,
    *,
    first_pose: Any = None,
    keyframe_every: int = 10,
    min_keyframe_overlap: float = 0.5,
    **options: Any,
) -> tuple[np.ndarray, list[TrackResult]]:
    """Frame-to-keyframe tracking of a sequence without a volume.

    Each frame is tracked against the last keyframe's maps (from the constant-velocity guess),
    which drifts less than chaining frame to frame; a new keyframe starts every
    ``keyframe_every`` frames or once the overlap (inlier fraction) falls below
    ``min_keyframe_overlap``. A frame that fails keeps the predicted pose, is reported (its
    result has ``ok=False``) and never becomes a keyframe.

    Args:
        frames: (depth, intensity or RGB colour or None) per frame, depth in metres.
        K: (3, 3) intrinsics.
        first_pose: camera-to-world pose of the first frame (default identity).
        keyframe_every, min_keyframe_overlap: keyframe policy.
        options: passed on to :func:`track`.

    Returns:
        ``(poses, results)``: (n, 4, 4) camera-to-world poses and one :class:`TrackResult`
        per frame after the first.
    """
    Km = _check_K(K)
    P0 = np.eye(4) if first_pose is None else np.asarray(first_pose, dtype=np.float64)
    poses: list[np.ndarray] = []
    results: list[TrackResult] = []
    key: FrameMaps | None = None
    key_pose = P0
    key_at = 0
    velocity = np.eye(4)
    for n, (depth, intensity) in enumerate(frames):
        cur = frame_maps(depth, intensity, Km)
        if key is None:
            poses.append(P0)
            key, key_pose, key_at = cur, P0, n
            continue
        guess = poses[-1] @ velocity
        res = track(
            None, None, Km, key, source=cur, init=np.linalg.inv(key_pose) @ guess, **options
        )
        results.append(res)
        if not res.ok:
            poses.append(guess)
            continue
        pose = key_pose @ res.transform
        velocity = np.linalg.inv(poses[-1]) @ pose
        poses.append(pose)
        if n - key_at >= keyframe_every or res.inlier_fraction < min_keyframe_overlap:
            key, key_pose, key_at = cur, pose, n
    if not poses:
        raise ValidationError("no frames to track")
    return np.stack(poses), results
