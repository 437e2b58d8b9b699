"""Sensor frames over time: ``RGBDFrame`` (one registered depth + colour image with its camera)
and ``Trajectory`` (camera-to-world poses of a sequence).

Poses: a ``Trajectory`` holds camera-to-world transforms (``x_w = R x_c + t``, the convention
of Redwood ``.log`` and TUM files); a ``Camera`` holds world-to-camera ``R, t``
(:mod:`meshwright.core.camera`), so ``camera.pose == trajectory.poses[i].inverse()``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import ValidationError
from meshwright.core.transform import RigidTransform


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    """A registered depth image, optional colour image and the camera that took them.

    Attributes:
        depth: (h, w) float64 depth along the camera z axis, metres; 0.0 marks pixels with
            no measurement (NaN given at construction becomes 0.0; inf or < 0 is refused).
        color: (h, w, 3) uint8 RGB registered to ``depth``, or None.
        camera: intrinsics (width w, height h) and pose (world-to-camera ``R, t``).
        timestamp: capture time in seconds, or None.
        name: identifier (file stem, say).

    Example:
        >>> cam = Camera(4, 3, [[2.0, 0, 1.5], [0, 2.0, 1.0], [0, 0, 1]])
        >>> f = RGBDFrame(np.ones((3, 4)), None, cam)
        >>> f.shape, int(f.valid_mask().sum())
        ((3, 4), 12)
    """

    depth: np.ndarray
    color: np.ndarray | None
    camera: Camera
    timestamp: float | None = None
    name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.camera, Camera):
            raise ValidationError(f"`camera` must be a Camera, got {type(self.camera).__name__}")
        raw = check_array(self.depth, "depth", shape=(None, None), dtype=np.float64, finite=False)
        if np.isinf(raw).any():
            raise ValidationError(f"`depth` holds {int(np.isinf(raw).sum())} infinite values")
        depth = np.nan_to_num(raw, nan=0.0) if np.isnan(raw).any() else np.asarray(raw)
        if depth.size and depth.min() < 0:
            raise ValidationError(f"`depth` must be >= 0 metres, got minimum {depth.min():g}")
        h, w = depth.shape
        if (w, h) != (self.camera.width, self.camera.height):
            raise ValidationError(
                f"`depth` is {w}x{h} pixels but `camera` is "
                f"{self.camera.width}x{self.camera.height}"
            )
        object.__setattr__(self, "depth", frozen(np.asarray(depth)))
        if self.color is not None:
            color = check_array(self.color, "color", shape=(h, w, 3), dtype=np.uint8)
            object.__setattr__(self, "color", color)
        if self.timestamp is not None:
            t = float(self.timestamp)
            if not np.isfinite(t):
                raise ValidationError(f"`timestamp` must be finite seconds, got {self.timestamp!r}")
            object.__setattr__(self, "timestamp", t)
        object.__setattr__(self, "name", str(self.name))

    @property
    def shape(self) -> tuple[int, int]:
        """(h, w) in pixels."""
        return (int(self.depth.shape[0]), int(self.depth.shape[1]))

    @property
    def pose(self) -> RigidTransform:
        """Camera-to-world transform (the inverse of the camera's world-to-camera pose)."""
        return self.camera.pose.inverse()

    def valid_mask(self) -> np.ndarray:
        """(h, w) bool: pixels with a depth measurement (depth > 0)."""
        return np.asarray(self.depth > 0)

    def replace(self, **changes: Any) -> RGBDFrame:
        """Return a copy with the given fields replaced."""
        return dataclasses.replace(self, **changes)

    def __repr__(self) -> str:
        valid = self.depth[self.depth > 0]
        rng = f"{valid.min():.3f}-{valid.max():.3f} m" if valid.size else "no depth"
        colour = "colour" if self.color is not None else "no colour"
        return f"RGBDFrame({self.name!r}, {self.shape[1]}x{self.shape[0]}, {rng}, {colour})"


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Camera-to-world poses of a sequence of frames.

    Attributes:
        poses: tuple of n ``RigidTransform``, camera-to-world (``x_w = R x_c + t``).
        timestamps: (n,) float64 seconds, or None.
        frame_ids: (n,) int64 frame numbers (default 0..n-1).
        meta: free-form metadata (e.g. the Redwood metadata lines).

    Example:
        >>> tr = Trajectory([RigidTransform(), RigidTransform(t=[1.0, 0, 0])])
        >>> len(tr), tr.positions()[1].tolist(), tr.frame_ids.tolist()
        (2, [1.0, 0.0, 0.0], [0, 1])
    """

    poses: Sequence[RigidTransform]
    timestamps: np.ndarray | None = None
    frame_ids: np.ndarray | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        poses = tuple(self.poses)
        for i, p in enumerate(poses):
            if not isinstance(p, RigidTransform):
                raise ValidationError(
                    f"`poses[{i}]` must be a RigidTransform, got {type(p).__name__}"
                )
        n = len(poses)
        object.__setattr__(self, "poses", poses)
        if self.timestamps is not None:
            ts = check_array(self.timestamps, "timestamps", shape=(n,), dtype=np.float64)
            object.__setattr__(self, "timestamps", ts)
        ids = np.arange(n) if self.frame_ids is None else self.frame_ids
        object.__setattr__(
            self, "frame_ids", check_array(ids, "frame_ids", shape=(n,), dtype=np.int64)
        )
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    def __len__(self) -> int:
        return len(self.poses)

    def as_matrices(self) -> np.ndarray:
        """(n, 4, 4) float64 camera-to-world matrices."""
        if not self.poses:
            return np.zeros((0, 4, 4))
        return np.stack([p.as_matrix() for p in self.poses])

    def positions(self) -> np.ndarray:
        """(n, 3) float64 camera centres in world coordinates."""
        if not self.poses:
            return np.zeros((0, 3))
        return np.stack([p.t for p in self.poses])

    def pose_of(self, frame_id: int) -> RigidTransform:
        """Camera-to-world pose of frame ``frame_id`` (a value of ``frame_ids``)."""
        hits = np.flatnonzero(np.asarray(self.frame_ids) == int(frame_id))
        if not hits.size:
            raise ValidationError(f"frame {frame_id} has no pose in this trajectory")
        return self.poses[int(hits[0])]

    def camera_for(self, frame_id: int, intrinsics: Camera) -> Camera:
        """``intrinsics`` posed at frame ``frame_id`` (world-to-camera R, t set)."""
        w2c = self.pose_of(frame_id).inverse()
        return intrinsics.replace(R=w2c.R, t=w2c.t)

    def replace(self, **changes: Any) -> Trajectory:
        """Return a copy with the given fields replaced."""
        return dataclasses.replace(self, **changes)

    def __repr__(self) -> str:
        ts = ", timestamps" if self.timestamps is not None else ""
        return f"Trajectory(n={len(self)}{ts})"
