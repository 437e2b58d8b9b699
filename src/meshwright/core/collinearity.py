"""The photogrammetric collinearity form of seed 000, and its exact conversion to ``Camera``.

Seed 000, equation (*)::

    x' = x_p - c (r11 (X-X0) + r21 (Y-Y0) + r31 (Z-Z0)) / N + dx'
    y' = y_p - c (r12 (X-X0) + r22 (Y-Y0) + r32 (Z-Z0)) / N + dy'
    N  = r13 (X-X0) + r23 (Y-Y0) + r33 (Z-Z0)

so with ``p = R^T (X - X0)`` the reduced coordinates are ``x̄ = -c p_x / p_z``,
``ȳ = -c p_y / p_z``. ``R`` maps camera axes to world axes; the camera frame is the
photogrammetric one: x right, y up, z backwards (the camera looks along -z).

Image coordinates ``(x', y')``: origin at the image centre (pixel ``((w-1)/2, (h-1)/2)``),
x' right, y' up, in the unit of ``pixel_size`` (mm per pixel, or 1 for pixels). The correction
terms are the photogrammetric Brown model evaluated on the ideal reduced coordinates::

    r² = x̄² + ȳ²
    dx' = x̄ (K1 r² + K2 r⁴ + K3 r⁶) + P1 (r² + 2 x̄²) + 2 P2 x̄ ȳ
    dy' = ȳ (K1 r² + K2 r⁴ + K3 r⁶) + P2 (r² + 2 ȳ²) + 2 P1 x̄ ȳ

Exact correspondence with OpenCV (``D = diag(1, -1, -1)`` flips y and z)::

    R_cv = D R^T,  t = -R_cv X0,  fx = c / sx,  fy = c / sy,
    cx = x_p / sx + (w-1)/2,  cy = -y_p / sy + (h-1)/2,
    k1 = K1 c², k2 = K2 c⁴, k3 = K3 c⁶,  p1 = -P2 c,  p2 = P1 c.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, check_positive, check_rotation
from meshwright.core.errors import ValidationError
from meshwright.core.linalg import rows_times

_D = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True, eq=False)
class CollinearityCamera:
    """A camera in the collinearity form of seed 000 (see the module docstring).

    Attributes:
        projection_centre: (3,) X0, Y0, Z0 in the world unit.
        rotation: (3, 3) rotation R with camera axes as columns (camera to world).
        principal_distance: c, in the image-coordinate unit.
        principal_point: (2,) x_p, y_p relative to the image centre, image-coordinate unit.
        radial: (3,) K1, K2, K3 in unit^-2, unit^-4, unit^-6.
        decentering: (2,) P1, P2 in unit^-1.
        pixel_size: (2,) sx, sy: image-coordinate units per pixel along x and y.
        width, height: image size in pixels.
        name: identifier.
    """

    projection_centre: np.ndarray
    rotation: np.ndarray
    principal_distance: float
    principal_point: np.ndarray = field(default_factory=lambda: np.zeros(2))
    radial: np.ndarray = field(default_factory=lambda: np.zeros(3))
    decentering: np.ndarray = field(default_factory=lambda: np.zeros(2))
    pixel_size: np.ndarray = field(default_factory=lambda: np.ones(2))
    width: int = 0
    height: int = 0
    name: str = ""

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(
            self,
            "projection_centre",
            check_array(self.projection_centre, "projection_centre", shape=(3,), dtype=np.float64),
        )
        s(self, "rotation", check_rotation(self.rotation, "rotation"))
        s(self, "principal_distance", check_positive(self.principal_distance, "principal_distance"))
        s(
            self,
            "principal_point",
            check_array(self.principal_point, "principal_point", shape=(2,), dtype=np.float64),
        )
        s(self, "radial", check_array(self.radial, "radial", shape=(3,), dtype=np.float64))
        s(
            self,
            "decentering",
            check_array(self.decentering, "decentering", shape=(2,), dtype=np.float64),
        )
        px = np.broadcast_to(np.asarray(self.pixel_size, dtype=np.float64), (2,))
        s(self, "pixel_size", check_array(px, "pixel_size", shape=(2,), dtype=np.float64))
        if np.any(self.pixel_size <= 0):
            raise ValidationError(f"`pixel_size` must be > 0, got {self.pixel_size.tolist()}")
        for attr in ("width", "height"):
            if int(getattr(self, attr)) <= 0:
                raise ValidationError(f"`{attr}` must be a positive number of pixels")
            s(self, attr, int(getattr(self, attr)))

    def corrections(self, xbar: np.ndarray, ybar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Correction terms dx', dy' (image unit) at ideal reduced coordinates (n,), (n,)."""
        K1, K2, K3 = self.radial
        P1, P2 = self.decentering
        r2 = xbar * xbar + ybar * ybar
        radial = r2 * (K1 + r2 * (K2 + r2 * K3))
        dx = xbar * radial + P1 * (r2 + 2 * xbar * xbar) + 2 * P2 * xbar * ybar
        dy = ybar * radial + P2 * (r2 + 2 * ybar * ybar) + 2 * P1 * xbar * ybar
        return dx, dy

    def project(self, points: Any) -> np.ndarray:
        """Seed 000 equation (*): (n, 3) world points to (n, 2) image coordinates (x', y')."""
        X = check_array(points, "points", shape=(None, 3), dtype=np.float64)
        p = rows_times(X - self.projection_centre, self.rotation)  # rows: R^T (X - X0)
        c = self.principal_distance
        with np.errstate(divide="ignore", invalid="ignore"):
            xbar = -c * p[:, 0] / p[:, 2]
            ybar = -c * p[:, 1] / p[:, 2]
        behind = p[:, 2] >= 0
        xbar[behind] = np.nan
        ybar[behind] = np.nan
        dx, dy = self.corrections(xbar, ybar)
        xp, yp = self.principal_point
        return np.column_stack([xp + xbar + dx, yp + ybar + dy])

    def image_to_pixels(self, xy: Any) -> np.ndarray:
        """(n, 2) image coordinates (x', y') to (n, 2) pixel coordinates (u, v)."""
        a = check_array(xy, "xy", shape=(None, 2), dtype=np.float64, finite=False)
        u = a[:, 0] / self.pixel_size[0] + (self.width - 1) / 2
        v = -a[:, 1] / self.pixel_size[1] + (self.height - 1) / 2
        return np.column_stack([u, v])

    def pixels_to_image(self, uv: Any) -> np.ndarray:
        """(n, 2) pixel coordinates (u, v) to (n, 2) image coordinates (x', y')."""
        a = check_array(uv, "uv", shape=(None, 2), dtype=np.float64, finite=False)
        x = (a[:, 0] - (self.width - 1) / 2) * self.pixel_size[0]
        y = -(a[:, 1] - (self.height - 1) / 2) * self.pixel_size[1]
        return np.column_stack([x, y])


