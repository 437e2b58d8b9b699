"""The tracking and fusion loop of the RGB-D pipeline (KinectFusion, with the seed 001 clouds).

For each frame: read (the next frame is decoded in a background thread while this one is
processed), prepare the depth (range, bilateral filter), then

- with given poses: fuse at the given pose;
- else track it: raycast the volume at the previous pose (the model), frame-to-model ICP with
  a photometric term from the constant-velocity guess (:func:`meshwright.rgbd.odometry.track`),
  retried from the previous pose, then against the last keyframe alone; a frame whose
  tracking fails every way is not fused and its pose is not written (it is counted and named);
- fuse it into the TSDF volume; every ``keyframe_every`` frames keep a keyframe for loop
  closure.

The loop composes layer functions; it holds no algorithm of its own.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.frames import Trajectory
from meshwright.core.progress import debug, track


class FrameSource(Protocol):
    """What the loop reads frames from (``io.rgbd_folder.RGBDSource`` or an in-memory
    sequence): ``len``, ``read(i) -> (depth (h, w) float32 m, colour (h, w, 3) uint8 | None)``,
    ``camera`` (intrinsics), ``names``, ``poses`` (given camera-to-world poses or None),
    ``layout`` (a word for the log)."""

    @property
    def camera(self) -> Camera: ...

    @property
    def names(self) -> tuple[str, ...]: ...

    @property
    def poses(self) -> Trajectory | None: ...

    @property
    def layout(self) -> str: ...

    def __len__(self) -> int: ...

    def read(self, i: int) -> tuple[np.ndarray, np.ndarray | None]: ...


@dataclass
class FrameRecord:
    """What happened to one frame."""

    index: int
    name: str
    pose: np.ndarray | None  # (4, 4) camera-to-world, None when not placed
    fused: bool
    valid_share: float
    rmse: float = float("nan")  # point-to-plane residual, metres
    inlier_fraction: float = float("nan")
    photometric_rmse: float = float("nan")
    iterations: int = 0
    how: str = (
        ""  # "given" | "first" | "model" | "retry" | "keyframe" | "failed" | "no depth" | "no pose"
    )
    reason: str = ""


@dataclass
class FusionRun:
    """The loop's results: per-frame records, the volume, keyframes, timings (seconds)."""

    records: list[FrameRecord]
    volume: Any
    keyframes: list[dict[str, Any]]
    timings: dict[str, float] = field(default_factory=dict)

    def placed(self) -> list[FrameRecord]:
        """Frames with a pose, in order."""
        return [r for r in self.records if r.pose is not None]


def _prefetch(source: FrameSource, indices: list[int]) -> Iterator[tuple[int, Any]]:
    """Yield ``(i, source.read(i))`` with the next frame decoded in a background thread."""
    if not indices:
        return
    with ThreadPoolExecutor(max_workers=1) as pool:
        pending: Future[Any] = pool.submit(source.read, indices[0])
        for k, i in enumerate(indices):
            frame = pending.result()
            if k + 1 < len(indices):
                pending = pool.submit(source.read, indices[k + 1])
            yield i, frame


def _scaled_K(K: np.ndarray, s: int) -> np.ndarray:
    Ks = np.array(K, dtype=np.float64)
    Ks[0, 0], Ks[1, 1] = K[0, 0] / s, K[1, 1] / s
    Ks[0, 2], Ks[1, 2] = (K[0, 2] + 0.5) / s - 0.5, (K[1, 2] + 0.5) / s - 0.5
    return Ks


