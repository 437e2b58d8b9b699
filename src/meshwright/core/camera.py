"""``Camera``: a pinhole camera with Brown distortion, in the OpenCV convention.

Frames: world to camera ``x_c = R @ x_w + t``; camera x right, y down, z forward (OpenCV);
pixel (0, 0) is the centre of the top-left pixel. Distortion is OpenCV's Brown model on
normalised coordinates ``(x, y) = (X_c / Z_c, Y_c / Z_c)``::

    r² = x² + y²,  radial = 1 + k1 r² + k2 r⁴ + k3 r⁶
    x_d = x radial + 2 p1 x y + p2 (r² + 2 x²)
    y_d = y radial + p1 (r² + 2 y²) + 2 p2 x y
    u = fx x_d + s y_d + cx,  v = fy y_d + cy

The inverse (undistortion) is solved by vectorised Newton iteration with the analytic
Jacobian, to ~1e-12 px, where OpenCV's fixed-point ``undistortPoints`` stops near 1e-3 px for
strong distortion. Conversion to the photogrammetric collinearity form of seed 000 lives in
:mod:`meshwright.core.collinearity`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from meshwright.core.checks import check_array, check_rotation
from meshwright.core.errors import ValidationError
from meshwright.core.linalg import rows_times

if TYPE_CHECKING:  # pragma: no cover
    from meshwright.core.collinearity import CollinearityCamera
    from meshwright.core.transform import RigidTransform

DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3")


def distort_normalized(xy: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Apply Brown distortion to (n, 2) normalised coordinates; returns (n, 2)."""
    k1, k2, p1, p2, k3 = dist
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=1)


def undistort_normalized(
    xy_distorted: np.ndarray, dist: np.ndarray, *, max_iter: int = 50, tol: float = 1e-15
) -> tuple[np.ndarray, np.ndarray]:
    """Invert :func:`distort_normalized` by Newton iteration.

    Args:
        xy_distorted: (n, 2) distorted normalised coordinates.
        dist: (5,) k1, k2, p1, p2, k3.

    Returns:
        (n, 2) undistorted normalised coordinates and an (n,) bool mask of converged points
        (residual below 1e-12 in normalised units); non-converged rows are NaN.
    """
    k1, k2, p1, p2, k3 = dist
    target = np.asarray(xy_distorted, dtype=np.float64)
    xy = target.copy()
    if not np.any(dist):
        return xy, np.asarray(np.isfinite(xy).all(axis=1))
    for _ in range(max_iter):
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        drad = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - target[:, 0]
        fy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - target[:, 1]
        a = radial + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
        b = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
        d = radial + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
        det = a * d - b * b
        with np.errstate(divide="ignore", invalid="ignore"):
            dx = (d * fx - b * fy) / det
            dy = (a * fy - b * fx) / det
        xy[:, 0] -= dx
        xy[:, 1] -= dy
        step = np.nanmax(np.abs(np.concatenate([dx, dy]))) if len(xy) else 0.0
        if not np.isfinite(step) or step < tol:
            break
    with np.errstate(invalid="ignore"):
        residual = np.abs(distort_normalized(xy, dist) - target).max(axis=1)
        ok = residual < 1e-12 * np.maximum(1.0, np.abs(target).max(axis=1))
        # a root beyond the fold-over of the distortion (Jacobian determinant <= 0) is not the
        # ray that produced the pixel: reject it rather than return a wrong direction
        ok &= distortion_jacobian_det(xy, dist) > 0
    xy[~ok] = np.nan
    return xy, ok