def camera_to_collinearity(
    camera: Camera, pixel_size: float | tuple[float, float] = 1.0
) -> CollinearityCamera:
    """Exact conversion of an OpenCV-form ``Camera`` to the collinearity form.

    ``pixel_size`` is the image-coordinate unit per pixel (e.g. 0.0055 mm). A single number is
    the pixel width; the height follows from ``fx / fy`` so that one principal distance serves
    both axes. Skewed cameras (K[0, 1] != 0) have no collinearity form and raise.
    """
    if abs(camera.K[0, 1]) > 1e-12 * camera.fx:
        raise ValidationError("a camera with skew (K[0, 1] != 0) has no collinearity form")
    if np.ndim(pixel_size) == 0:
        sx = check_positive(float(pixel_size), "pixel_size")  # type: ignore[arg-type]
        sy = sx * camera.fx / camera.fy
    else:
        sx, sy = (check_positive(float(v), "pixel_size") for v in pixel_size)  # type: ignore[union-attr]
        if not np.isclose(camera.fx * sx, camera.fy * sy, rtol=1e-12):
            raise ValidationError(
                f"`pixel_size` {sx, sy} gives different principal distances for x and y "
                f"(fx*sx={camera.fx * sx}, fy*sy={camera.fy * sy}); pass one number instead"
            )
    c = camera.fx * sx
    k1, k2, p1, p2, k3 = camera.dist
    return CollinearityCamera(
        projection_centre=camera.center,
        rotation=camera.R.T @ _D,
        principal_distance=c,
        principal_point=np.array(
            [(camera.cx - (camera.width - 1) / 2) * sx, -(camera.cy - (camera.height - 1) / 2) * sy]
        ),
        radial=np.array([k1 / c**2, k2 / c**4, k3 / c**6]),
        decentering=np.array([p2 / c, -p1 / c]),
        pixel_size=np.array([sx, sy]),
        width=camera.width,
        height=camera.height,
        name=camera.name,
    )


def collinearity_to_camera(cc: CollinearityCamera) -> Camera:
    """Exact conversion of a ``CollinearityCamera`` to the OpenCV-form ``Camera``."""
    c = cc.principal_distance
    sx, sy = cc.pixel_size
    K1, K2, K3 = cc.radial
    P1, P2 = cc.decentering
    K = np.array(
        [
            [c / sx, 0.0, cc.principal_point[0] / sx + (cc.width - 1) / 2],
            [0.0, c / sy, -cc.principal_point[1] / sy + (cc.height - 1) / 2],
            [0.0, 0.0, 1.0],
        ]
    )
    R = _D @ cc.rotation.T
    return Camera(
        width=cc.width,
        height=cc.height,
        K=K,
        dist=np.array([K1 * c**2, K2 * c**4, -P2 * c, P1 * c, K3 * c**6]),
        R=R,
        t=-R @ cc.projection_centre,
        name=cc.name,
    )