def _half_res(
    volume: Any,
    K: np.ndarray,
    pose: np.ndarray,
    w: int,
    h: int,
    depth: np.ndarray,
    intensity: np.ndarray | None,
    config: Any,
) -> tuple[Any, np.ndarray, np.ndarray | None, np.ndarray]:
    """Tracking at 1/s of the frame size: the model raycast at that size, the frame's depth
    (every s-th pixel: no mixing across depth edges) and intensity (area average) with it."""
    import cv2

    s = int(config.tracking_scale(w))
    ws, hs = max(w // s, 1), max(h // s, 1)
    Ks = _scaled_K(K, s)
    model = volume.raycast(Ks, pose, ws, hs, min_depth=config.min_depth, max_depth=config.max_depth)
    off = s // 2
    d = np.ascontiguousarray(depth[off::s, off::s][:hs, :ws])
    i = None
    if intensity is not None:
        i = cv2.resize(intensity[: hs * s, : ws * s], (ws, hs), interpolation=cv2.INTER_AREA)
    return model, d, i, Ks


def _add(timings: dict[str, float], key: str, t0: float) -> float:
    now = time.perf_counter()
    timings[key] = timings.get(key, 0.0) + now - t0
    return now


def track_and_fuse(
    source: FrameSource,
    config: Any,
    *,
    indices: list[int] | None = None,
    poses: dict[int, np.ndarray] | None = None,
    what: str = "tracking and fusing frames",
    initial_pose: np.ndarray | None = None,
) -> FusionRun:
    """Run the loop over ``indices`` (default all frames).

    Args:
        source: the frames.
        config: an ``RGBDConfig`` (voxel, trunc, depth range, filter, tracking settings).
        indices: frame indices to process, in order.
        poses: camera-to-world poses to fuse at instead of tracking (given poses, or the poses
            after loop closure); frames without one are skipped.
        what: the progress bar's text.
        initial_pose: (4, 4) camera-to-world pose of the first tracked frame (default the
            identity: the world is the first camera's frame).
    """
    from meshwright.rgbd.odometry import frame_maps
    from meshwright.rgbd.odometry import track as track_frame
    from meshwright.rgbd.preprocess import intensity_of, prepare_depth
    from meshwright.rgbd.tsdf import TSDFVolume

    K = np.asarray(source.camera.K, dtype=np.float64)
    w, h = source.camera.width, source.camera.height
    volume = TSDFVolume(config.voxel, trunc=config.trunc, color=True, max_depth=config.max_depth)
    timings: dict[str, float] = {}
    records: list[FrameRecord] = []
    keyframes: list[dict[str, Any]] = []
    order = list(range(len(source))) if indices is None else list(indices)
    prev_pose: np.ndarray | None = None
    velocity = np.eye(4)
    last_key: dict[str, Any] | None = None
    for i, (depth_raw, colour) in track(_prefetch(source, order), what, total=len(order)):
        t0 = time.perf_counter()
        name = source.names[i]
        valid_share = float(np.count_nonzero(depth_raw)) / max(depth_raw.size, 1)
        depth = prepare_depth(
            depth_raw,
            min_depth=config.min_depth,
            max_depth=config.max_depth,
            bilateral_sigma_depth=config.bilateral_sigma_depth if config.bilateral else 0.0,
            bilateral_sigma_px=config.bilateral_sigma_px,
        )
        intensity = intensity_of(colour) if colour is not None else None
        t0 = _add(timings, "prepare", t0)
        rec = FrameRecord(i, name, None, False, valid_share)
        records.append(rec)
        if np.count_nonzero(depth) < config.min_valid_share * depth.size:
            rec.how, rec.reason = (
                "no depth",
                (f"only {100 * valid_share:.1f} % of the pixels hold a depth in range"),
            )
            continue
        if poses is not None:
            if i not in poses:
                rec.how, rec.reason = "no pose", "the given trajectory has no pose for it"
                continue
            pose = poses[i]
            rec.how = "given"
        elif prev_pose is None:
            pose = np.eye(4) if initial_pose is None else np.asarray(initial_pose, dtype=float)
            rec.how = "first"
        else:
            if config.tracking_scale(w) > 1:
                model, t_depth, t_int, t_K = _half_res(volume, K, prev_pose, w, h, depth,
                                                      intensity, config)  # fmt: skip
            else:
                model = volume.raycast(
                    K, prev_pose, w, h, min_depth=config.min_depth, max_depth=config.max_depth
                )
                t_depth, t_int, t_K = depth, intensity, K
            t0 = _add(timings, "raycast", t0)
            how, result = "model", None
            for attempt, init in (("model", velocity), ("retry", np.eye(4))):
                result = track_frame(t_depth, t_int, t_K, model, init=init, levels=config.levels)
                how = attempt
                if result.ok:
                    break
            assert result is not None
            if result.ok:
                pose = prev_pose @ result.transform
            elif last_key is not None:
                how = "keyframe"
                result_k = track_frame(
                    depth, intensity, K, last_key["maps"], init=np.eye(4), levels=config.levels
                )
                if result_k.ok:
                    result = result_k
                    pose = last_key["pose"] @ result.transform
            t0 = _add(timings, "track", t0)
            rec.rmse, rec.inlier_fraction = float(result.rmse), float(result.inlier_fraction)
            rec.photometric_rmse = float(result.photometric_rmse)
            rec.iterations = int(result.iterations)
            if not result.ok:
                rec.how, rec.reason = "failed", result.reason
                debug(f"frame {name}: tracking failed: {result.reason}")
                continue
            rec.how = how
            velocity = np.linalg.inv(prev_pose) @ pose
        rec.pose = pose
        volume.integrate(depth, K, pose, colour)
        rec.fused = True
        t0 = _add(timings, "integrate", t0)
        if prev_pose is None or len(records) - (last_key or {}).get("record", -(10**9)) >= max(
            config.keyframe_every, 1
        ):
            # the last keyframe keeps its maps (relocalisation); every keyframe keeps its
            # depth and intensity (loop closure builds what it needs from them)
            last_key = {
                "record": len(records),
                "index": i,
                "pose": pose,
                "maps": frame_maps(depth, intensity, K),
            }
            if keyframes:
                keyframes[-1].pop("maps", None)
            keyframes.append({**last_key, "depth": depth, "intensity": intensity})
            _add(timings, "keyframes", t0)
        prev_pose = pose
    return FusionRun(records, volume, keyframes, timings)