def distortion_jacobian_det(xy: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """(n,) determinant of d(distorted)/d(undistorted) at (n, 2) normalised coordinates.

    Positive where the distortion is locally invertible; <= 0 beyond its fold-over.
    """
    k1, k2, p1, p2, k3 = dist
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    drad = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    a = radial + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
    b = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
    d = radial + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
    return np.asarray(a * d - b * b)


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated, posed pinhole camera (OpenCV convention, see module docstring).

    Attributes:
        width, height: image size in pixels.
        K: (3, 3) float64 intrinsics ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels.
        dist: (5,) float64 Brown distortion ``(k1, k2, p1, p2, k3)``, unitless.
        R: (3, 3) float64 world-to-camera rotation.
        t: (3,) float64 world-to-camera translation, in the world unit.
        name: identifier (image file name, say).

    Example:
        >>> cam = Camera(640, 480, [[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]])
        >>> cam.project([[0.0, 0.0, 2.0]]).tolist()
        [[319.5, 239.5]]
    """

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))
    name: str = ""

    def __post_init__(self) -> None:
        for attr in ("width", "height"):
            value = getattr(self, attr)
            if isinstance(value, bool) or not float(value).is_integer() or int(value) <= 0:
                raise ValidationError(
                    f"`{attr}` must be a positive integer (pixels), got {value!r}"
                )
            object.__setattr__(self, attr, int(value))
        K = check_array(self.K, "K", shape=(3, 3), dtype=np.float64)
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValidationError(
                f"`K` focal lengths must be > 0 px, got fx={K[0, 0]}, fy={K[1, 1]}"
            )
        if not np.allclose(K[1, 0], 0) or not np.allclose(K[2], [0, 0, 1]):
            raise ValidationError(
                f"`K` must be upper triangular with last row (0, 0, 1), got {K.tolist()}"
            )
        object.__setattr__(self, "K", K)
        d = np.asarray(self.dist, dtype=np.float64).ravel()
        if d.size < 5:
            d = np.concatenate([d, np.zeros(5 - d.size)])
        if d.size > 5 and np.any(d[5:]):
            raise ValidationError(
                f"`dist` holds {d.size} coefficients; only the Brown model (k1, k2, p1, p2, k3) "
                "is supported"
            )
        object.__setattr__(self, "dist", check_array(d[:5], "dist", shape=(5,), dtype=np.float64))
        object.__setattr__(self, "R", check_rotation(self.R, "R"))
        object.__setattr__(
            self, "t", check_array(np.ravel(self.t), "t", shape=(3,), dtype=np.float64)
        )
        object.__setattr__(self, "name", str(self.name))

    # -- intrinsics ---------------------------------------------------------------------------
    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def center(self) -> np.ndarray:
        """(3,) projection centre in world coordinates, ``-R^T t``."""
        return -self.R.T @ self.t

    @property
    def P(self) -> np.ndarray:
        """(3, 4) projection matrix ``K [R | t]`` (ignores distortion)."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def pose(self) -> RigidTransform:
        """World-to-camera transform."""
        from meshwright.core.transform import RigidTransform

        return RigidTransform(self.R, self.t)

    def replace(self, **changes: Any) -> Camera:
        """Return a copy with the given fields replaced."""
        return dataclasses.replace(self, **changes)

    def scaled(self, factor: float) -> Camera:
        """The same camera for an image resized by ``factor`` (pixel centres stay consistent)."""
        S = np.diag([factor, factor, 1.0])
        K = S @ self.K
        K[0, 2] = (self.cx + 0.5) * factor - 0.5
        K[1, 2] = (self.cy + 0.5) * factor - 0.5
        return self.replace(
            K=K, width=round(self.width * factor), height=round(self.height * factor)
        )

    # -- projection ---------------------------------------------------------------------------
    def world_to_camera(self, points: Any) -> np.ndarray:
        """(n, 3) world points to (n, 3) camera-frame points."""
        pts = check_array(points, "points", shape=(None, 3), dtype=np.float64)
        return rows_times(pts, self.R.T) + self.t

    def normalized_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) distorted normalised coordinates to (n, 2) pixels."""
        K = self.K
        u = K[0, 0] * xy[:, 0] + K[0, 1] * xy[:, 1] + K[0, 2]
        v = K[1, 1] * xy[:, 1] + K[1, 2]
        return np.stack([u, v], axis=1)

    def pixels_to_normalized(self, pixels: Any, *, undistort: bool = True) -> np.ndarray:
        """(n, 2) pixels to (n, 2) normalised coordinates, distortion removed if ``undistort``."""
        uv = check_array(pixels, "pixels", shape=(None, 2), dtype=np.float64)
        K = self.K
        y = (uv[:, 1] - K[1, 2]) / K[1, 1]
        x = (uv[:, 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        xy = np.stack([x, y], axis=1)
        if undistort:
            xy, _ = undistort_normalized(xy, self.dist)
        return xy

    def project(self, points: Any, *, return_depth: bool = False) -> Any:
        """Project (n, 3) world points to (n, 2) pixels, with distortion.

        Points at or behind the camera (depth <= 0) get NaN pixels.

        Returns:
            pixels (n, 2) float64, and the depth (n,) (camera z, world unit) if ``return_depth``.
        """
        pc = self.world_to_camera(points)
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = pc[:, :2] / z[:, None]
        xy[z <= 0] = np.nan
        uv = self.normalized_to_pixels(distort_normalized(xy, self.dist))
        return (uv, z) if return_depth else uv

    def undistort_points(self, pixels: Any) -> np.ndarray:
        """(n, 2) observed pixels to (n, 2) ideal pixels of the same K without distortion."""
        xy = self.pixels_to_normalized(pixels, undistort=True)
        return self.normalized_to_pixels(xy)

    def distort_points(self, pixels: Any) -> np.ndarray:
        """(n, 2) ideal (undistorted) pixels to (n, 2) observed pixels; inverse of the above."""
        xy = self.pixels_to_normalized(pixels, undistort=False)
        return self.normalized_to_pixels(distort_normalized(xy, self.dist))

    def backproject(self, pixels: Any, depth: Any) -> np.ndarray:
        """(n, 2) pixels and (n,) depths (camera z, world unit) to (n, 3) world points."""
        xy = self.pixels_to_normalized(pixels)
        z = check_array(
            np.broadcast_to(np.asarray(depth, dtype=np.float64), (xy.shape[0],)),
            "depth",
            shape=(xy.shape[0],),
            dtype=np.float64,
        )
        pc = np.column_stack([xy * z[:, None], z])
        return rows_times(pc - self.t, self.R)

    def rays(self, pixels: Any) -> tuple[np.ndarray, np.ndarray]:
        """World rays through (n, 2) pixels: origins (n, 3) and unit directions (n, 3)."""
        xy = self.pixels_to_normalized(pixels)
        d_cam = np.column_stack([xy, np.ones(len(xy))])
        d = rows_times(d_cam, self.R)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return np.broadcast_to(self.center, d.shape).copy(), d

    def in_image(self, pixels: Any) -> np.ndarray:
        """(n,) bool: pixel inside the image, i.e. in [-0.5, w - 0.5) x [-0.5, h - 0.5)."""
        uv = np.asarray(pixels, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            return (
                (uv[:, 0] >= -0.5)
                & (uv[:, 0] < self.width - 0.5)
                & (uv[:, 1] >= -0.5)
                & (uv[:, 1] < self.height - 0.5)
            )

    # -- conversions --------------------------------------------------------------------------
    def to_collinearity(self, pixel_size: float | tuple[float, float] = 1.0) -> CollinearityCamera:
        """Exact conversion to the collinearity form of seed 000 (see ``core.collinearity``)."""
        from meshwright.core.collinearity import camera_to_collinearity

        return camera_to_collinearity(self, pixel_size)

    @classmethod
    def from_collinearity(cls, cc: CollinearityCamera) -> Camera:
        """Exact conversion from the collinearity form of seed 000."""
        from meshwright.core.collinearity import collinearity_to_camera

        return collinearity_to_camera(cc)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: name, width, height, K, distortion, R, t (meshwright cameras file)."""
        return {
            "name": self.name,
            "width": self.width,
            "height": self.height,
            "K": self.K.tolist(),
            "distortion": dict(zip(DISTORTION_NAMES, self.dist.tolist(), strict=True)),
            "R": self.R.tolist(),
            "t": self.t.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Camera:
        """Inverse of :meth:`to_dict`; ``distortion`` may be a dict or a list of up to 5."""
        try:
            dist = d.get("distortion", [0.0] * 5)
            if isinstance(dist, dict):
                unknown = set(dist) - set(DISTORTION_NAMES)
                if unknown:
                    raise ValidationError(f"unknown distortion coefficients {sorted(unknown)}")
                dist = [float(dist.get(k, 0.0)) for k in DISTORTION_NAMES]
            return cls(
                width=d["width"],
                height=d["height"],
                K=d["K"],
                dist=dist,
                R=d.get("R", np.eye(3)),
                t=d.get("t", np.zeros(3)),
                name=d.get("name", ""),
            )
        except KeyError as exc:
            raise ValidationError(f"camera entry is missing the field {exc}") from None
        except (TypeError, AttributeError) as exc:
            raise ValidationError(f"camera entry is malformed: {exc}") from None

    def __repr__(self) -> str:
        return (
            f"Camera({self.name!r}, {self.width}x{self.height}, "
            f"fx={self.fx:.3f}, fy={self.fy:.3f}, cx={self.cx:.3f}, cy={self.cy:.3f}, "
            f"centre={np.round(self.center, 4).tolist()})"
        )
