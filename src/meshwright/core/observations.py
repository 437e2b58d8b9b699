"""Image observations of named points and 3D control points: the inputs of calibration (DLT,
resection), forward intersection and bundle adjustment.

Pixel coordinates follow the ``Camera`` convention (OpenCV: x right, y down, pixel (0, 0) is the
centre of the top-left pixel) and are the *measured* (distorted) image positions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from meshwright.core.checks import check_array
from meshwright.core.errors import ValidationError


@dataclass(frozen=True, eq=False)
class Observations:
    """m image measurements: point ``point_names[point_index[k]]`` seen by camera
    ``camera_names[camera_index[k]]`` at pixel ``uv[k]``.

    Attributes:
        camera_index: (m,) int64 index into ``camera_names``.
        point_index: (m,) int64 index into ``point_names``.
        uv: (m, 2) float64 measured pixel coordinates.
        camera_names: names of the cameras (images), matching ``Camera.name``.
        point_names: names of the points.
        sigma: (m,) float64 a-priori standard deviation of each measurement, pixels, or None
            (then 1 px is assumed where a weight is needed).
    """

    camera_index: np.ndarray
    point_index: np.ndarray
    uv: np.ndarray
    camera_names: tuple[str, ...]
    point_names: tuple[str, ...]
    sigma: np.ndarray | None = None

    def __post_init__(self) -> None:
        s = object.__setattr__
        ci = check_array(self.camera_index, "camera_index", shape=(None,), dtype=np.int64)
        m = len(ci)
        pi = check_array(self.point_index, "point_index", shape=(m,), dtype=np.int64)
        uv = check_array(self.uv, "uv", shape=(m, 2), dtype=np.float64)
        cams = tuple(str(c) for c in self.camera_names)
        pts = tuple(str(p) for p in self.point_names)
        if len(set(cams)) != len(cams) or len(set(pts)) != len(pts):
            raise ValidationError("`camera_names` and `point_names` must be unique")
        if m and (ci.min() < 0 or ci.max() >= len(cams)):
            raise ValidationError(f"`camera_index` must be in 0..{len(cams) - 1}")
        if m and (pi.min() < 0 or pi.max() >= len(pts)):
            raise ValidationError(f"`point_index` must be in 0..{len(pts) - 1}")
        pairs = ci * max(len(pts), 1) + pi
        if len(np.unique(pairs)) != m:
            raise ValidationError("a point is observed twice in the same camera")
        s(self, "camera_index", ci)
        s(self, "point_index", pi)
        s(self, "uv", uv)
        s(self, "camera_names", cams)
        s(self, "point_names", pts)
        if self.sigma is not None:
            sig = check_array(self.sigma, "sigma", shape=(m,), dtype=np.float64)
            if m and sig.min() <= 0:
                raise ValidationError("`sigma` must be > 0 px")
            s(self, "sigma", sig)

    def __len__(self) -> int:
        return len(self.uv)

    @property
    def n_cameras(self) -> int:
        return len(self.camera_names)

    @property
    def n_points(self) -> int:
        return len(self.point_names)

    def for_camera(self, camera: int | str) -> tuple[np.ndarray, np.ndarray]:
        """(k,) point indices and (k, 2) pixels seen by one camera (index or name)."""
        c = self.camera_names.index(camera) if isinstance(camera, str) else int(camera)
        sel = self.camera_index == c
        return self.point_index[sel], self.uv[sel]

    def rays_per_point(self) -> np.ndarray:
        """(n_points,) int64 number of cameras observing each point."""
        return np.bincount(self.point_index, minlength=self.n_points).astype(np.int64)

    @classmethod
    def from_arrays(
        cls,
        uv: Any,
        *,
        camera_names: Sequence[str] | None = None,
        point_names: Sequence[str] | None = None,
        sigma: Any = None,
    ) -> Observations:
        """Build from a dense (n_cameras, n_points, 2) array with NaN where a point is unseen."""
        arr = check_array(uv, "uv", shape=(None, None, 2), dtype=np.float64, finite=False)
        seen = np.isfinite(arr).all(axis=2)
        ci, pi = np.nonzero(seen)
        nc, npt = arr.shape[:2]
        return cls(
            ci,
            pi,
            arr[ci, pi],
            tuple(camera_names)
            if camera_names is not None
            else tuple(f"cam{i}" for i in range(nc)),
            tuple(point_names) if point_names is not None else tuple(f"p{j}" for j in range(npt)),
            None if sigma is None else np.broadcast_to(np.asarray(sigma, float), (len(ci),)),
        )

    def to_dense(self) -> np.ndarray:
        """(n_cameras, n_points, 2) float64 with NaN where unseen."""
        out = np.full((self.n_cameras, self.n_points, 2), np.nan)
        out[self.camera_index, self.point_index] = self.uv
        return out


@dataclass(frozen=True, eq=False)
class ControlPoints:
    """Named 3D points of known position (control points / targets).

    Attributes:
        names: (n,) point names, unique.
        xyz: (n, 3) float64 coordinates in ``unit``.
        sigma: (n, 3) float64 a-priori standard deviations, or None (error-free).
        unit: length unit, or None.
    """

    names: tuple[str, ...]
    xyz: np.ndarray
    sigma: np.ndarray | None = None
    unit: str | None = None

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        if len(set(names)) != len(names):
            raise ValidationError("control point names must be unique")
        xyz = check_array(self.xyz, "xyz", shape=(len(names), 3), dtype=np.float64)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "xyz", xyz)
        if self.sigma is not None:
            sig = check_array(self.sigma, "sigma", shape=(len(names), 3), dtype=np.float64)
            object.__setattr__(self, "sigma", sig)

    def __len__(self) -> int:
        return len(self.names)

    def lookup(self, names: Sequence[str]) -> np.ndarray:
        """(k, 3) coordinates of the named points; unknown names raise ValidationError."""
        index = {n: i for i, n in enumerate(self.names)}
        missing = [n for n in names if n not in index]
        if missing:
            raise ValidationError(f"unknown control points: {missing[:5]}")
        return self.xyz[[index[n] for n in names]]
